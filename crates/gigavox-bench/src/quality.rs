//! How good an image is for its time: its difference from a supersampled reference of the same view by
//! the same renderer at the same settings ([`SUPERSAMPLE`]² samples per pixel: the view rendered at
//! [`SUPERSAMPLE`]× the size and box-filtered down). What is left is the image's own sampling error
//! (aliasing, noise, the level of detail it chose), not a difference between renderers' models.
//!
//! Images compare composited over black (colour × alpha of straight-alpha RGBA8, as they display on the
//! suite's black background), filtered in that premultiplied space, as mean |difference| over the RGB
//! channels in 8-bit units.

/// The reference's samples per pixel along each axis.
pub const SUPERSAMPLE: u32 = 4;

/// RGB over black of straight-alpha RGBA8 pixels, in 8-bit units.
pub fn over_black(rgba8: &[u8]) -> Vec<f32> {
    rgba8
        .chunks_exact(4)
        .flat_map(|p| {
            let a = p[3] as f32 / 255.0;
            [p[0] as f32 * a, p[1] as f32 * a, p[2] as f32 * a]
        })
        .collect()
}

/// `rgb` (`width`×`height` pixels of 3 channels) box-filtered `factor`×`factor` down; `None` when the
/// size is no multiple of `factor` or the buffer does not match it.
pub fn downsample(rgb: &[f32], width: u32, height: u32, factor: u32) -> Option<Vec<f32>> {
    let (w, h, f) = (width as usize, height as usize, factor as usize);
    if f == 0 || w % f != 0 || h % f != 0 || rgb.len() != w * h * 3 {
        return None;
    }
    let (ow, oh) = (w / f, h / f);
    let mut out = vec![0.0f32; ow * oh * 3];
    for y in 0..h {
        for x in 0..w {
            let o = ((y / f) * ow + x / f) * 3;
            let i = (y * w + x) * 3;
            for c in 0..3 {
                out[o + c] += rgb[i + c];
            }
        }
    }
    let scale = 1.0 / (f * f) as f32;
    out.iter_mut().for_each(|v| *v *= scale);
    Some(out)
}

/// Mean |difference| (8-bit units, RGB over black) between `image` (`width`×`height`, RGBA8) and
/// `reference` (RGBA8 of [`SUPERSAMPLE`]× the size) filtered down to it; `None` when the sizes do not
/// match.
pub fn error_vs_reference(image: &[u8], width: u32, height: u32, reference: &[u8]) -> Option<f64> {
    let f = SUPERSAMPLE;
    let filtered = downsample(&over_black(reference), width * f, height * f, f)?;
    let own = over_black(image);
    if own.len() != filtered.len() || own.is_empty() {
        return None;
    }
    let sum: f64 = own
        .iter()
        .zip(&filtered)
        .map(|(a, b)| (a - b).abs() as f64)
        .sum();
    Some(sum / own.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An RGBA8 image of `w`×`h` whose pixel (x, y) is `f(x, y)`.
    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Vec<u8> {
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .flat_map(|(x, y)| f(x, y))
            .collect()
    }

    #[test]
    fn an_image_that_is_its_references_filtered_image_has_no_error() {
        // The reference is the image with each pixel repeated 4×4: filtering gives the image back.
        let small = image(6, 5, |x, y| [(x * 40) as u8, (y * 50) as u8, 200, 255]);
        let big = image(24, 20, |x, y| {
            let i = ((y / 4 * 6 + x / 4) * 4) as usize;
            [small[i], small[i + 1], small[i + 2], small[i + 3]]
        });
        assert_eq!(error_vs_reference(&small, 6, 5, &big), Some(0.0));
    }

    #[test]
    fn a_checkerboard_reference_filters_to_grey() {
        // White and black pixels alternating at the reference's resolution average to 127.5 in every
        // channel: a black image is 127.5 off, a white one too, a 127 or 128 grey half a unit.
        let big = image(8, 8, |x, y| {
            if (x + y) % 2 == 0 {
                [255; 4]
            } else {
                [0, 0, 0, 255]
            }
        });
        let flat = |v: u8| image(2, 2, move |_, _| [v, v, v, 255]);
        assert_eq!(error_vs_reference(&flat(0), 2, 2, &big), Some(127.5));
        assert_eq!(error_vs_reference(&flat(255), 2, 2, &big), Some(127.5));
        assert_eq!(error_vs_reference(&flat(128), 2, 2, &big), Some(0.5));
        // Alpha composites over black: a transparent white reference is black.
        let clear = image(8, 8, |_, _| [255, 255, 255, 0]);
        assert_eq!(error_vs_reference(&flat(0), 2, 2, &clear), Some(0.0));
    }

    #[test]
    fn mismatched_sizes_are_no_measurement() {
        let small = image(2, 2, |_, _| [0; 4]);
        assert_eq!(
            error_vs_reference(&small, 2, 2, &image(7, 8, |_, _| [0; 4])),
            None
        );
        assert_eq!(downsample(&[0.0; 9], 3, 1, 2), None);
    }
}
