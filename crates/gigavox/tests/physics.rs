//! Physics: a homogeneous slab of extinction σ and thickness L, seen head-on through an orthographic
//! camera with `--shading none`, has opacity 1 − exp(−σL) — for any step size, any level of detail, N=2
//! and N=3. The slab ([`SlabProducer`]) is analytic (an exact box filter at every level), so every level carries
//! the same optical depth and any deviation is the renderer's.

use std::sync::Arc;

use gigavox::backend::CpuBackend;
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::slab::SlabProducer;
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::{ControlPoint, TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session};
use gigavox::tree::TreeShape;
use glam::Vec3;

fn slab_opacity(n: u32, m: u32, depth: u32, lod_bias: f32, step_voxels: f32) -> (f32, f32) {
    let tree = TreeShape::new(n, m, depth).unwrap();
    // Faces on root-voxel boundaries: every level then holds the same step function at its own resolution
    // (box-filter values exactly 0 or 1), whose trilinear reconstruction has its kinks half a voxel from
    // the faces — on the sample grid for steps dividing the voxel, so what remains is the renderer's own
    // error, not the trapezoid rule's. Empty margins of ≥ 2 root voxels keep clamp-to-edge out of it.
    let span = tree.voxel_span(0);
    let root_voxels = tree.brick_size as u64;
    let (z0, z1) = (
        span * (root_voxels * 3 / 8),
        span * (root_voxels * 5 / 8 + 1),
    );
    let spacing = [0.5, 0.5, 0.25];
    let slab = SlabProducer::new(tree, spacing, z0, z1);
    let info = slab.info().clone();
    let thickness = slab.thickness() as f32;
    let sigma = 1.2 / thickness;
    let producer = Arc::new(slab);
    let layout = PoolLayout::new(
        &tree,
        PoolBudget {
            node_pool_bytes: 4 << 20,
            brick_pool_bytes: 64 << 20,
        },
        4096,
    )
    .unwrap();
    let backend = CpuBackend::new(info.clone(), layout);
    let mut session = Session::new(producer, backend, CacheConfig::default()).unwrap();
    let extent = info.world_extent();
    let tf = TransferFunction::new(vec![
        ControlPoint {
            value: 0.0,
            rgb: [1.0; 3],
            extinction: 0.0,
        },
        ControlPoint {
            value: 1.0,
            rgb: [1.0; 3],
            extinction: sigma,
        },
    ])
    .unwrap();
    let view = View {
        camera: Camera {
            eye: Vec3::new(extent.x * 0.5, extent.y * 0.5, -1.0),
            target: Vec3::new(extent.x * 0.5, extent.y * 0.5, 0.0),
            up: Vec3::Y,
            projection: Projection::Orthographic {
                width: extent.x * 0.8,
            },
        },
        width: 8,
        height: 8,
        tf: Arc::new(TfTables::new(&tf)),
        window: Window::IDENTITY,
        settings: RenderSettings {
            lod_bias,
            step_voxels,
            shading: Shading::None,
            termination_opacity: 1.0,
            ..Default::default()
        },
    };
    let still = session.render_still(&view, 64, |_| {}).unwrap();
    assert_eq!(still.convergence, Convergence::Converged);
    let alpha: Vec<f32> = still.image.rgba.iter().map(|p| p[3]).collect();
    let expected = 1.0 - (-sigma * thickness).exp();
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
