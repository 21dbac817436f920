//! A [`Producer`]'s finest level as a volume to convert: `gigavox convert noise OUT.zarr --dims …`.
//!
//! Voxel `(x, y, z)` of the volume is voxel `(x, y, z)` of the producer's finest level, exactly the value
//! its bricks hold there (a unorm16, mapped onto the output type below), for `x, y, z` below `dims`,
//! which must fit inside that level. The finest level is produced one layer of nodes (M planes) at a
//! time, the nodes of a layer in parallel, and only the interior of each brick is kept, so memory is
//! about two layers of planes however large the volume: the same streaming bound as the file readers.
//!
//! Output types: `u16` holds the unorm16 voxel itself and `i16` the voxel − 32768 (both exact: a store
//! of them normalises back to the producer's voxels); `u8` rounds to 8 bits; `f32` is the normalised
//! value `voxel / 65535`.

use std::sync::Arc;

use gigavox::brick::{BrickLayout, Voxel};
use gigavox::mip::{DType, Sample};
use gigavox::producer::Producer;
use gigavox::tree::NodeKey;
use rayon::prelude::*;

use super::{Header, SlabReader};
use crate::error::{Error, Result};
use crate::samples::{Samples, StoreSample};

/// See the module documentation.
pub struct ProducerReader {
    producer: Arc<dyn Producer>,
    header: Header,
    /// Next plane to hand out.
    z: usize,
    /// The interior of the node layer holding plane `layer_z0 ..`, in the output type.
    layer: Option<(usize, Samples)>,
}

impl std::fmt::Debug for ProducerReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ProducerReader")
            .field("producer", &self.producer.info().name)
            .field("header", &self.header)
            .field("z", &self.z)
            .finish_non_exhaustive()
    }
}

impl ProducerReader {
    /// The first `dims` voxels of `producer`'s finest level as `dtype`, with `spacing` (default: the
    /// producer's own voxel size).
    pub fn new(
        producer: Arc<dyn Producer>,
        dims: [usize; 3],
        dtype: DType,
        spacing: Option<[f64; 3]>,
    ) -> Result<Self> {
        let info = producer.info();
        if dims.contains(&0) || (0..3).any(|a| dims[a] as u64 > info.dims[a]) {
            return Err(Error::BadOptions(format!(
                "--dims {}x{}x{} must be between 1 and the scene's finest level, {}x{}x{} ({})",
                dims[0], dims[1], dims[2], info.dims[0], info.dims[1], info.dims[2], info.tree
            )));
        }
        let header = Header {
            dims,
            dtype,
            spacing: spacing.unwrap_or(info.spacing),
            unit: None,
            origin: [0.0; 3],
        };
        Ok(Self {
            producer,
            header,
            z: 0,
            layer: None,
        })
    }

    /// Produces the interior of node layer `nz` of the finest level, cropped to the dims.
    fn layer<T: StoreSample>(&self, nz: usize) -> Result<Vec<T>> {
        let info = self.producer.info();
        let tree = info.tree;
        let level = tree.finest_level();
        let m = tree.brick_size as usize;
        let [dx, dy, dz] = self.header.dims;
        let planes = m.min(dz - nz * m);
        let layout = BrickLayout::new(tree.brick_size);
        let e = layout.edge();
        let [gx, gy] = [dx.div_ceil(m), dy.div_ceil(m)];
        // One band of node rows per `ny`, in parallel: `planes × rows × dx` values.
        let bands: Vec<Vec<T>> = (0..gy)
            .into_par_iter()
            .map(|ny| {
                let rows = m.min(dy - ny * m);
                let mut band = vec![T::from_f64(0.0); planes * rows * dx];
                let mut brick = vec![0 as Voxel; layout.voxels()];
                for nx in 0..gx {
                    let key = NodeKey::new(level, nx as u32, ny as u32, nz as u32);
                    self.producer
                        .produce_brick(key, &mut brick)
                        .map_err(|e| Error::BadOptions(format!("{}: {e}", info.name)))?;
                    let cols = m.min(dx - nx * m);
                    for z in 0..planes {
                        for y in 0..rows {
                            let src = ((z + 1) * e + y + 1) * e + 1;
                            let dst = (z * rows + y) * dx + nx * m;
                            for (out, &v) in band[dst..dst + cols].iter_mut().zip(&brick[src..]) {
                                *out = from_voxel::<T>(v);
                            }
                        }
                    }
                }
                Ok(band)
            })
            .collect::<Result<_>>()?;
        let mut out = Vec::with_capacity(planes * dx * dy);
        for z in 0..planes {
            for (ny, band) in bands.iter().enumerate() {
                let rows = m.min(dy - ny * m);
                out.extend_from_slice(&band[z * rows * dx..(z + 1) * rows * dx]);
            }
        }
        Ok(out)
    }

    fn read_typed<T: StoreSample>(&mut self, planes: usize) -> Result<Samples> {
        let m = self.producer.info().tree.brick_size as usize;
        let plane = self.header.plane_len();
        let mut out: Vec<T> = Vec::with_capacity(planes * plane);
        let end = self.z + planes;
        while self.z < end {
            let nz = self.z / m;
            let (z0, samples) = match self.layer.take() {
                Some((z0, samples)) if z0 == nz * m => (z0, samples),
                _ => (nz * m, T::wrap(self.layer::<T>(nz)?)),
            };
            let values = T::unwrap(samples).ok_or_else(|| {
                Error::BadOptions(format!(
                    "{}: layer of another sample type",
                    self.header.dtype
                ))
            })?;
            let take = end.min(z0 + values.len() / plane) - self.z;
            let from = (self.z - z0) * plane;
            out.extend_from_slice(&values[from..from + take * plane]);
            self.z += take;
            self.layer = Some((z0, T::wrap(values)));
        }
        Ok(T::wrap(out))
    }
}

/// The output sample of a unorm16 voxel (see the module documentation).
fn from_voxel<T: Sample>(v: Voxel) -> T {
    let v = v as f64;
    T::from_f64(match T::DTYPE {
        DType::U16 => v,
        DType::I16 => v - 32768.0,
        DType::U8 => v * (255.0 / 65535.0),
        DType::F32 => v / 65535.0,
    })
}

impl SlabReader for ProducerReader {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_planes(&mut self, planes: usize) -> Result<Samples> {
        if self.z + planes > self.header.dims[2] {
            return Err(Error::BadOptions(format!(
                "asked for planes {}..{} of {}",
                self.z,
                self.z + planes,
                self.header.dims[2]
            )));
        }
        let dtype = self.header.dtype;
        crate::with_dtype!(dtype, T => self.read_typed::<T>(planes))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gigavox::producer::noise::NoiseCloud;

    #[test]
    fn slabs_of_any_height_are_the_finest_level_voxels() {
        let cloud: Arc<dyn Producer> = Arc::new(NoiseCloud::new(3, 2, 4, 3).expect("cloud"));
        let dims = [13, 9, 11];
        let m = 4usize;
        let e = m + 2;
        let mut want = Vec::new();
        let mut brick = vec![0; e * e * e];
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let key = NodeKey::new(2, (x / m) as u32, (y / m) as u32, (z / m) as u32);
                    cloud.produce_brick(key, &mut brick).expect("brick");
                    let b = [x % m + 1, y % m + 1, z % m + 1];
                    want.push(brick[(b[2] * e + b[1]) * e + b[0]]);
                }
            }
        }
        assert!(want.iter().any(|&v| v != want[0]), "the cloud varies");
        for slab in [1, 3, 4, 5, 11] {
            let mut r = ProducerReader::new(cloud.clone(), dims, DType::U16, None).expect("reader");
            let mut got = Vec::new();
            let mut z = 0;
            while z < dims[2] {
                let k = slab.min(dims[2] - z);
                let Samples::U16(v) = r.read_planes(k).expect("planes") else {
                    panic!("u16 samples")
                };
                assert_eq!(v.len(), k * dims[0] * dims[1]);
                got.extend(v);
                z += k;
            }
            assert!(got == want, "slabs of {slab} planes");
            assert!(r.read_planes(1).is_err(), "nothing beyond the last plane");
        }
        let too_big = ProducerReader::new(cloud, [17, 1, 1], DType::U16, None);
        assert!(matches!(too_big, Err(Error::BadOptions(m)) if m.contains("16x16x16")));
    }
}
