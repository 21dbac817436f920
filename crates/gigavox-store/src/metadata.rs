//! Reading a store's root metadata: the OME-Zarr 0.5 multiscales (written by anyone) and gigavox's own
//! attributes (written by `convert`).

use crate::error::{Error, Result};
use crate::layout::GigavoxAttrs;

/// One dataset (level) of the multiscale image.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetMeta {
    pub path: String,
    /// The level's voxel size, (x, y, z); `None` when the metadata gives no scale.
    pub scale: Option<[f64; 3]>,
    /// The level's translation (the centre of its first voxel), (x, y, z); `None` when none is given.
    pub translation: Option<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StoreMeta {
    pub name: String,
    /// Finest first, as OME-Zarr orders them.
    pub datasets: Vec<DatasetMeta>,
    pub gigavox: Option<GigavoxAttrs>,
    /// The unit of the space axes (the first axis that names one), e.g. "millimeter".
    pub unit: Option<String>,
    /// The first `omero` channel's display window (start, end) in data units, when the store has one.
    pub window: Option<[f64; 2]>,
}

pub fn parse(location: &str, root: &serde_json::Value) -> Result<StoreMeta> {
    let attrs = &root["attributes"];
    let bad = |reason: String| Error::bad_store(location, reason);
    let ome = &attrs["ome"];
    let multiscales = ome["multiscales"].as_array().ok_or_else(|| {
        if attrs["multiscales"].is_array() {
            bad("is OME-Zarr 0.4 or older (Zarr v2 layout); gigavox reads OME-Zarr 0.5".into())
        } else {
            bad("zarr.json has no ome.multiscales: not an OME-Zarr image".into())
        }
    })?;
    let ms = multiscales
        .first()
        .ok_or_else(|| bad("ome.multiscales is empty".into()))?;
    if let Some(axes) = ms["axes"].as_array()
        && axes.len() != 3
    {
        return Err(Error::unsupported(
            location,
            format!(
                "image has {} axes; gigavox reads 3-axis (z, y, x) volumes",
                axes.len()
            ),
        ));
    }
    let datasets = ms["datasets"]
        .as_array()
        .ok_or_else(|| bad("multiscales[0] has no datasets".into()))?
        .iter()
        .map(|d| {
            let path = d["path"]
                .as_str()
                .ok_or_else(|| bad("a dataset has no path".into()))?
                .to_owned();
            let transform = |kind: &str| {
                d["coordinateTransformations"]
                    .as_array()
                    .and_then(|ts| ts.iter().find(|t| t["type"] == kind))
                    .and_then(|t| t[kind].as_array())
                    .and_then(|s| {
                        let v: Option<Vec<f64>> = s.iter().map(|x| x.as_f64()).collect();
                        v.filter(|v| v.len() == 3).map(|v| [v[2], v[1], v[0]])
                    })
            };
            Ok(DatasetMeta {
                path,
                scale: transform("scale"),
                translation: transform("translation"),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    if datasets.is_empty() {
        return Err(bad("multiscales[0] lists no datasets".into()));
    }
    let gigavox = match attrs.get("gigavox") {
        None => None,
        Some(v) => Some(
            serde_json::from_value::<GigavoxAttrs>(v.clone())
                .map_err(|e| bad(format!("gigavox attributes are malformed: {e}")))?,
        ),
    };
    let unit = ms["axes"].as_array().and_then(|axes| {
        axes.iter()
            .find_map(|a| a["unit"].as_str().map(str::to_owned))
    });
    // OME-Zarr 0.5 keeps `omero` inside `ome`; writers of 0.4 habits put it beside.
    let omero = if ome["omero"].is_object() {
        &ome["omero"]
    } else {
        &attrs["omero"]
    };
    let window = omero["channels"][0]["window"]
        .as_object()
        .and_then(|w| Some([w.get("start")?.as_f64()?, w.get("end")?.as_f64()?]))
        .filter(|[lo, hi]| lo.is_finite() && hi.is_finite() && lo < hi);
    Ok(StoreMeta {
        name: ms["name"].as_str().unwrap_or("").to_owned(),
        datasets,
        gigavox,
        unit,
        window,
    })
}
