//! Depth of field: a thin lens of radius `aperture` focused at distance `focus` along the view direction
//! (`RenderSettings::aperture`, `RenderSettings::focus`).
//!
//! Two parts, both exact no-ops at aperture 0 (the pinhole camera, bit for bit):
//! - **Cones** (the GigaVoxels way, no extra rays): a pixel's footprint at distance `t` is its pixel cone
//!   plus the circle of confusion `coc(t) = 2·A·|t − D|/D` ([`super::lod::Lod::footprint`]), so the level
//!   of detail reads the coarse mip levels a blurred point covers. The cone then shrinks towards the
//!   focal distance and grows beyond it; [`super::lod`] says how the casters handle that.
//! - **Lens samples** (stills): the `k`-th pass of a supersampled still starts its rays at a point of the
//!   lens disk ([`offset`], low-discrepancy) and aims them at the point of the focal plane the pinhole ray
//!   hits ([`super::camera::RayGenerator::ray_through_lens`]). Each of the `S` samples stands for `1/S` of
//!   the lens's area, so its cone carries the circle of confusion of a lens of radius `A/√S`
//!   ([`sample`]): the `S` narrower cones tile the full one, and the converged still is a thin-lens image
//!   whose visibility is resolved per lens sample instead of per cone.
//!
//! The circle of confusion is measured along the ray (`t`), the focal plane for the lens samples is the
//! plane at depth `D`: they agree on the view axis and differ by `1/cos θ` off it (θ the ray's angle to
//! the view direction, under 4 % at the default 30° field of view).

/// The lens point of sample `k` of a still on the unit disk. Sample 0 is the centre (so a one-sample
/// still is the cone-traced image); samples `k ≥ 1` map the Halton (2, 3) sequence, shifted by ½ like
/// the sub-pixel pattern, to the disk with the concentric mapping (Shirley and Chiu 1997), which keeps
/// its low discrepancy. A different sequence from [`super::subpixel::offset`]'s R2 one, so that the pixel
/// and lens positions of a sample are not correlated.
pub fn offset(k: u32) -> [f32; 2] {
    let u = (0.5 + radical_inverse(k, 2)).fract();
    let v = (0.5 + radical_inverse(k, 3)).fract();
    concentric(u as f32, v as f32)
}

/// The view of sample `k` of an `spp`-sample still on a lens of radius `aperture`: its lens point in
/// world units and the aperture its cone covers (see the module docs). `spp = 1` keeps the whole lens in
/// the cone and the ray at its centre.
pub fn sample(k: u32, spp: u32, aperture: f32) -> ([f32; 2], f32) {
    if aperture <= 0.0 || spp <= 1 {
        return ([0.0, 0.0], aperture);
    }
    let [x, y] = offset(k);
    ([x * aperture, y * aperture], aperture / (spp as f32).sqrt())
}

/// The van der Corput radical inverse of `k` in `base`.
fn radical_inverse(mut k: u32, base: u32) -> f64 {
    let inv = 1.0 / base as f64;
    let (mut result, mut scale) = (0.0f64, inv);
    while k > 0 {
        result += (k % base) as f64 * scale;
        k /= base;
        scale *= inv;
    }
    result
}

/// The concentric mapping of `[0,1)²` onto the unit disk: squares to rings, area-preserving, `(½, ½)` to
/// the centre.
fn concentric(u: f32, v: f32) -> [f32; 2] {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    if a == 0.0 && b == 0.0 {
        return [0.0, 0.0];
    }
    let quarter = std::f32::consts::FRAC_PI_4;
    let (r, phi) = if a.abs() > b.abs() {
        (a, quarter * (b / a))
    } else {
        (b, 2.0 * quarter - quarter * (a / b))
    };
    [r * phi.cos(), r * phi.sin()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_sample_is_the_centre_and_all_lie_on_the_disk() {
        assert_eq!(offset(0), [0.0, 0.0]);
        for k in 0..1000 {
            let [x, y] = offset(k);
            assert!(x * x + y * y <= 1.0 + 1e-6, "{k}: {x}, {y}");
        }
        assert_eq!(sample(3, 1, 0.2), ([0.0, 0.0], 0.2));
        assert_eq!(sample(3, 8, 0.0), ([0.0, 0.0], 0.0));
        let (p, share) = sample(3, 4, 0.2);
        assert!((share - 0.1).abs() < 1e-7);
        let [x, y] = offset(3);
        assert_eq!(p, [x * 0.2, y * 0.2]);
    }

    #[test]
    fn every_prefix_covers_the_disk_evenly() {
        // Equal-area sectors: 4 rings of equal area × 4 quadrants. The first 16·j samples put between
        // j − 2 and j + 2 in each (pseudo-random points leave some empty at j = 1), and their mean is
        // near the centre.
        for j in [1usize, 2, 4, 8] {
            let mut counts = [0usize; 16];
            for k in 0..16 * j as u32 {
                let [x, y] = offset(k);
                let ring = ((x * x + y * y) * 4.0).min(3.999) as usize;
                let quadrant = usize::from(x < 0.0) + 2 * usize::from(y < 0.0);
                counts[ring * 4 + quadrant] += 1;
            }
            for &c in &counts {
                assert!(c + 2 >= j && c <= j + 2, "{j}: {counts:?}");
            }
        }
        let n = 64;
        let mean = (0..n)
            .map(offset)
            .fold([0.0f32; 2], |m, o| [m[0] + o[0], m[1] + o[1]]);
        assert!((mean[0] / n as f32).abs() < 0.05 && (mean[1] / n as f32).abs() < 0.05);
    }

    #[test]
    fn lens_samples_are_not_the_sub_pixel_pattern() {
        // Correlated sequences would put each sample's lens point and pixel position on one curve.
        let same = (1..64)
            .filter(|&k| {
                let [u, v] = super::super::subpixel::offset(k);
                let [x, y] = concentric(u, v);
                let [a, b] = offset(k);
                (x - a).abs() < 1e-3 && (y - b).abs() < 1e-3
            })
            .count();
        assert!(same < 4, "{same}");
    }
}
