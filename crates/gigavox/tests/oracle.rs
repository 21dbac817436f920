//! Oracle: with the level of detail forced to the finest level, the tree renderer (kd-restart, bricks,
//! borders, constant and transparent-node skipping, streaming passes) matches the brute-force dense
//! marcher — no tree, same transfer function, same step — within 1/255 per channel on ≥ 99.5 % of pixels.

mod common;

use std::sync::Arc;

use common::*;
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::sdf::{SdfProducer, SdfShape};
use gigavox::render::Shading;
use gigavox::render::dense::render_dense;
use gigavox::render::transfer::{ControlPoint, TransferFunction};

fn tf_for(scene_size: f32) -> TransferFunction {
    // Extinction chosen so rays cross a few optical depths: colours and partial opacities are visible.
    let k = 12.0 / scene_size;
    TransferFunction::new(vec![
        ControlPoint {
            value: 0.0,
            rgb: [0.0, 0.0, 0.0],
            extinction: 0.0,
        },
        ControlPoint {
            value: 0.2,
            rgb: [0.1, 0.2, 0.9],
            extinction: 0.0,
        },
        ControlPoint {
            value: 0.5,
            rgb: [0.9, 0.5, 0.1],
            extinction: 0.6 * k,
        },
        ControlPoint {
            value: 1.0,
            rgb: [1.0, 1.0, 0.9],
            extinction: 1.5 * k,
        },
    ])
    .unwrap()
}

fn check(name: &str, producer: Arc<dyn Producer>, shading: Shading, orthographic: bool) {
    let grid = FinestGrid::of(&*producer);
    let size = producer.info().world_extent().max_element();
    let mut view = view_of(&*producer, 48, 40, &tf_for(size), settings(1e-4, shading));
    if orthographic {
        view = ortho(view);
    }
    let tree = converge(producer, &view, BIG);
    assert_eq!(
        tree.convergence,
        gigavox::session::Convergence::Converged,
        "{name}"
    );
    let (dense, _) = render_dense(&grid, &view);
    let (within, worst) = compare(&tree.image, &dense, 1);

    let coverage = dense.rgba.iter().filter(|p| p[3] > 0.01).count();
    assert!(
        coverage > 100,
        "{name}: the view shows the volume ({coverage} pixels)"
    );
    assert!(
        within >= 0.995,
        "{name}: {:.2}% of channels within 1/255 (worst {worst})",
        within * 100.0
    );
}

/// A reproducible random field (no smoothness at all: the hardest case for borders and filtering).
fn random_field(dims: [u64; 3], spacing: [f64; 3], n: u32, m: u32) -> Arc<dyn Producer> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let count = (dims[0] * dims[1] * dims[2]) as usize;
    let data: Vec<u8> = (0..count)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            // Sparse: most voxels empty, so constant and transparent nodes appear.
            if state % 3 == 0 {
                (state >> 40) as u8
            } else {
                0
            }
        })
        .collect();
    let volume = DenseVolume::new(DenseData::U8(data), dims, spacing).unwrap();
    Arc::new(DenseProducer::new(volume, n, m).unwrap())
}

#[test]
fn random_field_non_cubic_anisotropic_n2_and_n3() {
    for (n, m) in [(2, 8), (3, 9)] {
        let p = random_field([50, 23, 37], [1.0, 1.5, 0.7], n, m);
        check(&format!("random N={n}"), p, Shading::None, false);
    }
    check(
        "random N=2 phong ortho",
        random_field([30, 41, 19], [0.5, 0.5, 1.25], 2, 4),
        Shading::Phong,
        true,
    );
}

#[test]
fn sdf_shape_n2_and_n3() {
    for (n, m, depth) in [(2, 8, 4), (3, 9, 3)] {
        let shape = SdfShape::torus_shell([0.5; 3], 0.3, 0.12, 0.05).unwrap();
        let p: Arc<dyn Producer> = Arc::new(SdfProducer::new(shape, n, m, depth).unwrap());
        check(&format!("torus N={n}"), p.clone(), Shading::None, false);
        check(&format!("torus N={n} phong"), p, Shading::Phong, true);
    }
}

#[test]
fn noise_volume_n2_and_n3() {
    for (n, m, depth) in [(2, 8, 4), (3, 9, 3)] {
        let p: Arc<dyn Producer> = Arc::new(NoiseCloud::new(7, n, m, depth).unwrap());
        check(&format!("noise N={n}"), p, Shading::None, false);
    }
    // A noise field sampled into a non-cubic dense volume with anisotropic spacing.
    let cloud = NoiseCloud::new(3, 2, 8, 4).unwrap();
    let grid = FinestGrid::of(&cloud);
    let dims = [60u64, 44, 28];
    let volume = DenseVolume::from_fn(dims, [0.8, 1.0, 1.6], |x, y, z| {
        grid.values[(x + 64 * (y + 64 * z)) as usize]
    })
    .unwrap();
    check(
        "noise dense 60x44x28",
        Arc::new(DenseProducer::new(volume, 2, 8).unwrap()),
        Shading::None,
        false,
    );
}
