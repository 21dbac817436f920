//! The integer mixer behind the producers' deterministic pseudo-randomness (noise lattices, conformance
//! sampling): no `rand` dependency, identical results on every platform.

/// The SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective mix of all 64 input bits into all
/// output bits.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The SplitMix64 sequence generator: each call advances by the golden-ratio increment and mixes.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.0)
    }
}
