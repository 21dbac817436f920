//! Physics: a homogeneous slab of extinction σ and thickness L, seen head-on through an orthographic
//! camera with `--shading none`, has opacity 1 − exp(−σL) — for any step size, any level of detail, N=2
//! and N=3. The slab ([`SlabProducer::aligned`]) is analytic (an exact box filter at every level), so every level carries
//! the same optical depth and any deviation is the renderer's.

use std::sync::Arc;

use gigavox::backend::CpuBackend;
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::slab::SlabProducer;
use gigavox::render::{RenderSettings, Shading};
use gigavox::session::{Convergence, Session};
use gigavox::tree::TreeShape;

fn slab_opacity(n: u32, m: u32, depth: u32, lod_bias: f32, step_voxels: f32) -> (f32, f32) {
    let tree = TreeShape::new(n, m, depth).unwrap();
    let slab = SlabProducer::aligned(tree, [0.5, 0.5, 0.25]);
    let info = slab.info().clone();
    let optical_depth: f32 = 1.2;
    let view = slab.head_on_view(
        optical_depth,
        RenderSettings {
            lod_bias,
            step_voxels,
            shading: Shading::None,
            termination_opacity: 1.0,
            ..Default::default()
        },
    );
    let layout = PoolLayout::new(
        &tree,
        PoolBudget {
            node_pool_bytes: 4 << 20,
            brick_pool_bytes: 64 << 20,
        },
        gigavox::pool::CPU_MAX_TEXTURE_EDGE,
    )
    .unwrap();
    let backend = CpuBackend::new(info.clone(), layout);
    let mut session = Session::new(Arc::new(slab), backend, CacheConfig::default()).unwrap();
    let still = session.render_still(&view, 64, |_| {}).unwrap();
    assert_eq!(still.convergence, Convergence::Converged);
    let alpha: Vec<f32> = still.image.rgba.iter().map(|p| p[3]).collect();
    let expected = 1.0 - (-optical_depth).exp();
    let worst = alpha
        .iter()
        .map(|a| (a - expected).abs())
        .fold(0.0, f32::max);
    (worst, expected)
}

#[test]
fn slab_opacity_is_beer_lambert_for_every_step_lod_and_branching() {
    for (n, m, depth) in [(2, 8, 6), (3, 9, 4)] {
        for lod_bias in [1e-4, 1.0, 2.5, 4.0, 30.0] {
            for step in [0.25, 0.5, 1.0] {
                let (worst, expected) = slab_opacity(n, m, depth, lod_bias, step);
                assert!(
                    worst < 1e-3,
                    "N={n} M={m} depth={depth} lod_bias={lod_bias} step={step}: off by {worst} from {expected}"
                );
            }
        }
    }
}

#[test]
fn slab_opacity_holds_for_steps_off_the_voxel_grid_at_full_detail() {
    // A slab 64+ voxels thick: a step that does not divide the voxel (0.6 and 0.9 voxels along z, whose
    // spacing is half the widest) leaves only the trapezoid error of the
    // two ramps, far below the tolerance.
    for (n, m, depth) in [(2, 8, 6), (3, 9, 4)] {
        for step in [0.3, 0.45] {
            let (worst, expected) = slab_opacity(n, m, depth, 1e-4, step);
            assert!(
                worst < 1e-3,
                "N={n} step={step}: off by {worst} from {expected}"
            );
        }
    }
}
