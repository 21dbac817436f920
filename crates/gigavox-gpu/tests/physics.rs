//! The slab physics test on the GPU: a homogeneous slab of extinction σ and thickness L seen head-on
//! (orthographic, no shading) has opacity 1 − exp(−σL), for any step, level of detail and branching.

mod common;

use std::sync::Arc;

use gigavox::cache::CacheConfig;
use gigavox::producer::Producer;
use gigavox::producer::slab::SlabProducer;
use gigavox::render::{RenderSettings, Shading};
use gigavox::session::{Convergence, Session};
use gigavox::tree::TreeShape;
use gigavox_gpu::{GpuBackend, GpuDevice};

fn slab_opacity(
    gpu: &GpuDevice,
    n: u32,
    m: u32,
    depth: u32,
    lod_bias: f32,
    step: f32,
) -> (f32, f32) {
    let tree = TreeShape::new(n, m, depth).unwrap();
    let slab = SlabProducer::aligned(tree, [0.5, 0.5, 0.25]);
    let info = slab.info().clone();
    let optical_depth: f32 = 1.2;
    let view = slab.head_on_view(
        optical_depth,
        RenderSettings {
            lod_bias,
            step_voxels: step,
            shading: Shading::None,
            termination_opacity: 1.0,
            ..Default::default()
        },
    );
    let layout = common::layout(gpu, &tree, 16 << 20);
    let backend = GpuBackend::new(info.clone(), layout, gpu).unwrap();
    let mut session = Session::new(Arc::new(slab), backend, CacheConfig::default()).unwrap();
    let still = session.render_still(&view, 64, |_| {}).unwrap();
    assert_eq!(still.convergence, Convergence::Converged);
    let expected = 1.0 - (-optical_depth).exp();
    let worst = still
        .image
        .rgba
        .iter()
        .map(|p| (p[3] - expected).abs())
        .fold(0.0, f32::max);
    (worst, expected)
}

#[test]
fn slab_opacity_is_beer_lambert_on_the_gpu() {
    let Some(gpu) = common::gpu() else { return };
    for (n, m, depth) in [(2, 8, 5), (3, 9, 3)] {
        for lod_bias in [1e-4, 1.0, 4.0, 30.0] {
            for step in [0.25, 0.5, 1.0] {
                let (worst, expected) = slab_opacity(gpu, n, m, depth, lod_bias, step);
                assert!(
                    worst < 1e-3,
                    "N={n} lod_bias={lod_bias} step={step}: off by {worst} from {expected}"
                );
            }
        }
    }
}
