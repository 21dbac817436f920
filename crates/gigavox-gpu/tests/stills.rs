//! Resumable still rays on the GPU (`GpuBackend::render_still_pass`): a still under a brick pool of a
//! twentieth of the view's working set converges to the GPU's own unlimited-pool still bit for bit (the
//! same code path whatever the pool: rays stop and resume instead of falling back to coarser data) and to
//! the CPU oracle's still within the agreement bound; and an unlimited still equals an interactive frame
//! rendered after it over the converged pools, whose rays all run uninterrupted in one pass, bit for bit
//! (resumed rays = uninterrupted rays), and an interactive frame within the agreement bound (still passes
//! filter bricks in software, slot-independently; frames use the hardware filter).

mod common;

use std::sync::Arc;

use common::{Scene, assert_converged, compare, layout, still, view};
use gigavox::backend::CpuBackend;
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolLayout, STILL_MIN_SLOTS};
use gigavox::producer::Producer;
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::render::{Image, Shading, View};
use gigavox::session::{Convergence, Session, StillResult};
use gigavox_gpu::{GpuBackend, GpuDevice};

/// Passes a still may take: a twentieth of the working set takes hundreds.
const MAX_PASSES: u32 = 20_000;

/// `layout` with exactly `slots` brick slots in one row (the tests' pools are a few dozen at most).
fn with_slots(mut layout: PoolLayout, slots: u32) -> PoolLayout {
    layout.slot_grid = [slots, 1, 1];
    layout
}

/// How two images differ: pixels that differ and the largest channel difference, for failure messages.
fn differences(a: &Image, b: &Image) -> String {
    let mut pixels = 0;
    let mut worst = 0.0f32;
    for (p, q) in a.rgba.iter().zip(&b.rgba) {
        if p != q {
            pixels += 1;
            worst = (0..4).map(|c| (p[c] - q[c]).abs()).fold(worst, f32::max);
        }
    }
    format!("{pixels} pixels differ, by up to {worst:e}")
}

/// The unlimited-pool GPU still of `view`, whose rays stop and resume; then, over the converged pools, a
/// still whose rays all run uninterrupted in one pass, which must give the same image bit for bit, and an
/// interactive frame, which must want nothing. Returns the still and the frame's working set.
fn unlimited_gpu_still(
    gpu: &GpuDevice,
    producer: &Arc<dyn Producer>,
    layout: PoolLayout,
    view: &View,
    what: &str,
) -> (StillResult, usize) {
    let info = producer.info().clone();
    let backend = GpuBackend::new(info, layout, gpu).expect("gpu backend");
    let mut session =
        Session::new(producer.clone(), backend, CacheConfig::default()).expect("session starts");
    let result = session
        .render_still(view, MAX_PASSES, |_| {})
        .expect("still render");
    assert_converged(&result, what);
    assert!(
        result.passes > 1,
        "{what}: rays stopped and resumed at least once"
    );
    // Over the converged pools a still again runs in one pass, no ray stopping: every ray uninterrupted.
    let again = session
        .render_still(view, MAX_PASSES, |_| {})
        .expect("still render");
    assert_converged(&again, what);
    assert_eq!(again.passes, 1, "{what}: nothing was missing");
    assert_eq!(again.last_pass.rays_stopped, 0);
    assert!(
        again.image.rgba == result.image.rgba,
        "{what}: resumed rays = uninterrupted rays, bit for bit (colour): {}",
        differences(&again.image, &result.image)
    );
    assert!(
        again.image.depth == result.image.depth,
        "{what}: resumed rays = uninterrupted rays, bit for bit (depth)"
    );
    // The same samples too: a resumed ray skips transparent macro cells where an uninterrupted one does
    // (its state carries whether the previous sample absorbed anything).
    assert_eq!(
        again.rendered.samples, result.rendered.samples,
        "{what}: resumed rays take the samples uninterrupted rays take"
    );
    // An interactive frame now wants nothing and shows the same image, up to the hardware filter's
    // rounding (still passes filter in software, slot-independently: see raycast/sample.wgsl).
    let frame = session.frame(view).expect("interactive frame");
    assert_eq!(
        frame.decision.actionable, 0,
        "{what}: after the still nothing is missing"
    );
    match compare(&result.image, &frame.image) {
        Ok(worst) => println!(
            "{what}: interactive frame vs still: {}, worst {worst:.4}/255",
            differences(&result.image, &frame.image)
        ),
        Err(e) => panic!("{what}: interactive frame vs still: {e}"),
    }
    (result, frame.working_set_slots)
}

/// `scene`'s view at `size`² pixels, sharpened by `lod_bias` so that it needs many bricks.
fn a_twentieth_of_the_working_set(
    scene: Scene,
    producer: Arc<dyn Producer>,
    lod_bias: f32,
    size: u32,
) {
    let Some(gpu) = common::gpu() else { return };
    let info = producer.info().clone();
    let n = info.tree.n;
    let big = layout(gpu, &info.tree, 16 << 20);
    let mut view = view(scene, &info, false, Shading::Phong);
    (view.width, view.height) = (size, size);
    view.settings.lod_bias = lod_bias;
    let what = format!("{scene:?} N={n} {size}² lod_bias={lod_bias}");

    let (unlimited, working_set) = unlimited_gpu_still(gpu, &producer, big, &view, &what);
    let slots = (working_set as u32 / 20).max(STILL_MIN_SLOTS);
    assert!(
        working_set >= 60,
        "{what}: the view needs many bricks ({working_set})"
    );

    let small = with_slots(big, slots);
    let backend = GpuBackend::new(info.clone(), small, gpu).expect("gpu backend");
    let mut session =
        Session::new(producer.clone(), backend, CacheConfig::default()).expect("session starts");
    let mut passes = 0u32;
    let bounded = session
        .render_still(&view, MAX_PASSES, |f| {
            passes += 1;
            assert!(f.slots_in_use <= slots, "the pool never grows");
        })
        .expect("still render");
    println!(
        "{what}: working set {working_set} slots, pool {slots}: {} passes (unlimited {}), bricks \
         produced {} ({} again after eviction), evicted {}",
        bounded.passes,
        unlimited.passes,
        bounded.cache.bricks_produced,
        bounded.cache.bricks_reproduced,
        bounded.cache.bricks_evicted,
    );
    assert_eq!(
        bounded.convergence,
        Convergence::Converged,
        "{what}: {slots} slots, {passes} passes"
    );
    assert!(
        bounded.cache.bricks_evicted > 0,
        "{what}: the pool was small"
    );
    let pixels = u64::from(view.width * view.height);
    assert_eq!(
        bounded.rays_finished_per_pass.iter().sum::<u64>(),
        pixels,
        "{what}: every ray finishes exactly once"
    );
    assert!(
        bounded.image.rgba == unlimited.image.rgba,
        "{what}: small-pool still = unlimited still, bit for bit (colour): {}",
        differences(&unlimited.image, &bounded.image)
    );
    assert!(
        bounded.image.depth == unlimited.image.depth,
        "{what}: small-pool still = unlimited still, bit for bit (depth)"
    );
    assert_eq!(
        bounded.rendered.samples, unlimited.rendered.samples,
        "{what}: small-pool still = unlimited still, sample for sample"
    );

    let cpu = still(producer.clone(), CpuBackend::new(info.clone(), big), &view);
    assert_converged(&cpu, &what);
    match compare(&cpu.image, &bounded.image) {
        Ok(worst) => println!("{what}: worst channel difference to the CPU {worst:.3}/255"),
        Err(e) => panic!("{what}: {e}"),
    }
}

// Deeper trees than the other GPU tests' (those of gigavox's own small-pool tests), so that a 40–48 px
// view needs well over 60 bricks.

#[test]
fn a_twentieth_pool_converges_exactly_sponge_n3() {
    let sponge = Arc::new(MengerSponge::new(9, 6).expect("sponge"));
    a_twentieth_of_the_working_set(Scene::Sponge, sponge, 1.0 / 3.0, 48);
}

#[test]
fn a_twentieth_pool_converges_exactly_noise_n2() {
    let noise = Arc::new(NoiseCloud::new(5, 2, 8, 6).expect("noise cloud"));
    a_twentieth_of_the_working_set(Scene::Noise, noise, 0.5, 40);
}
