//! `cargo run --release -p gigavox-gpu --example gpu_vs_cpu [size]`: milliseconds per converged frame
//! of the GPU and CPU backends on the same scene (the tests' N=3 noise field, Phong shading).

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use common::{Scene, layout, producer, transfer, view};
use gigavox::backend::{Backend, CpuBackend};
use gigavox::cache::CacheConfig;
use gigavox::render::Shading;
use gigavox::session::Session;
use gigavox_gpu::GpuBackend;

const FRAMES: u32 = 10;

fn ms_per_frame<B: Backend>(backend: B, view: &gigavox::render::View) -> (String, f64) {
    let producer = producer(Scene::Noise, 3);
    let description = backend.description();
    let mut session =
        Session::new(producer, backend, CacheConfig::default()).expect("session starts");
    session.render_still(view, 64, |_| {}).expect("converges");
    let start = Instant::now();
    for _ in 0..FRAMES {
        session.frame(view).expect("frame");
    }
    (
        description,
        start.elapsed().as_secs_f64() * 1e3 / FRAMES as f64,
    )
}

fn main() {
    let size: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let Some(gpu) = common::gpu() else { return };
    let info = producer(Scene::Noise, 3).info.clone();
    let layout = layout(gpu, &info.tree, 64 << 20);
    let mut view = view(
        &info,
        transfer(Scene::Noise, info.world_extent().max_element()),
        false,
        Shading::Phong,
    );
    view.width = size;
    view.height = size;
    let backend = GpuBackend::new(info.clone(), layout, gpu).expect("gpu backend");
    for (description, ms) in [
        ms_per_frame(backend, &view),
        ms_per_frame(CpuBackend::new(info.clone(), layout), &view),
    ] {
        println!(
            "{size}x{size} {}: {ms:.1} ms/frame ({description})",
            info.tree
        );
    }
}
