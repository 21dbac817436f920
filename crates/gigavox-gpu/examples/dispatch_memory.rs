//! `cargo run --release -p gigavox-gpu --example dispatch_memory [FRAMES] [SIZE]`
//!
//! Resident memory of the process over many interactive frames of the Menger sponge on the GPU
//! backend, converged (nothing is produced or uploaded any more), once with the frame uniforms in a
//! uniform buffer and once in a storage buffer. On Mesa's lavapipe the uniform buffer grows by megabytes
//! per frame: lavapipe inlines the values of uniforms that feed branches and compiles a variant of the
//! shader at every dispatch after the buffer was written, keeping each. `RaycastVariant::for_adapter`
//! picks the storage buffer there. Defaults: 200 frames at 64×64.

use std::error::Error;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use gigavox::backend::Backend;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::menger::MengerSponge;
use gigavox::render::View;
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::session::Session;
use gigavox_gpu::shaders::{FrameBinding, RaycastVariant};
use gigavox_gpu::{AdapterPreference, GpuBackend, GpuDevice};
use glam::Vec3;

/// The process's resident set in KiB (Linux), 0 where unknown.
fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

/// Frames warmed up before the first measurement: the pools fill and the pipelines settle.
const WARM_FRAMES: u32 = 20;

/// RSS growth in KiB over `frames` converged frames and the median frame in ms.
fn growth(binding: FrameBinding, frames: u32, size: u32) -> Result<(i64, f64), Box<dyn Error>> {
    let gpu = GpuDevice::new(AdapterPreference::Any)?;
    let variant = RaycastVariant {
        frame: binding,
        ..gpu.raycast_variant()
    };
    let gpu = gpu.with_raycast_variant(variant);
    let producer: Arc<dyn Producer> = Arc::new(MengerSponge::new(27, 5)?);
    let info = producer.info().clone();
    let budget = PoolBudget {
        node_pool_bytes: 8 << 20,
        brick_pool_bytes: 32 << 20,
    };
    let layout = PoolLayout::new(&info.tree, budget, gpu.max_texture_edge())?;
    let backend = GpuBackend::new(info.clone(), layout, &gpu)?;
    if binding == FrameBinding::Uniform {
        println!("{}", backend.description());
    }
    let extent = info.world_extent();
    let tf = TransferFunction::preset("sponge", extent.max_element())?;
    let view = View {
        camera: Camera::framing_from(extent, Vec3::new(0.42, 0.33, 1.0)),
        width: size,
        height: size,
        tf: Arc::new(TfTables::new(&tf)),
        window: Window::IDENTITY,
        settings: Default::default(),
    };
    let mut session = Session::new(producer, backend, Default::default())?;
    for _ in 0..WARM_FRAMES {
        session.frame(&view)?;
    }
    let start = rss_kib();
    let mut ms = Vec::with_capacity(frames as usize);
    for _ in 0..frames {
        let t = Instant::now();
        session.frame(&view)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    Ok((rss_kib() as i64 - start as i64, ms[ms.len() / 2]))
}

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let frames: u32 = args
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200)
        .max(1);
    let size: u32 = args
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64)
        .max(1);
    println!(
        "{frames} converged frames of the sponge at {size}x{size} after {WARM_FRAMES} warm-up frames"
    );
    for binding in [FrameBinding::Uniform, FrameBinding::Storage] {
        match growth(binding, frames, size) {
            Ok((kib, median)) => println!(
                "{binding:?}: RSS {kib:+} KiB ({:+.1} KiB per frame), median frame {median:.1} ms",
                kib as f64 / frames as f64
            ),
            Err(e) => {
                eprintln!("dispatch_memory: {binding:?}: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    ExitCode::SUCCESS
}
