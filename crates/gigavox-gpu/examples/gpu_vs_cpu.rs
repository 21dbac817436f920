//! `cargo run --release -p gigavox-gpu --example gpu_vs_cpu [sponge|noise|sdf|all] [size] [phong|none|scatter]`
//!
//! Milliseconds per converged, warm frame of the GPU and CPU backends on the same scene, camera and
//! transfer function (the CLI's defaults for the scene; Phong shading unless named), as the median of 5 frames after
//! `Session::render_still` has converged, printed as a table with the GPU/CPU ratio. `frame` is the
//! whole `Session::frame` (cache bookkeeping included), `render` the backend's `render` alone (rays,
//! compaction and read-back on the GPU). Defaults: `all` at 512×512.

use std::error::Error;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use gigavox::backend::{Backend, CpuBackend};
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::sdf::{SdfProducer, SdfShape};
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session};
use gigavox_gpu::{AdapterPreference, GpuBackend, GpuDevice};
use glam::Vec3;

const TIMED_FRAMES: usize = 5;
const MAX_PASSES: u32 = 200;
const SCENES: [&str; 3] = ["sponge", "noise", "sdf"];

/// A scene as the CLI shows it by default: producer, transfer function preset, view direction.
struct Scene {
    name: &'static str,
    producer: Arc<dyn Producer>,
    preset: &'static str,
    direction: Vec3,
}

fn scene(name: &'static str) -> Result<Scene, Box<dyn Error>> {
    let three_quarter = Vec3::new(0.55, 0.45, 0.7);
    Ok(match name {
        "sponge" => Scene {
            name,
            producer: Arc::new(MengerSponge::new(27, 7)?),
            preset: "sponge",
            direction: Vec3::new(0.42, 0.33, 1.0),
        },
        "noise" => Scene {
            name,
            producer: Arc::new(NoiseCloud::new(0, 2, 16, 6)?),
            preset: "cloud",
            direction: three_quarter,
        },
        "sdf" => Scene {
            name,
            producer: Arc::new(SdfProducer::new(
                SdfShape::sphere_shell([0.5; 3], 0.38, 0.04)?,
                2,
                16,
                7,
            )?),
            preset: "bone",
            direction: three_quarter,
        },
        other => return Err(format!("unknown scene {other:?} (scenes: {SCENES:?} or all)").into()),
    })
}

/// Median milliseconds of [`TIMED_FRAMES`] frames once `render_still` has converged — whole frames and
/// the backend's render alone — and the backend's description.
fn converged_ms<B: Backend>(
    producer: Arc<dyn Producer>,
    backend: B,
    view: &View,
) -> Result<([f64; 2], String), Box<dyn Error>> {
    let description = backend.description();
    let mut session = Session::new(producer, backend, CacheConfig::default())?;
    let still = session.render_still(view, MAX_PASSES, |_| {})?;
    if still.convergence != Convergence::Converged {
        return Err(format!(
            "{description}: no convergence ({:?} after {} passes)",
            still.convergence, still.passes
        )
        .into());
    }
    let (mut frame_ms, mut render_ms) = (Vec::new(), Vec::new());
    for _ in 0..TIMED_FRAMES {
        let start = Instant::now();
        let report = session.frame(view)?;
        frame_ms.push(start.elapsed().as_secs_f64() * 1e3);
        render_ms.push(report.render.seconds * 1e3);
    }
    let median = |mut ms: Vec<f64>| {
        ms.sort_by(f64::total_cmp);
        ms[TIMED_FRAMES / 2]
    };
    Ok(([median(frame_ms), median(render_ms)], description))
}

fn run(names: &[&'static str], size: u32, shading: Shading) -> Result<(), Box<dyn Error>> {
    let gpu = GpuDevice::new(AdapterPreference::Any)?;
    println!("{size}x{size}, {shading:?}, median of {TIMED_FRAMES} converged frames");
    println!(
        "{:<7} {:<36} {:>10} {:>10} {:>8} {:>11} {:>11} {:>8}",
        "scene", "tree", "gpu frame", "cpu frame", "gpu/cpu", "gpu render", "cpu render", "gpu/cpu"
    );
    let mut backends = None;
    for &name in names {
        let scene = scene(name)?;
        let info = scene.producer.info().clone();
        let extent = info.world_extent();
        let tf = TransferFunction::preset(scene.preset, extent.max_element())?;
        let view = View {
            camera: Camera::framing_from(extent, scene.direction),
            width: size,
            height: size,
            tf: Arc::new(TfTables::new(&tf)),
            window: Window::IDENTITY,
            settings: RenderSettings {
                shading,
                ..Default::default()
            },
        };
        let layout = PoolLayout::new(
            &info.tree,
            PoolBudget {
                node_pool_bytes: 32 << 20,
                brick_pool_bytes: 256 << 20,
            },
            gpu.max_texture_edge(),
        )?;
        let ([gpu_frame, gpu_render], gpu_name) = converged_ms(
            scene.producer.clone(),
            GpuBackend::new(info.clone(), layout, &gpu)?,
            &view,
        )?;
        let ([cpu_frame, cpu_render], cpu_name) = converged_ms(
            scene.producer.clone(),
            CpuBackend::new(info.clone(), layout),
            &view,
        )?;
        backends.get_or_insert((gpu_name, cpu_name));
        println!(
            "{:<7} {:<36} {gpu_frame:>10.1} {cpu_frame:>10.1} {:>8.2} {gpu_render:>11.1} {cpu_render:>11.1} {:>8.2}",
            scene.name,
            info.tree.to_string(),
            gpu_frame / cpu_frame,
            gpu_render / cpu_render
        );
    }
    if let Some((gpu_name, cpu_name)) = backends {
        println!("ms per frame; backends: {gpu_name} / {cpu_name}");
    }
    Ok(())
}

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let names: Vec<&'static str> = match args.next().as_deref() {
        None | Some("all") => SCENES.to_vec(),
        Some(name) => match SCENES.iter().find(|&&s| s == name) {
            Some(&s) => vec![s],
            None => {
                eprintln!("gpu_vs_cpu: unknown scene {name:?} (scenes: {SCENES:?} or all)");
                return ExitCode::from(2);
            }
        },
    };
    let size = match args.next().map(|s| s.parse::<u32>()) {
        None => 512,
        Some(Ok(size)) if size > 0 => size,
        Some(_) => {
            eprintln!("gpu_vs_cpu: the size must be a positive integer");
            return ExitCode::from(2);
        }
    };
    let shading = match args.next().as_deref() {
        None | Some("phong") => Shading::Phong,
        Some("none") => Shading::None,
        Some("scatter") => Shading::Scatter,
        Some(other) => {
            eprintln!("gpu_vs_cpu: unknown shading {other:?} (phong, none, scatter)");
            return ExitCode::from(2);
        }
    };
    match run(&names, size, shading) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gpu_vs_cpu: {e}");
            ExitCode::FAILURE
        }
    }
}
