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
    }
}
