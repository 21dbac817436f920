//! Reproducible test data without a dependency, for the crate's unit tests: the tests need spread,
//! not statistics.

/// A xorshift32 stream from `seed` (≠ 0).
pub fn xorshift(mut seed: u32) -> impl FnMut() -> u32 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        seed
    }
}

/// A stream of values in `[0, 1)` from `seed` (≠ 0), with 24 bits each.
pub fn unit_stream(seed: u32) -> impl FnMut() -> f32 {
    let mut next = xorshift(seed);
    move || (next() >> 8) as f32 / (1u32 << 24) as f32
}
