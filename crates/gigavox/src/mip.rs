//! Sample types of source data and the box-filter reduction that builds each coarser level.
//!
//! One definition serves the in-memory dense producer and the store writer, so a volume rendered from
//! memory and the same volume rendered from its store see bit-identical voxels at every level.
//!
//! Reduction rule: a voxel of the coarser level is the mean of the (up to) `N³` finer voxels it covers
//! *that lie inside the finer level's dims*; the coarser level has `ceil(dims / N)` voxels per axis. Integer
//! types round the mean to nearest (ties away from zero); `f32` keeps it exact in `f64` then rounds once.
//!
//! Normalisation rule ([`Normaliser`], with the value range of [`DType::value_range`]): a source value `v`
//! is stored as `quantize(((v − lo) / (hi − lo)) as f32)`. Both producers of sampled data use it, so the
//! same voxel is the same unorm16 value wherever it is served from.

use std::fmt;

use crate::brick::{Voxel, quantize};

/// The element types gigavox reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    U8,
    U16,
    I16,
    F32,
}

impl DType {
    pub fn size_bytes(self) -> usize {
        match self {
            DType::U8 => 1,
            DType::U16 | DType::I16 => 2,
            DType::F32 => 4,
        }
    }

    /// The value range that normalised `[0,1]` spans for this type when the data's own range is unknown.
    /// `None` for `f32`, whose range must come from the data.
    pub fn natural_range(self) -> Option<[f64; 2]> {
        match self {
            DType::U8 => Some([0.0, 255.0]),
            DType::U16 => Some([0.0, 65535.0]),
            DType::I16 => Some([-32768.0, 32767.0]),
            DType::F32 => None,
        }
    }

    /// The values that normalised 0 and 1 stand for, given the data's own `[min, max]`: the natural range
    /// for integers; for `f32` the data's range, widened to `[v, v+1]` when every value is `v` so that
    /// normalisation stays defined. The one rule for memory and stores (`VolumeInfo::value_range`).
    pub fn value_range(self, data_range: [f64; 2]) -> [f64; 2] {
        self.natural_range().unwrap_or({
            let [lo, hi] = data_range;
            if lo < hi { [lo, hi] } else { [lo, lo + 1.0] }
        })
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "u8" | "uint8" => Some(DType::U8),
            "u16" | "uint16" => Some(DType::U16),
            "i16" | "int16" => Some(DType::I16),
            "f32" | "float32" | "float" => Some(DType::F32),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            DType::U8 => "u8",
            DType::U16 => "u16",
            DType::I16 => "i16",
            DType::F32 => "f32",
        }
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Maps source values onto normalised `[0,1]` and stored voxels: `(v − lo) / (hi − lo)` over a value
/// range (see the module docs). Division rather than a precomputed reciprocal, so the result is the
/// correctly rounded quotient and does not depend on how a caller factored the arithmetic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normaliser {
    lo: f64,
    width: f64,
}

impl Normaliser {
    pub fn new(value_range: [f64; 2]) -> Self {
        Self {
            lo: value_range[0],
            width: value_range[1] - value_range[0],
        }
    }

    /// The normalised value of `v` before quantization (0 for an empty range).
    #[inline]
    pub fn normalise(self, v: f64) -> f32 {
        if self.width > 0.0 {
            ((v - self.lo) / self.width) as f32
        } else {
            0.0
        }
    }

    /// The stored voxel of `v`: `quantize(normalise(v))`.
    #[inline]
    pub fn voxel(self, v: f64) -> Voxel {
        quantize(self.normalise(v))
    }
}

/// A source sample type.
pub trait Sample: Copy + Send + Sync + PartialOrd + fmt::Debug + bytemuck::Pod + 'static {
    const DTYPE: DType;
    fn to_f64(self) -> f64;
    /// The value nearest to `v` (rounded and saturated for integers).
    fn from_f64(v: f64) -> Self;
}

impl Sample for u8 {
    const DTYPE: DType = DType::U8;
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn from_f64(v: f64) -> Self {
        v.round().clamp(0.0, 255.0) as u8
    }
}

impl Sample for u16 {
    const DTYPE: DType = DType::U16;
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn from_f64(v: f64) -> Self {
        v.round().clamp(0.0, 65535.0) as u16
    }
}

impl Sample for i16 {
    const DTYPE: DType = DType::I16;
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn from_f64(v: f64) -> Self {
        v.round().clamp(-32768.0, 32767.0) as i16
    }
}

impl Sample for f32 {
    const DTYPE: DType = DType::F32;
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

/// Dims of the level reduced from `dims` by factor `n`: `ceil(dims / n)`.
pub fn reduced_dims(dims: [usize; 3], n: usize) -> [usize; 3] {
    dims.map(|d| d.div_ceil(n))
}

/// Box-filters `src` (dims `src_dims`, x fastest) by `n` per axis into a new level of
/// [`reduced_dims`]`(src_dims, n)`. Works on a z-slab as well as a whole level, as long as the slab
/// starts at a z that is a multiple of `n`.
pub fn reduce<T: Sample>(src: &[T], src_dims: [usize; 3], n: usize) -> Vec<T> {
    assert_eq!(
        src.len(),
        src_dims.iter().product::<usize>(),
        "source length does not match its dims"
    );
    let [sx, sy, sz] = src_dims;
    let [dx, dy, dz] = reduced_dims(src_dims, n);
    let mut dst = Vec::with_capacity(dx * dy * dz);
    for z in 0..dz {
        let z_range = z * n..((z + 1) * n).min(sz);
        for y in 0..dy {
            let y_range = y * n..((y + 1) * n).min(sy);
            for x in 0..dx {
                let x_range = x * n..((x + 1) * n).min(sx);
                let mut sum = 0.0f64;
                let mut count = 0usize;
                for zz in z_range.clone() {
                    for yy in y_range.clone() {
                        let row = (zz * sy + yy) * sx;
                        for xx in x_range.clone() {
                            sum += src[row + xx].to_f64();
                            count += 1;
                        }
                    }
                }
                dst.push(T::from_f64(sum / count as f64));
            }
        }
    }
    dst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduce_is_the_mean_of_in_bounds_children() {
        // 3×2×1 → n=2 → 2×1×1: first voxel averages 4 values, second only the 2 in bounds.
        let src: Vec<u16> = vec![0, 10, 100, 20, 30, 300];
        let out = reduce(&src, [3, 2, 1], 2);
        assert_eq!(out, vec![15, 200]);
        let f: Vec<f32> = vec![1.0; 27];
        assert_eq!(reduce(&f, [3, 3, 3], 3), vec![1.0]);
        let i: Vec<i16> = vec![-3, -4];
        assert_eq!(reduce(&i, [2, 1, 1], 2), vec![-4]); // −3.5 rounds away from zero
        assert_eq!(reduced_dims([100, 37, 64], 3), [34, 13, 22]);
    }

    #[test]
    fn value_ranges_and_normalisation() {
        assert_eq!(DType::I16.value_range([-3.0, 9.0]), [-32768.0, 32767.0]);
        assert_eq!(DType::F32.value_range([-3.0, 9.0]), [-3.0, 9.0]);
        assert_eq!(DType::F32.value_range([2.5, 2.5]), [2.5, 3.5]);
        let n = Normaliser::new([-32768.0, 32767.0]);
        assert_eq!(n.voxel(-32768.0), 0);
        assert_eq!(n.voxel(32767.0), 65535);
        assert_eq!(n.voxel(-1024.0), 31744);
        assert_eq!(Normaliser::new([1.0, 1.0]).normalise(5.0), 0.0);
        // Division, not a reciprocal: 0.3 / 0.7 and 0.3 · (1/0.7) round differently in f64.
        let q = Normaliser::new([0.0, 0.7]).normalise(0.3);
        assert_eq!(q, (0.3f64 / 0.7) as f32);
    }
}
