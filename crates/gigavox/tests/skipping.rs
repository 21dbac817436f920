//! Empty-space skipping changes no pixel: transparent nodes and macro cells (walked cell to cell, in the
//! blend between two levels too) are jumped over only where every segment they hold absorbs nothing. The
//! reference is the same view with an extinction too small to show added everywhere, so that nothing is
//! transparent and every sample is taken. Two transfer functions: a visible band between two transparent
//! ones, and transparent only near zero (where the blend's coarser level shows what the finer one does not
//! yet hold: a skip that checked the fine brick's cells alone differs by up to 9/255 there).

mod common;

use std::sync::Arc;

use common::*;
use gigavox::producer::Producer;
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::sdf::{SdfProducer, SdfShape};
use gigavox::render::Shading;
use gigavox::render::transfer::{ControlPoint, TransferFunction};

/// Transparent up to 0.3, a narrow visible band, transparent again above 0.7 (so regions of low and of
/// high values are both skipped, and a ray between them must still pass through the band); `floor`
/// is the extinction everywhere else.
fn banded(scene_size: f32, floor: f32) -> TransferFunction {
    let k = 40.0 / scene_size;
    let point = |value: f32, extinction: f32| ControlPoint {
        value,
        rgb: [0.2 + value * 0.8, 0.6, 1.0 - value * 0.8],
        extinction: extinction.max(floor),
    };
    TransferFunction::new(vec![
        point(0.0, 0.0),
        point(0.3, 0.0),
        point(0.45, k),
        point(0.55, k),
        point(0.7, 0.0),
        point(1.0, 0.0),
    ])
    .unwrap()
}

/// Transparent only at (nearly) zero, visible from just above: the coarser level, which spreads a
/// structure over its neighbours, shows where the finer one is still empty, so a skip inside the blend
/// must check the coarser brick's cells too.
fn near_zero(scene_size: f32, floor: f32) -> TransferFunction {
    let k = 20.0 / scene_size;
    let point = |value: f32, extinction: f32| ControlPoint {
        value,
        rgb: [1.0, 0.8 * value, 0.3],
        extinction: extinction.max(floor),
    };
    TransferFunction::new(vec![
        point(0.0, 0.0),
        point(0.01, 0.0),
        point(0.05, k),
        point(1.0, k),
    ])
    .unwrap()
}

fn check(name: &str, producer: Arc<dyn Producer>, shading: Shading) {
    check_with(name, producer.clone(), shading, banded);
    check_with(&format!("{name} near zero"), producer, shading, near_zero);
}

fn check_with(
    name: &str,
    producer: Arc<dyn Producer>,
    shading: Shading,
    tf: fn(f32, f32) -> TransferFunction,
) {
    let size = producer.info().world_extent().max_element();
    // The default level of detail (bias 1) at about one pixel per finest voxel: rays blend two levels.
    let skipping = view_of(&*producer, 56, 48, &tf(size, 0.0), settings(1.0, shading));
    let every_sample = view_of(&*producer, 56, 48, &tf(size, 1e-12), settings(1.0, shading));
    let fast = converge(producer.clone(), &skipping, BIG);
    let slow = converge(producer, &every_sample, BIG);
    let coverage = slow.image.rgba.iter().filter(|p| p[3] > 0.05).count();
    assert!(
        coverage > 200,
        "{name}: the view shows the band ({coverage} pixels)"
    );
    assert!(
        (fast.rendered.samples as f64) < 0.97 * slow.rendered.samples as f64,
        "{name}: skipping took {} samples of {}",
        fast.rendered.samples,
        slow.rendered.samples
    );
    let (within, worst) = compare(&fast.image, &slow.image, 1);
    assert!(
        within == 1.0,
        "{name}: {:.3}% of channels within 1/255 (worst {worst})",
        within * 100.0
    );
}

#[test]
fn skipping_changes_no_pixel_n2_and_n3() {
    for (n, m, depth) in [(2, 8, 4), (3, 9, 3)] {
        let shape = SdfShape::torus_shell([0.5; 3], 0.3, 0.12, 0.05).unwrap();
        let p: Arc<dyn Producer> = Arc::new(SdfProducer::new(shape, n, m, depth).unwrap());
        check(&format!("torus N={n}"), p.clone(), Shading::None);
        check(&format!("torus N={n} phong"), p, Shading::Phong);
        let cloud: Arc<dyn Producer> = Arc::new(NoiseCloud::new(5, n, m, depth).unwrap());
        check(&format!("noise N={n}"), cloud, Shading::None);
    }
}
