//! The sub-pixel pattern of supersampled stills: where in its pixel the `k`-th ray of a pixel starts.
//!
//! Sample 0 is the pixel centre, so a one-sample still is the plain image. Samples `k ≥ 1` follow the
//! *R2* sequence (Roberts 2018, the additive recurrence on the plastic number `g ≈ 1.3247`: `α = (1/g,
//! 1/g²)`), offset so that it starts next to the centre: `frac(½ + k·α)`. It is low-discrepancy for every
//! prefix, so any `spp` spreads its rays evenly over the pixel, and it is a fixed function of `k`, so a
//! still is deterministic. Every pixel uses the same offsets (a stratified pattern per pixel would decorrelate
//! neighbours but break the equality with a plain render at `spp = 1`).

/// Default rays per pixel of a still (the CLI's `--spp`): with the level-of-detail rule this removes the
/// visible aliasing of data finer than the pixels (see the aliasing test) at 4× the cost of one pass.
pub const DEFAULT_STILL_SPP: u32 = 4;

/// The plastic number: the real root of `x³ = x + 1`.
const PLASTIC: f64 = 1.324_717_957_244_746;

/// Position of sample `k` inside its pixel, each coordinate in `[0, 1)`.
pub fn offset(k: u32) -> [f32; 2] {
    let a1 = 1.0 / PLASTIC;
    let a2 = 1.0 / (PLASTIC * PLASTIC);
    let k = k as f64;
    [(0.5 + k * a1).fract() as f32, (0.5 + k * a2).fract() as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_sample_is_the_centre_and_all_lie_inside_the_pixel() {
        assert_eq!(offset(0), [0.5, 0.5]);
        for k in 0..1000 {
            let [x, y] = offset(k);
            assert!(
                (0.0..1.0).contains(&x) && (0.0..1.0).contains(&y),
                "{k}: {x}, {y}"
            );
        }
    }

    #[test]
    fn every_prefix_covers_the_pixel_evenly() {
        // Low discrepancy: in a 4×4 grid of sub-cells, the first 16·j samples put between j−2 and j+2 in
        // every cell (pseudo-random points would leave cells empty at j = 1).
        for j in [1usize, 2, 4, 8] {
            let mut counts = [0usize; 16];
            for k in 0..16 * j as u32 {
                let [x, y] = offset(k);
                counts[(x * 4.0) as usize + 4 * (y * 4.0) as usize] += 1;
            }
            for &c in &counts {
                assert!(c + 2 >= j && c <= j + 2, "{j}: {counts:?}");
            }
        }
        // The mean position tends to the pixel centre.
        let n = 64;
        let mean = (0..n)
            .map(offset)
            .fold([0.0f32; 2], |m, o| [m[0] + o[0], m[1] + o[1]]);
        assert!((mean[0] / n as f32 - 0.5).abs() < 0.03 && (mean[1] / n as f32 - 0.5).abs() < 0.03);
    }
}
