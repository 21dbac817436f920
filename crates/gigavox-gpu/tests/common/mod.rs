//! Shared by the GPU tests: the one way to get an adapter, the scenes (gigavox's own producers at test
//! sizes, with their transfer function presets), views, sessions and the image comparison.
#![allow(
    dead_code,
    reason = "each test binary uses a different part of this module"
)]

use std::sync::{Arc, OnceLock};

use gigavox::backend::Backend;
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::sdf::{SdfProducer, SdfShape};
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{Image, RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session, StillResult};
use gigavox::tree::TreeShape;
use gigavox::volume::VolumeInfo;
use gigavox_gpu::{AdapterPreference, GpuDevice};
use glam::Vec3;

/// Whether a missing adapter fails the test instead of skipping it.
fn gpu_required() -> bool {
    std::env::var("GIGAVOX_REQUIRE_GPU").as_deref() == Ok("1")
}

/// The shared device of this test binary, or `None` (after printing why) when there is no adapter and
/// `GIGAVOX_REQUIRE_GPU=1` is not set. With it set, a missing adapter fails the test.
pub fn gpu() -> Option<&'static GpuDevice> {
    static GPU: OnceLock<Result<GpuDevice, String>> = OnceLock::new();
    match GPU.get_or_init(|| GpuDevice::new(AdapterPreference::Any).map_err(|e| e.to_string())) {
        Ok(gpu) => Some(gpu),
        Err(e) => {
            if gpu_required() {
                panic!("GIGAVOX_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            println!("skipping: no GPU adapter");
            None
        }
    }
}

/// A device of its own, for a test that breaks it (the shared one must stay usable by the others);
/// `None` under the same rule as [`gpu`].
pub fn own_gpu() -> Option<GpuDevice> {
    match GpuDevice::new(AdapterPreference::Any) {
        Ok(gpu) => Some(gpu),
        Err(e) => {
            if gpu_required() {
                panic!("GIGAVOX_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            println!("skipping: no GPU adapter");
            None
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scene {
    /// The Menger sponge (N=3 only): exact box-filtered levels, empty nodes everywhere.
    Sponge,
    /// The fBm noise cloud: data nearly everywhere inside a soft sphere, band-limited coarse levels.
    Noise,
    /// A shell around a signed-distance shape (a torus for N=2, a sphere for N=3): empty and
    /// constant nodes, data near the surface only.
    Sdf,
    /// A raw-like integer volume (u16 for N=2, i16 for N=3) with non-cubic dims and anisotropic
    /// spacing: the dense producer's pyramid, padding beyond the dims, node ranges from data.
    Raw,
}

impl Scene {
    /// The transfer function preset the CLI shows the scene with.
    pub fn preset(self) -> &'static str {
        match self {
            Scene::Sponge => "sponge",
            Scene::Noise => "cloud",
            Scene::Sdf | Scene::Raw => "bone",
        }
    }

    /// The direction the CLI looks at the scene from (the sponge face-on hides its tunnels).
    pub fn view_direction(self) -> Vec3 {
        match self {
            Scene::Sponge => Vec3::new(0.42, 0.33, 1.0),
            _ => Vec3::new(0.55, 0.45, 0.7),
        }
    }
}

/// xorshift: deterministic pseudo-random words without a dependency.
pub fn xorshift(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

/// A CT-like phantom in Hounsfield-style units: air outside an ellipsoidal body of soft tissue holding
/// two bone rods along z, with per-voxel noise so bricks are never smooth.
fn phantom(dims: [u64; 3], x: u64, y: u64, z: u64, noise: f64) -> f64 {
    let c = |i: u64, d: u64| (i as f64 + 0.5) / d as f64 * 2.0 - 1.0;
    let (px, py, pz) = (c(x, dims[0]), c(y, dims[1]), c(z, dims[2]));
    let body = px * px / 0.8 + py * py / 0.6 + pz * pz / 0.9;
    let rod = |cx: f64, cy: f64| ((px - cx).powi(2) + (py - cy).powi(2)).sqrt() < 0.16;
    if body > 1.0 {
        -1000.0 + 20.0 * noise
    } else if (rod(-0.35, 0.0) || rod(0.3, 0.15)) && pz.abs() < 0.75 {
        900.0 + 250.0 * noise
    } else {
        40.0 + 60.0 * noise
    }
}

fn raw_volume(n: u32) -> DenseProducer {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut noise = || (xorshift(&mut state) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
    let (data, dims, spacing, m) = if n == 2 {
        let dims = [37u64, 29, 22];
        let mut v = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    // CT scanners store HU + 1024 as u16.
                    v.push((phantom(dims, x, y, z, noise()) + 1024.0).round() as u16);
                }
            }
        }
        (DenseData::U16(v), dims, [0.9, 0.9, 1.6], 8)
    } else {
        let dims = [41u64, 30, 19];
        let mut v = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    v.push(phantom(dims, x, y, z, noise()).round() as i16);
                }
            }
        }
        (DenseData::I16(v), dims, [0.7, 1.0, 1.3], 9)
    };
    let volume = DenseVolume::new(data, dims, spacing).expect("valid raw test volume");
    DenseProducer::new(volume, n, m).expect("raw test tree")
}

/// The scene's producer at test size: trees of 3 or 4 levels, a few hundred voxels across at most.
pub fn producer(scene: Scene, n: u32) -> Arc<dyn Producer> {
    let (m, depth) = if n == 2 { (8, 4) } else { (9, 3) };
    match scene {
        Scene::Sponge => {
            assert_eq!(n, 3, "the Menger sponge is a 27-tree");
            Arc::new(MengerSponge::new(9, 4).expect("sponge"))
        }
        Scene::Noise => Arc::new(NoiseCloud::new(11, n, m, depth).expect("noise cloud")),
        Scene::Sdf => {
            let shape = if n == 2 {
                SdfShape::torus_shell([0.5; 3], 0.3, 0.12, 0.05)
            } else {
                SdfShape::sphere_shell([0.5; 3], 0.38, 0.06)
            }
            .expect("sdf shape");
            Arc::new(SdfProducer::new(shape, n, m, depth).expect("sdf producer"))
        }
        Scene::Raw => Arc::new(raw_volume(n)),
    }
}

/// The scene's preset, scaled to the volume's largest world extent as the CLI scales it.
pub fn transfer(scene: Scene, info: &VolumeInfo) -> Arc<TfTables> {
    let tf = TransferFunction::preset(scene.preset(), info.world_extent().max_element())
        .expect("preset exists");
    Arc::new(TfTables::new(&tf))
}

/// The identity, except for the raw volume: a CT-style window from air to beyond bone, in data units
/// (HU for i16, HU + 1024 for u16), so soft tissue sits at the bone preset's first ramp.
pub fn window(scene: Scene, info: &VolumeInfo) -> Window {
    if scene != Scene::Raw {
        return Window::IDENTITY;
    }
    let signed = info.value_range[0] < 0.0;
    let (lo, hi) = if signed {
        (-1000.0, 1300.0)
    } else {
        (24.0, 2324.0)
    };
    Window::new(info.value_range, lo, hi).expect("non-empty window")
}

/// A 48×40 view of the whole volume from the scene's direction.
pub fn view(scene: Scene, info: &VolumeInfo, orthographic: bool, shading: Shading) -> View {
    let extent = info.world_extent();
    let mut camera = Camera::framing_from(extent, scene.view_direction());
    if orthographic {
        camera.projection = Projection::Orthographic {
            width: extent.length() * 1.05,
        };
    }
    View {
        camera,
        width: 48,
        height: 40,
        tf: transfer(scene, info),
        window: window(scene, info),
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

pub fn still<B: Backend>(producer: Arc<dyn Producer>, backend: B, view: &View) -> StillResult {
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
