//! Streaming benchmark (numbers for BENCHMARKS.md): orbits with the per-frame budget and asynchronous
//! producers, frames until the view is complete after a jump, and a cold ray-guided still against
//! producing the whole tree up front.
//!
//! `cargo run --release -p gigavox --example streaming [frames]`

use std::sync::Arc;
use std::time::Instant;

use gigavox::backend::CpuBackend;
use gigavox::brick::BrickLayout;
use gigavox::cache::{CacheConfig, FrameBudget, ProductionMode};
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::{Content, Producer};
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, View};
use gigavox::session::Session;
use gigavox::tree::NodeKey;
use rayon::prelude::*;

const SIZE: u32 = 512;
/// Frames allowed for the view to complete after the jump (reported as "> N" when not enough).
const JUMP_FRAMES: u32 = 40;

fn view(p: &dyn Producer, preset: &str) -> View {
    let extent = p.info().world_extent();
    View {
        camera: Camera::framing(extent),
        width: SIZE,
        height: SIZE,
        tf: Arc::new(TfTables::new(
            &TransferFunction::preset(preset, extent.max_element()).expect("preset"),
        )),
        window: Window::IDENTITY,
        settings: RenderSettings::default(),
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn session(p: Arc<dyn Producer>, mode: ProductionMode, budget: FrameBudget) -> Session<CpuBackend> {
    let info = p.info().clone();
    let layout = PoolLayout::new(
        &info.tree,
        PoolBudget::default(),
        gigavox::pool::CPU_MAX_TEXTURE_EDGE,
    )
    .expect("layout");
    Session::new(
        p,
        CpuBackend::new(info, layout),
        CacheConfig { budget, mode },
    )
    .expect("session")
}

fn orbit(name: &str, p: Arc<dyn Producer>, preset: &str, frames: u32) {
    let base = view(&*p, preset);
    let mut s = session(
        p.clone(),
        ProductionMode::Async { workers: 2 },
        FrameBudget::interactive(),
    );
    let mut times = Vec::new();
    let start = Instant::now();
    let mut bricks = 0u64;
    for i in 0..frames {
        let mut v = base.clone();
        v.camera = gigavox::render::camera::orbit(&base.camera, i as f32 / frames as f32);
        let r = s.frame(&v).expect("frame");
        times.push(r.wall_seconds * 1e3);
        bricks += r.cache.bricks_produced;
    }
    let elapsed = start.elapsed().as_secs_f64();
    // A jump: zoom to a quarter of the distance, then count frames until nothing is requested or pending.
    let mut jumped = base.clone();
    jumped.camera.eye = jumped.camera.target + (jumped.camera.eye - jumped.camera.target) * 0.25;
    jumped.camera = gigavox::render::camera::orbit(&jumped.camera, 0.37);
    let mut after_jump = 0;
    loop {
        after_jump += 1;
        let r = s.frame(&jumped).expect("frame");
        if (r.decision.actionable == 0 && s.cache().pending() == 0) || after_jump >= JUMP_FRAMES {
            break;
        }
    }
    let complete = if after_jump >= JUMP_FRAMES {
        format!("> {JUMP_FRAMES}")
    } else {
        after_jump.to_string()
    };
    println!(
        "| {name} orbit | {frames} | {:.1} | {:.0} | {complete} |",
        median(&mut times),
        bricks as f64 / elapsed
    );
}

/// Every data node of the full tree, produced up front (what a renderer without ray guidance loads).
fn whole_tree(p: &dyn Producer) -> (u64, f64) {
    let start = Instant::now();
    let tree = p.info().tree;
    let voxels = BrickLayout::new(tree.brick_size).voxels();
    let mut level = vec![NodeKey::ROOT];
    let mut bricks = 0u64;
    while !level.is_empty() {
        let classes: Vec<(NodeKey, bool, bool)> = level
            .par_iter()
            .map(|&k| {
                let c = p.classify(k).expect("classify");
                let data = matches!(c.content, Content::Data { .. });
                if data {
                    let mut b = vec![0u16; voxels];
                    p.produce_brick(k, &mut b).expect("brick");
                }
                (k, data, c.terminal)
            })
            .collect();
        bricks += classes.iter().filter(|c| c.1).count() as u64;
        level = classes
            .iter()
            .filter(|(_, data, terminal)| *data && !*terminal)
            .flat_map(|(k, _, _)| (0..tree.tile_nodes()).map(move |c| k.child(tree.n, c)))
            .collect();
    }
    (bricks, start.elapsed().as_secs_f64())
}

fn cold_vs_up_front(name: &str, p: Arc<dyn Producer>, preset: &str) {
    let brick_bytes = BrickLayout::new(p.info().tree.brick_size).bytes() as f64;
    let v = view(&*p, preset);
    let mut s = session(
        p.clone(),
        ProductionMode::Deterministic,
        FrameBudget::UNLIMITED,
    );
    let start = Instant::now();
    let still = s.render_still(&v, 100, |_| {}).expect("still");
    let cold = start.elapsed().as_secs_f64();
    let resident = s.cache().occupancy().0 as f64 * brick_bytes;
    let (all, produce) = whole_tree(&*p);
    let up_front = produce + still.last_pass.seconds;
    println!(
        "| {name} | {:.2} s, {:.0} MB | {:.2} s, {:.0} MB | {:.1}× faster, {:.0}× less memory |",
        cold,
        resident / 1e6,
        up_front,
        all as f64 * brick_bytes / 1e6,
        up_front / cold,
        all as f64 * brick_bytes / resident
    );
}

fn main() {
    let frames: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(60);
    println!(
        "Orbit at {SIZE}×{SIZE}, 2 producer threads, budget 256 bricks + 256 tiles per frame:\n"
    );
    println!(
        "| scene | frames | median frame (ms) | bricks produced/s | frames to complete after a jump |"
    );
    println!("| --- | --- | --- | --- | --- |");
    orbit(
        "sponge 19683³",
        Arc::new(MengerSponge::new(27, 7).expect("sponge")),
        "sponge",
        frames,
    );
    orbit(
        "noise 512³",
        Arc::new(NoiseCloud::new(1, 2, 16, 6).expect("noise")),
        "cloud",
        frames,
    );
    println!(
        "\nCold still at {SIZE}×{SIZE} (ray-guided, converged) vs producing the whole tree up front:\n"
    );
    println!("| scene | ray-guided: time, bricks resident | whole tree: time, bricks | ratio |");
    println!("| --- | --- | --- | --- |");
    cold_vs_up_front(
        "noise 512³ (N=2, M=16)",
        Arc::new(NoiseCloud::new(1, 2, 16, 6).expect("noise")),
        "cloud",
    );
    cold_vs_up_front(
        "sponge 2187³ (N=3, M=27)",
        Arc::new(MengerSponge::new(27, 5).expect("sponge")),
        "sponge",
    );
}
