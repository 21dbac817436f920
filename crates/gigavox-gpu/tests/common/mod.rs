//! Shared by the GPU tests: the one way to get an adapter, small analytic producers, scenes and the
//! image comparison.
#![allow(
    dead_code,
    reason = "each test binary uses a different part of this module"
)]

use std::sync::{Arc, OnceLock};

use gigavox::backend::Backend;
use gigavox::brick::{BrickLayout, Voxel, quantize};
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::{NodeClass, ProduceError, Producer, check_request};
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::{ControlPoint, TfTables, TransferFunction, Window};
use gigavox::render::{Image, RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session, StillResult};
use gigavox::tree::{NodeKey, TreeShape};
use gigavox::volume::VolumeInfo;
use gigavox_gpu::{AdapterPreference, GpuDevice};
use glam::Vec3;

/// The shared device of this test binary, or `None` (after printing why) when there is no adapter and
/// `GIGAVOX_REQUIRE_GPU=1` is not set. With it set, a missing adapter fails the test.
pub fn gpu() -> Option<&'static GpuDevice> {
    static GPU: OnceLock<Result<GpuDevice, String>> = OnceLock::new();
    match GPU.get_or_init(|| GpuDevice::new(AdapterPreference::Any).map_err(|e| e.to_string())) {
        Ok(gpu) => Some(gpu),
        Err(e) => {
            if std::env::var("GIGAVOX_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("GIGAVOX_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            println!("skipping: no GPU adapter");
            None
        }
    }
}

/// A field's value at a voxel of a level: `(volume, level, voxel index at that level) → normalised value`.
pub type FieldFn = Box<dyn Fn(&VolumeInfo, u32, [i64; 3]) -> f32 + Send + Sync>;

/// A field given per level: `value(level, voxel index at that level)`, the index clamped into the
/// level's part of the real volume (the border rule at the volume's edge).
pub struct FieldProducer {
    pub info: VolumeInfo,
    pub value: FieldFn,
}

impl std::fmt::Debug for FieldProducer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FieldProducer")
            .field("info", &self.info)
            .finish()
    }
}

impl FieldProducer {
    fn brick(&self, key: NodeKey) -> Vec<Voxel> {
        let tree = self.info.tree;
        let layout = BrickLayout::new(tree.brick_size);
        let e = layout.edge();
        let span = tree.voxel_span(key.level) as i64;
        let level_dims = self.info.dims.map(|d| (d as i64 + span - 1) / span);
        let first = key.first_voxel(tree.brick_size);
        let mut out = vec![0; layout.voxels()];
        for z in 0..e {
            for y in 0..e {
                for x in 0..e {
                    let c = [x, y, z];
                    let idx: [i64; 3] = std::array::from_fn(|a| {
                        (first[a] + c[a] as i64 - 1).clamp(0, level_dims[a] - 1)
                    });
                    out[layout.index(x, y, z)] = quantize((self.value)(&self.info, key.level, idx));
                }
            }
        }
        out
    }
}

impl Producer for FieldProducer {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        let brick = self.brick(key);
        let lo = brick.iter().copied().min().unwrap_or(0);
        let hi = brick.iter().copied().max().unwrap_or(0);
        let terminal = key.level == self.info.tree.finest_level();
        Ok(if lo == hi {
            if lo == 0 {
                NodeClass::EMPTY
            } else {
                NodeClass::constant(gigavox::brick::dequantize(lo))
            }
        } else {
            NodeClass::data(
                gigavox::brick::dequantize(lo),
                gigavox::brick::dequantize(hi),
                terminal,
            )
        })
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        brick.copy_from_slice(&self.brick(key));
        Ok(())
    }
}

/// Tree-space centre of voxel `idx` of `level`.
fn centre(info: &VolumeInfo, level: u32, idx: [i64; 3]) -> Vec3 {
    let res = info.tree.level_resolution(level) as f32;
    Vec3::new(
        (idx[0] as f32 + 0.5) / res,
        (idx[1] as f32 + 0.5) / res,
        (idx[2] as f32 + 0.5) / res,
    )
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scene {
    /// A solid sphere with a soft shell: constant interior and empty outside (constant and empty
    /// nodes), data only near the surface.
    Sdf,
    /// A smooth sum of sines filling the cube (data everywhere).
    Noise,
    /// A small hashed dense grid, non-cubic dims and anisotropic spacing.
    Dense,
}

pub fn producer(scene: Scene, n: u32) -> Arc<FieldProducer> {
    let (m, depth) = if n == 2 { (8, 3) } else { (6, 3) };
    let tree = TreeShape::new(n, m, depth).expect("valid test tree");
    let info = match scene {
        Scene::Sdf | Scene::Noise => VolumeInfo::unit_cube(format!("{scene:?}"), tree),
        Scene::Dense => {
            let res = tree.virtual_resolution();
            VolumeInfo {
                name: "dense".into(),
                tree,
                dims: [res * 3 / 4, res, res * 5 / 8],
                spacing: [1.0, 0.8, 1.5],
                value_range: [0.0, 1.0],
            }
        }
    };
    let value: FieldFn = match scene {
        Scene::Sdf => Box::new(|info, level, idx| {
            let p = centre(info, level, idx);
            let d = (p - Vec3::splat(0.5)).length() - 0.4;
            // Linear shell 0.08 thick: 1 inside, 0 outside.
            (0.5 - d / 0.08).clamp(0.0, 1.0)
        }),
        Scene::Noise => Box::new(|info, level, idx| {
            let p = centre(info, level, idx) * std::f32::consts::TAU;
            let v = (2.0 * p.x).sin() * (3.0 * p.y).cos() + 0.5 * (5.0 * p.z + p.x).sin();
            (0.5 + 0.35 * v).clamp(0.0, 1.0)
        }),
        Scene::Dense => Box::new(|info, level, idx| {
            // The finest voxel under this level voxel's first corner, hashed.
            let span = info.tree.voxel_span(level) as i64;
            let [x, y, z] = idx.map(|i| (i * span) as u64 / 4);
            let h = (x.wrapping_mul(73_856_093)
                ^ y.wrapping_mul(19_349_663)
                ^ z.wrapping_mul(83_492_791))
                % 1000;
            h as f32 / 1000.0
        }),
    };
    Arc::new(FieldProducer { info, value })
}

pub fn transfer(scene: Scene, scene_size: f32) -> Arc<TfTables> {
    let k = 1.0 / scene_size;
    let p = |value: f32, rgb: [f32; 3], e: f32| ControlPoint {
        value,
        rgb,
        extinction: e * k,
    };
    let points = match scene {
        // Transparent below 0.2: empty space and low shells are skipped through the range words.
        Scene::Sdf => vec![
            p(0.0, [0.0; 3], 0.0),
            p(0.2, [0.9, 0.5, 0.2], 0.0),
            p(0.6, [0.9, 0.7, 0.3], 12.0),
            p(1.0, [1.0, 1.0, 0.9], 6.0),
        ],
        Scene::Noise => vec![
            p(0.0, [0.1, 0.2, 0.8], 0.0),
            p(0.5, [0.2, 0.8, 0.3], 2.0),
            p(1.0, [1.0, 0.9, 0.2], 8.0),
        ],
        Scene::Dense => vec![
            p(0.0, [0.0; 3], 0.0),
            p(0.5, [0.6, 0.3, 0.9], 0.0),
            p(1.0, [1.0, 0.6, 0.2], 6.0),
        ],
    };
    Arc::new(TfTables::new(
        &TransferFunction::new(points).expect("valid test transfer function"),
    ))
}

pub fn view(info: &VolumeInfo, tf: Arc<TfTables>, orthographic: bool, shading: Shading) -> View {
    let extent = info.world_extent();
    let mut camera = Camera::framing(extent);
    if orthographic {
        camera.projection = Projection::Orthographic {
            width: extent.length() * 1.05,
        };
    }
    View {
        camera,
        width: 40,
        height: 32,
        tf,
        window: Window::IDENTITY,
        settings: RenderSettings {
            shading,
            ..Default::default()
        },
    }
}

pub fn layout(gpu: &GpuDevice, tree: &TreeShape, brick_pool_bytes: u64) -> PoolLayout {
    PoolLayout::new(
        tree,
        PoolBudget {
            node_pool_bytes: 1 << 20,
            brick_pool_bytes,
        },
        gpu.max_texture_edge().min(2048),
    )
    .expect("test pools fit")
}

pub fn still<B: Backend>(producer: Arc<FieldProducer>, backend: B, view: &View) -> StillResult {
    let mut session =
        Session::new(producer, backend, CacheConfig::default()).expect("session starts");
    session
        .render_still(view, 64, |_| {})
        .expect("still render")
}

/// The agreement criterion: premultiplied channels within 2/255 on ≥ 99 % of pixels, none off by more
/// than 8/255. Returns the worst difference in 1/255 units, or a description of the failure.
pub fn compare(cpu: &Image, gpu: &Image) -> Result<f32, String> {
    assert_eq!((cpu.width, cpu.height), (gpu.width, gpu.height));
    let mut close = 0usize;
    let mut worst = 0.0f32;
    let mut worst_at = 0usize;
    for (i, (a, b)) in cpu.rgba.iter().zip(&gpu.rgba).enumerate() {
        let d = (0..4).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max);
        if d <= 2.0 / 255.0 {
            close += 1;
        }
        if d > worst {
            worst = d;
            worst_at = i;
        }
    }
    let total = cpu.rgba.len();
    let ok = close * 100 >= total * 99 && worst <= 8.0 / 255.0;
    if ok {
        Ok(worst * 255.0)
    } else {
        Err(format!(
            "{close}/{total} pixels within 2/255; worst {:.2}/255 at pixel {worst_at}: cpu {:?} gpu {:?}",
            worst * 255.0,
            cpu.rgba[worst_at],
            gpu.rgba[worst_at]
        ))
    }
}

pub fn assert_converged(result: &StillResult, what: &str) {
    assert_eq!(
        result.convergence,
        Convergence::Converged,
        "{what}: {} passes",
        result.passes
    );
}
