//! OME-Zarr 0.5 as input: level 0 of an existing multiscale image, read a slab at a time.

use std::path::Path;

use zarrs::array::{Array, ArraySubset};
use zarrs::storage::ReadableStorageTraits;

use super::{Header, SlabReader};
use crate::error::{Error, Result};
use crate::metadata;
use crate::producer::location;
use crate::samples::{self, Samples, StoreSample};

pub struct ZarrReader {
    location: String,
    header: Header,
    array: Array<dyn ReadableStorageTraits>,
    next_z: u64,
}

impl std::fmt::Debug for ZarrReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZarrReader")
            .field("location", &self.location)
            .field("header", &self.header)
            .finish_non_exhaustive()
    }
}

impl ZarrReader {
    pub fn open(path: &Path) -> Result<Self> {
        let loc = path.display().to_string();
        let (storage, root) = location::open(&loc)?;
        let meta = metadata::parse(&loc, &root)?;
        let level0 = meta.datasets[0].path.trim_matches('/').to_owned();
        let array = Array::open(storage.clone(), &format!("/{level0}"))
            .map_err(|e| Error::bad_store(loc.as_str(), format!("level {level0}: {e}")))?;
        let shape = array.shape().to_vec();
        let [z, y, x] = shape[..] else {
            return Err(Error::unsupported(
                path,
                format!("level 0 has shape {shape:?}; gigavox reads 3-D arrays"),
            ));
        };
        let name = location::read_json(&storage, &loc, &format!("{level0}/zarr.json"))?
            .and_then(|j| j["data_type"].as_str().map(str::to_owned))
            .unwrap_or_default();
        let dtype = samples::dtype_of_zarr(&name).ok_or_else(|| {
            Error::unsupported(
                path,
                format!("zarr data type {name:?} (uint8, uint16, int16, float32 are read)"),
            )
        })?;
        let spacing = meta.datasets[0].scale.unwrap_or([1.0; 3]);
        // The translation places the first voxel's centre; the origin is half a voxel before it.
        let origin = match meta.datasets[0].translation {
            Some(t) => [0, 1, 2].map(|a| t[a] - 0.5 * spacing[a]),
            None => [0.0; 3],
        };
        let header = Header {
            dims: [x as usize, y as usize, z as usize],
            dtype,
            spacing,
            unit: meta.unit.clone(),
            origin,
        };
        Ok(Self {
            location: loc,
            header,
            array,
            next_z: 0,
        })
    }

    fn read<T: StoreSample>(&self, subset: &ArraySubset) -> Result<Samples> {
        let v: Vec<T> = self
            .array
            .retrieve_array_subset(subset)
            .map_err(|e| Error::bad_store(self.location.as_str(), e))?;
        Ok(T::wrap(v))
    }
}

impl SlabReader for ZarrReader {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_planes(&mut self, planes: usize) -> Result<Samples> {
        let [x, y, _] = self.header.dims.map(|d| d as u64);
        let z0 = self.next_z;
        let subset = ArraySubset::new_with_ranges(&[z0..z0 + planes as u64, 0..y, 0..x]);
        self.next_z += planes as u64;
        crate::with_dtype!(self.header.dtype, T => self.read::<T>(&subset))
    }
}
