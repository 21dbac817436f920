//! A source read whole into memory as the renderer's dense producer, with the look its store gets:
//! how `gigavox render FILE.vdb` and Python's `gigavox.open("FILE.vdb")` show a file without
//! converting it. The producer has the tree `convert` would build (the same N and M) and the window
//! [`Look::of_store`] gives the store (the data's finite range), so a file and its store render the
//! same image. The whole volume is held: for volumes larger than memory, `convert` first.

use std::sync::Arc;

use gigavox::options::Look;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::producer::scenes::Scene;

use super::SlabReader;
use crate::error::{Error, Result};
use crate::samples::Samples;

/// Planes read per call: a slab of a few MB for usual plane sizes.
const PLANES_PER_READ: usize = 16;

/// `reader`'s whole volume as a scene of a [`DenseProducer`] with branching factor `n` and brick edge
/// `brick`, named `name`.
pub fn scene(mut reader: Box<dyn SlabReader>, n: u32, brick: u32, name: String) -> Result<Scene> {
    let header = reader.header().clone();
    let mut all: Option<Samples> = None;
    let mut range = [f64::INFINITY, f64::NEG_INFINITY];
    let mut z = 0;
    while z < header.dims[2] {
        let planes = PLANES_PER_READ.min(header.dims[2] - z);
        let slab = reader.read_planes(planes)?;
        for v in slab.to_f64().into_iter().filter(|v| v.is_finite()) {
            range = [range[0].min(v), range[1].max(v)];
        }
        match &mut all {
            None => all = Some(slab),
            Some(acc) => acc.append(slab).map_err(|(had, got)| {
                Error::BadOptions(format!("reader yielded {got:?} after {had:?}"))
            })?,
        }
        z += planes;
    }
    let samples = all.ok_or_else(|| Error::BadOptions("empty volume".into()))?;
    // The data's finite range ([0, 1] when nothing is finite), as the store's writer records it.
    if !range[0].is_finite() {
        range = [0.0, 1.0];
    }
    let data = match samples {
        Samples::U8(v) => DenseData::U8(v),
        Samples::U16(v) => DenseData::U16(v),
        Samples::I16(v) => DenseData::I16(v),
        Samples::F32(v) => DenseData::F32(v),
    };
    let dims = header.dims.map(|d| d as u64);
    let bad = |e: gigavox::producer::dense::DenseError| Error::BadOptions(e.to_string());
    let volume = DenseVolume::new(data, dims, header.spacing).map_err(bad)?;
    let producer = DenseProducer::new(volume, n, brick)
        .map_err(bad)?
        .named(name);
    let value_range = header.dtype.value_range(range);
    Ok(Scene {
        producer: Arc::new(producer),
        look: Look::of_store(Some(range), value_range),
    })
}
