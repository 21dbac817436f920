//! Supersampled stills: `spp = S` is the mean of `S` converged stills at the pattern's sub-pixel
//! positions (each rendered with `spp = 1` at that `subpixel`), the first of which is the plain
//! (pixel-centre) image; the result is deterministic.

mod common;

use std::sync::Arc;

use common::*;
use gigavox::producer::Producer;
use gigavox::producer::noise::NoiseCloud;
use gigavox::render::Shading;
use gigavox::render::subpixel::offset;
use gigavox::render::transfer::TransferFunction;

#[test]
fn a_supersampled_still_is_the_mean_of_its_jittered_stills() {
    let p: Arc<dyn Producer> = Arc::new(NoiseCloud::new(3, 2, 8, 5).unwrap());
    let tf = TransferFunction::preset("cloud", 1.0).unwrap();
    let mut view = view_of(&*p, 40, 32, &tf, settings(1.0, Shading::Phong));
    view.settings.spp = 3;
    let still = converge(p.clone(), &view, BIG);
    assert_eq!(still.spp, 3);
    let mut mean = vec![[0.0f32; 4]; still.image.rgba.len()];
    for k in 0..3 {
        let mut one = view.clone();
        one.settings.spp = 1;
        one.settings.subpixel = offset(k);
        let image = converge(p.clone(), &one, BIG).image;
        if k == 0 {
            let mut plain = view.clone();
            plain.settings.spp = 1;
            assert_eq!(
                image,
                converge(p.clone(), &plain, BIG).image,
                "sample 0 is the centre"
            );
        }
        for (m, px) in mean.iter_mut().zip(&image.rgba) {
            for c in 0..4 {
                m[c] += px[c] / 3.0;
            }
        }
    }
    let worst = mean
        .iter()
        .zip(&still.image.rgba)
        .flat_map(|(a, b)| (0..4).map(move |c| (a[c] - b[c]).abs()))
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "differs from the mean by {worst}");
    // The jittered samples differ from the centre one: the mean is not the plain image.
    let plain = converge(
        p.clone(),
        &{
            let mut v = view.clone();
            v.settings.spp = 1;
            v
        },
        BIG,
    );
    assert_ne!(plain.image.rgba, still.image.rgba);
    // Deterministic.
    assert_eq!(converge(p, &view, BIG).image, still.image);
}
