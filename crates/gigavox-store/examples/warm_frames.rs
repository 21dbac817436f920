//! Warm interactive frames of a store, for profiling the caster: one converged still fills the pools,
//! then frames along a small orbit are timed (`perf record` this).
//!
//! `cargo run --release -p gigavox-store --example warm_frames -- STORE [frames] [size] [shading: phong|none] [orbit: 1]`
//!
//! `orbit` scales the camera's turn per frame (one turn in 120 frames at 1); at 0 every frame renders the
//! still's view, so nothing is produced and only the caster is timed.

use std::sync::Arc;
use std::time::Instant;

use gigavox::backend::CpuBackend;
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, Shading, View};
use gigavox::session::Session;
use gigavox_store::StoreProducer;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let store = args
        .get(1)
        .ok_or("usage: warm_frames STORE [frames] [size] [phong|none] [orbit]")?;
    let frames: u32 = args.get(2).map_or(Ok(10), |s| s.parse())?;
    let size: u32 = args.get(3).map_or(Ok(512), |s| s.parse())?;
    let shading = match args.get(4).map(String::as_str) {
        Some("none") => Shading::None,
        _ => Shading::Phong,
    };
    let orbit: f32 = args.get(5).map_or(Ok(1.0), |s| s.parse())?;
    let producer: Arc<dyn Producer> = Arc::new(StoreProducer::open(store)?);
    let info = producer.info().clone();
    let extent = info.world_extent();
    let tf = TransferFunction::preset("bone", extent.max_element())?;
    let layout = PoolLayout::new(
        &info.tree,
        PoolBudget {
            brick_pool_bytes: 1 << 30,
            ..PoolBudget::default()
        },
        gigavox::pool::CPU_MAX_TEXTURE_EDGE,
    )?;
    let view = View {
        camera: Camera::framing_from(extent, glam::Vec3::new(0.55, 0.45, 0.7)),
        width: size,
        height: size,
        tf: Arc::new(TfTables::new(&tf)),
        window: Window::new(info.value_range, 0.0, 4095.0)?,
        settings: RenderSettings {
            shading,
            ..Default::default()
        },
    };
    let mut session = Session::new(
        producer,
        CpuBackend::new(info, layout),
        CacheConfig::default(),
    )?;
    session.render_still(&view, 64, |_| {})?;
    let mut times = Vec::new();
    let mut cast_times = Vec::new();
    let mut samples = 0u64;
    let mut last = None;
    for k in 1..=frames {
        let mut v = view.clone();
        let q = glam::Quat::from_axis_angle(
            v.camera.up.normalize(),
            k as f32 / 120.0 * std::f32::consts::TAU * orbit,
        );
        v.camera.eye = v.camera.target + q * (v.camera.eye - v.camera.target);
        let start = Instant::now();
        let frame = session.frame(&v)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        cast_times.push(frame.render.seconds * 1e3);
        samples += frame.render.samples;
        last = Some(frame.render);
    }
    let total: f64 = times.iter().sum();
    times.sort_by(f64::total_cmp);
    cast_times.sort_by(f64::total_cmp);
    println!(
        "{frames} warm frames {size}²: median {:.1} ms (casting {:.1} ms), {:.1} Msamples/s",
        times[times.len() / 2],
        cast_times[cast_times.len() / 2],
        samples as f64 / total / 1e3
    );
    if let Some(r) = last {
        println!(
            "last frame: {} rays, {} samples, {} descents ({} reused), nodes visited per level {:?}",
            r.rays, r.samples, r.descents, r.descents_reused, r.nodes_visited
        );
    }
    Ok(())
}
