//! The slab physics test on the GPU: a homogeneous slab of extinction σ and thickness L seen head-on
//! (orthographic, no shading) has opacity 1 − exp(−σL), for any step, level of detail and branching.

mod common;

use std::sync::Arc;

use gigavox::cache::CacheConfig;
use gigavox::producer::Producer;
use gigavox::producer::slab::SlabProducer;
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::{ControlPoint, TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session};
use gigavox::tree::TreeShape;
use gigavox_gpu::{GpuBackend, GpuDevice};
use glam::Vec3;

fn slab_opacity(
    gpu: &GpuDevice,
    n: u32,
    m: u32,
    depth: u32,
    lod_bias: f32,
    step: f32,
) -> (f32, f32) {
    let tree = TreeShape::new(n, m, depth).unwrap();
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
    let layout = common::layout(gpu, &tree, 16 << 20);
    let backend = GpuBackend::new(info.clone(), layout, gpu).unwrap();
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
            step_voxels: step,
            shading: Shading::None,
            termination_opacity: 1.0,
            ..Default::default()
        },
    };
    let still = session.render_still(&view, 64, |_| {}).unwrap();
    assert_eq!(still.convergence, Convergence::Converged);
    let expected = 1.0 - (-sigma * thickness).exp();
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
