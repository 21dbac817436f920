//! Helpers shared by the integration tests: synthetic volumes, and independent (test-only) reference
//! implementations of the box filter, brick statistics and bricks, so the tests do not check the crate
//! against itself.
#![allow(dead_code)]

pub mod files;
pub mod http;

use std::path::{Path, PathBuf};

use gigavox::mip::DType;

/// A volume as f64 values (exact for all four dtypes), x fastest.
#[derive(Debug, Clone)]
pub struct Vol {
    pub dims: [usize; 3],
    pub v: Vec<f64>,
}

impl Vol {
    pub fn at(&self, x: usize, y: usize, z: usize) -> f64 {
        self.v[(z * self.dims[1] + y) * self.dims[0] + x]
    }

    /// Voxel at signed coordinates, clamped to the volume (clamp-to-edge).
    pub fn clamped(&self, p: [i64; 3]) -> f64 {
        let c = |a: usize| p[a].clamp(0, self.dims[a] as i64 - 1) as usize;
        self.at(c(0), c(1), c(2))
    }
}

/// A deterministic test volume: an empty slab (z < dz/5), a constant block, and structured noise.
pub fn synthetic(dims: [usize; 3], dtype: DType) -> Vol {
    let mut v = Vec::with_capacity(dims.iter().product());
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let noise = (state >> 40) as f64 / (1u64 << 24) as f64; // [0,1)
                let value = if z < dims[2] / 5 {
                    0.0
                } else if x < dims[0] / 3 && y < dims[1] / 2 {
                    0.75
                } else {
                    0.5 + 0.4 * ((x as f64 * 0.3).sin() * (y as f64 * 0.2).cos()) + 0.1 * noise
                };
                v.push(match dtype {
                    DType::U8 => (value * 255.0).round(),
                    DType::U16 => (value * 65535.0).round(),
                    DType::I16 => (value * 60000.0 - 30000.0).round(),
                    DType::F32 => (value * 3.5 - 1.0) as f32 as f64,
                });
            }
        }
    }
    Vol { dims, v }
}

/// Little-endian bytes of the volume in `dtype`.
pub fn bytes(vol: &Vol, dtype: DType) -> Vec<u8> {
    let mut out = Vec::with_capacity(vol.v.len() * dtype.size_bytes());
    for &x in &vol.v {
        match dtype {
            DType::U8 => out.push(x as u8),
            DType::U16 => out.extend((x as u16).to_le_bytes()),
            DType::I16 => out.extend((x as i16).to_le_bytes()),
            DType::F32 => out.extend((x as f32).to_le_bytes()),
        }
    }
    out
}

pub fn write_raw(path: &Path, vol: &Vol, dtype: DType) {
    std::fs::write(path, bytes(vol, dtype)).expect("write raw test file");
}

/// Reference box filter: mean of the in-bounds children, rounded like a stored value of `dtype`.
pub fn reduce(vol: &Vol, n: usize, dtype: DType) -> Vol {
    let d = vol.dims.map(|d| d.div_ceil(n));
    let mut v = Vec::new();
    for z in 0..d[2] {
        for y in 0..d[1] {
            for x in 0..d[0] {
                let (mut sum, mut count) = (0.0, 0.0);
                for zz in z * n..((z + 1) * n).min(vol.dims[2]) {
                    for yy in y * n..((y + 1) * n).min(vol.dims[1]) {
                        for xx in x * n..((x + 1) * n).min(vol.dims[0]) {
                            sum += vol.at(xx, yy, zz);
                            count += 1.0;
                        }
                    }
                }
                let mean: f64 = sum / count;
                v.push(match dtype {
                    DType::F32 => mean as f32 as f64,
                    _ => mean.round(),
                });
            }
        }
    }
    Vol { dims: d, v }
}

/// (min, max) of brick `b` of edge `m` over its region with a 1-voxel border, clamped to the volume.
pub fn brick_range(vol: &Vol, m: usize, b: [usize; 3]) -> (f64, f64) {
    let mut r = (f64::INFINITY, f64::NEG_INFINITY);
    for z in 0..m + 2 {
        for y in 0..m + 2 {
            for x in 0..m + 2 {
                let p = [x, y, z].map(|c| c as i64 - 1);
                let v = vol.clamped([
                    (b[0] * m) as i64 + p[0],
                    (b[1] * m) as i64 + p[1],
                    (b[2] * m) as i64 + p[2],
                ]);
                r = (r.0.min(v), r.1.max(v));
            }
        }
    }
    r
}

/// The normalised unorm16 brick of node `(bx, by, bz)` of a level, border included.
pub fn brick(vol: &Vol, m: usize, b: [usize; 3], range: [f64; 2]) -> Vec<u16> {
    let mut out = Vec::new();
    for z in 0..m + 2 {
        for y in 0..m + 2 {
            for x in 0..m + 2 {
                let v = vol.clamped([
                    (b[0] * m + x) as i64 - 1,
                    (b[1] * m + y) as i64 - 1,
                    (b[2] * m + z) as i64 - 1,
                ]);
                let t = ((v - range[0]) / (range[1] - range[0])) as f32;
                out.push((t.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16);
            }
        }
    }
    out
}

/// Reads a whole array of the store as f64 (zarrs directly, not through the crate).
pub fn read_array(store: &Path, path: &str, dtype: DType) -> (Vec<u64>, Vec<f64>) {
    let fs = std::sync::Arc::new(zarrs::filesystem::FilesystemStore::new(store).expect("store"));
    let array = zarrs::array::Array::open(fs, path).expect("open array");
    let all = array.subset_all();
    let v: Vec<f64> = match dtype {
        DType::U8 => array
            .retrieve_array_subset::<Vec<u8>>(&all)
            .expect("read")
            .into_iter()
            .map(f64::from)
            .collect(),
        DType::U16 => array
            .retrieve_array_subset::<Vec<u16>>(&all)
            .expect("read")
            .into_iter()
            .map(f64::from)
            .collect(),
        DType::I16 => array
            .retrieve_array_subset::<Vec<i16>>(&all)
            .expect("read")
            .into_iter()
            .map(f64::from)
            .collect(),
        DType::F32 => array
            .retrieve_array_subset::<Vec<f32>>(&all)
            .expect("read")
            .into_iter()
            .map(f64::from)
            .collect(),
    };
    (array.shape().to_vec(), v)
}

/// `convert` of a synthetic volume into `dir/v.zarr`: bricks of `brick`, tree factor `n`, shards of 2³
/// chunks.
pub fn converted_store(dir: &Path, dims: [usize; 3], dtype: DType, brick: u32, n: u32) -> PathBuf {
    let vol = synthetic(dims, dtype);
    let raw = dir.join("v.raw");
    write_raw(&raw, &vol, dtype);
    let name = match dtype {
        DType::U8 => "u8",
        DType::U16 => "u16",
        DType::I16 => "i16",
        DType::F32 => "f32",
    };
    let opts = gigavox_store::source::RawOptions {
        dims: Some(dims),
        dtype: gigavox_store::source::StoredType::parse(name),
        ..Default::default()
    };
    let out = dir.join("v.zarr");
    let co = gigavox_store::ConvertOptions {
        brick_size: brick,
        shard: 2,
        n,
        ..Default::default()
    };
    gigavox_store::convert(
        gigavox_store::source::open(&raw, &opts).expect("open"),
        &out,
        &co,
        &gigavox_store::NoProgress,
    )
    .expect("convert");
    out
}
