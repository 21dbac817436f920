//! Table and grid indices from floats, for the casters' hot paths.
//!
//! Rust's `f32 as usize` saturates (NaN to 0, negatives to 0, large values to `usize::MAX`), which on
//! x86-64 costs a conversion plus compares and selects every time. The hot paths convert values they have
//! already clamped to a small non-negative range, where one truncating SIMD conversion gives the same
//! index. Callers clamp first: for values in `[0, 2³¹)` these functions equal `as usize` of the
//! truncation, NaN gives 0 as `as` does, and anything else is outside their contract.

use wide::{f32x4, i32x4};

/// `p as usize` for `p` in `[0, 2³¹)`: truncation toward zero.
#[inline(always)]
pub fn trunc_index(p: f32) -> usize {
    f32x4::splat(p).fast_trunc_int().max(i32x4::ZERO).to_array()[0] as usize
}

/// `(lo.floor() as usize, hi.ceil() as usize)` for `lo, hi` in `[0, 2³¹)`, in one conversion
/// (`⌈x⌉ = −⌊−x⌋` exactly).
#[inline(always)]
pub fn floor_ceil_index(lo: f32, hi: f32) -> (usize, usize) {
    let [l, h, _, _] = f32x4::new([lo, -hi, 0.0, 0.0])
        .floor()
        .fast_trunc_int()
        .to_array();
    (l.max(0) as usize, h.saturating_neg().max(0) as usize)
}

/// `[x, y, z].map(|v| (v as u32).min(max))` (Rust's saturating casts: negatives to 0) for values below
/// 2³¹, in one conversion: the child cell of a point within a node.
#[inline(always)]
pub fn cell_index3(x: f32, y: f32, z: f32, max: u32) -> [u32; 3] {
    let [a, b, c, _] = f32x4::new([x, y, z, 0.0])
        .fast_trunc_int()
        .max(i32x4::ZERO)
        .min(i32x4::splat(max as i32))
        .to_array();
    [a as u32, b as u32, c as u32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_to_the_saturating_casts_in_range() {
        let mut values = vec![
            0.0f32, -0.0, 0.25, 0.5, 0.999_999, 1.0, 1.5, 4094.999, 4095.0, 65535.5,
        ];
        values.extend((0..10_000).map(|k| k as f32 * 0.4093 + (k % 7) as f32 * 1e-3));
        values.push(f32::from_bits(1.0f32.to_bits() - 1));
        for &v in &values {
            assert_eq!(trunc_index(v), v as usize, "{v}");
            for &w in values.iter().step_by(97) {
                assert_eq!(
                    floor_ceil_index(v, w),
                    (v.floor() as usize, w.ceil() as usize),
                    "{v} {w}"
                );
            }
        }
        assert_eq!(trunc_index(f32::NAN), 0);
        for &v in &values {
            for (w, max) in [(-v, 1), (v * 0.001 - 0.5, 2), (v, 4095)] {
                assert_eq!(
                    cell_index3(v, w, -0.0, max),
                    [v, w, -0.0].map(|u| (u as u32).min(max)),
                    "{v} {w} {max}"
                );
            }
        }
    }
}
