//! Ray-guided streaming: bounded pools, convergence to the unlimited-pool image, graceful thrashing, and
//! asynchronous producers that never stall a frame.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::*;
use gigavox::cache::{CacheConfig, FrameBudget, ProductionMode};
use gigavox::pool::PoolBudget;
use gigavox::producer::latency::Delayed;
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::{ProduceError, Producer};
use gigavox::render::camera::Camera;
use gigavox::render::transfer::TransferFunction;
use gigavox::render::{Shading, View};
use gigavox::session::{Convergence, StillResult};
use gigavox::tree::NodeKey;

fn orbit(view: &View, fraction: f32) -> View {
    let c = view.camera;
    let q = glam::Quat::from_axis_angle(c.up.normalize(), fraction * std::f32::consts::TAU);
    View {
        camera: Camera {
            eye: c.target + q * (c.eye - c.target),
            ..c
        },
        ..view.clone()
    }
}

fn sponge_view(p: &dyn Producer, size: u32) -> View {
    view_of(
        p,
        size,
        size,
        &TransferFunction::preset("sponge", 1.0).unwrap(),
        settings(1.0, Shading::Phong),
    )
}

#[test]
fn a_fly_through_of_a_huge_scene_stays_within_a_32_mib_brick_pool() {
    // 27·3^6 = 19683³ virtual voxels (≥ 8192³).
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(27, 7).unwrap());
    let budget = PoolBudget {
        node_pool_bytes: 4 << 20,
        brick_pool_bytes: 32 << 20,
    };
    let config = CacheConfig {
        budget: FrameBudget::interactive(),
        mode: ProductionMode::Deterministic,
    };
    let mut s = session(p.clone(), budget, config);
    let layout = *s.cache().layout();
    assert!(layout.brick_pool_bytes() <= 32 << 20);
    let base = sponge_view(&*p, 48);
    for i in 0..12 {
        // Fly in while orbiting: the working set keeps changing.
        let mut v = orbit(&base, i as f32 / 12.0);
        v.camera.eye = v.camera.target + (v.camera.eye - v.camera.target) * (1.0 - 0.06 * i as f32);
        let r = s.frame(&v).unwrap();
        assert!(
            r.slots_in_use <= layout.slots(),
            "frame {i}: {} slots in use of {}",
            r.slots_in_use,
            layout.slots()
        );
        assert!(r.tiles_in_use <= layout.tiles);
        assert!(r.working_set_slots <= layout.slots() as usize);
    }
    assert!(
        s.cache().stats().bricks_evicted > 0 || s.cache().occupancy().0 < layout.slots(),
        "pool either evicted or had room"
    );
}

/// The unlimited-pool still of `view`, and its working set: the bricks an interactive frame over the
/// converged pools uses (a still's last pass reports none: its rays finish without stopping).
fn unlimited_still(p: &Arc<dyn Producer>, view: &View) -> (StillResult, usize) {
    let mut s = session(p.clone(), BIG, CacheConfig::default());
    let r = s.render_still(view, 400, |_| {}).unwrap();
    assert_eq!(r.convergence, Convergence::Converged);
    let frame = s.frame(view).unwrap();
    assert_eq!(
        frame.decision.actionable, 0,
        "after the still nothing is missing"
    );
    // An interactive frame marches every ray in one go, with nothing missing: the resumed rays of the
    // still (stopped and continued over many passes) did exactly the same operations.
    assert_eq!(
        frame.image.rgba, r.image.rgba,
        "still = uninterrupted rays, bit for bit"
    );
    assert_eq!(frame.image.depth, r.image.depth);
    (r, frame.working_set_slots)
}

/// Renders `view` with unlimited pools; then, in a session whose brick pool holds little more than the
/// larger of the two views' working sets, first the opposite view and then `view`: the second render has
/// to evict the first one's bricks and must still give exactly the unlimited image, bit for bit.
fn converged_equals_unlimited(p: Arc<dyn Producer>, view: &View) {
    let other = orbit(view, 0.5);
    let (unlimited, w_view) = unlimited_still(&p, view);
    let (_, w_other) = unlimited_still(&p, &other);
    let slots = (w_view.max(w_other) + 8) as u32;
    let mut s = session_with_slots(p.clone(), slots, CacheConfig::default());
    let first = s.render_still(&other, 400, |_| {}).unwrap();
    assert_eq!(first.convergence, Convergence::Converged);
    let bounded = s.render_still(view, 400, |_| {}).unwrap();
    assert_eq!(bounded.convergence, Convergence::Converged);
    assert!(
        bounded.cache.bricks_evicted > 0,
        "the small pool really was small: it had to evict"
    );
    assert!(s.cache().occupancy().0 <= s.cache().layout().slots());
    assert_eq!(bounded.image.rgba, unlimited.image.rgba, "bit-identical");
}

#[test]
fn a_small_pool_converges_to_exactly_the_unlimited_image_n3() {
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 6).unwrap());
    let mut view = sponge_view(&*p, 64);
    view.settings.lod_bias = 0.5;
    converged_equals_unlimited(p, &view);
}

#[test]
fn a_small_pool_converges_to_exactly_the_unlimited_image_n2() {
    let p: Arc<dyn Producer> = Arc::new(NoiseCloud::new(5, 2, 8, 6).unwrap());
    let tf = TransferFunction::preset("cloud", 1.0).unwrap();
    let view = view_of(&*p, 64, 64, &tf, settings(0.5, Shading::Phong));
    converged_equals_unlimited(p, &view);
}

/// GigaVoxels' multi-pass update with locked pixels: a brick pool of a twentieth of the view's working
/// set (never below the stated minimum) converges to the unlimited-pool still bit for bit, colour and
/// depth, re-producing bricks it had to evict and saying so.
fn a_twentieth_of_the_working_set_converges_exactly(p: Arc<dyn Producer>, view: &View) {
    let (unlimited, working_set) = unlimited_still(&p, view);
    let slots = (working_set as u32 / 20).max(gigavox::pool::STILL_MIN_SLOTS);
    assert!(
        working_set >= 60,
        "the view needs many bricks ({working_set})"
    );
    let mut s = session_with_slots(p.clone(), slots, CacheConfig::default());
    let mut passes = 0;
    let r = s
        .render_still(view, 100_000, |f| {
            passes += 1;
            assert!(f.slots_in_use <= slots, "the pool never grows");
        })
        .unwrap();
    assert_eq!(r.convergence, Convergence::Converged, "{slots} slots");
    assert_eq!(r.image.rgba, unlimited.image.rgba, "bit-identical colour");
    assert_eq!(r.image.depth, unlimited.image.depth, "bit-identical depth");
    assert_eq!(r.passes, passes);
    let pixels = u64::from(view.width * view.height);
    assert_eq!(
        r.rays_finished_per_pass.iter().sum::<u64>(),
        pixels,
        "every ray finishes exactly once"
    );
    assert!(
        r.cache.bricks_reproduced > 0 && r.cache.bricks_produced > unlimited.cache.bricks_produced,
        "a pool this small re-produces bricks, and the stats count them: {:?}",
        r.cache
    );
    assert!(
        (r.cache.bricks_produced - r.cache.bricks_reproduced) as usize >= working_set,
        "distinct bricks produced cover what the image uses"
    );
}

#[test]
fn a_twentieth_pool_converges_exactly_sponge_n3_perspective() {
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 6).unwrap());
    let mut view = sponge_view(&*p, 48);
    view.settings.lod_bias = 1.0 / 3.0;
    a_twentieth_of_the_working_set_converges_exactly(p, &view);
}

#[test]
fn a_twentieth_pool_converges_exactly_sponge_n3_orthographic() {
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 6).unwrap());
    let mut view = ortho(orbit(&sponge_view(&*p, 48), 0.1));
    view.settings.lod_bias = 1.0 / 3.0;
    a_twentieth_of_the_working_set_converges_exactly(p, &view);
}

#[test]
fn a_twentieth_pool_converges_exactly_noise_n2() {
    let p: Arc<dyn Producer> = Arc::new(NoiseCloud::new(5, 2, 8, 6).unwrap());
    let tf = TransferFunction::preset("cloud", 1.0).unwrap();
    let view = view_of(&*p, 48, 48, &tf, settings(0.5, Shading::Phong));
    a_twentieth_of_the_working_set_converges_exactly(p, &view);
}

#[test]
fn the_minimum_pool_of_three_bricks_converges_exactly() {
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 5).unwrap());
    let mut view = sponge_view(&*p, 24);
    view.settings.lod_bias = 0.5;
    let (unlimited, _) = unlimited_still(&p, &view);
    let mut s = session_with_slots(
        p.clone(),
        gigavox::pool::STILL_MIN_SLOTS,
        CacheConfig::default(),
    );
    let r = s.render_still(&view, 100_000, |_| {}).unwrap();
    assert_eq!(r.convergence, Convergence::Converged);
    assert_eq!(r.image.rgba, unlimited.image.rgba, "bit-identical");
    assert_eq!(r.image.depth, unlimited.image.depth);
}

#[test]
fn pools_below_the_still_minimum_are_refused_up_front() {
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 6).unwrap());
    let view = sponge_view(&*p, 16);
    let mut s = session_with_slots(
        p,
        gigavox::pool::STILL_MIN_SLOTS - 1,
        CacheConfig::default(),
    );
    let mut passes = 0;
    let e = s.render_still(&view, 100, |_| passes += 1).unwrap_err();
    assert_eq!(passes, 0, "no pass was rendered");
    let message = e.to_string();
    assert!(
        message.contains("at least 3 bricks") && message.contains("hold 2 bricks"),
        "{message}"
    );
}

#[test]
fn interactive_frames_with_a_pool_smaller_than_the_working_set_show_coarser_data_not_holes() {
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 6).unwrap());
    // A view one level sharper than the default rule, so that its working set is well above the pool.
    let mut view = sponge_view(&*p, 40);
    view.settings.lod_bias = 1.0 / 3.0;
    let full = converge(p.clone(), &view, BIG);
    let brick = gigavox::brick::BrickLayout::new(9).bytes() as u64;
    let mut s = session(
        p,
        PoolBudget {
            node_pool_bytes: 1 << 20,
            brick_pool_bytes: 24 * brick,
        },
        CacheConfig::default(),
    );
    let mut last = None;
    for _ in 0..40 {
        last = Some(s.frame(&view).unwrap());
    }
    let r = last.expect("frames were rendered");
    assert!(r.decision.actionable > 0, "the view wants more than fits");
    // Inside the silhouette (every neighbour shows matter too): at the silhouette a ray's chord through
    // the volume can be shorter than one step of a coarse fallback level, which then takes a single
    // sample and composites nothing.
    let w = view.width as usize;
    let solid = |i: usize| full.image.rgba.get(i).is_some_and(|p| p[3] > 0.05);
    let inside = |i: usize| {
        let (x, y) = (i % w, i / w);
        x > 0 && y > 0 && solid(i - 1) && solid(i + 1) && solid(i - w) && solid(i + w)
    };
    for (i, (a, b)) in r.image.rgba.iter().zip(&full.image.rgba).enumerate() {
        if b[3] > 0.05 && inside(i) {
            assert!(
                a[3] > 0.0,
                "pixel {i}: the full image shows matter ({}) but the thrashing one has a hole",
                b[3]
            );
        }
    }
}

#[test]
fn frames_never_wait_for_slow_producers_and_the_view_converges_when_the_camera_stops() {
    let inner = MengerSponge::new(9, 5).unwrap();
    let view = sponge_view(&inner, 32);
    let p: Arc<dyn Producer> = Arc::new(Delayed::new(Arc::new(inner), Duration::from_millis(50)));
    let config = CacheConfig {
        budget: FrameBudget::interactive(),
        mode: ProductionMode::Async { workers: 2 },
    };
    let mut s = session(p.clone(), BIG, config);
    let mut frames_with_work_in_flight = 0;
    for i in 0..8 {
        let r = s.frame(&orbit(&view, i as f32 / 40.0)).unwrap();
        // Each brick takes 50 ms and two workers share them: a frame that returns while productions are
        // still in flight did not wait for them.
        if s.cache().pending() > 0 {
            frames_with_work_in_flight += 1;
        }
        assert!(
            r.image.rgba.iter().any(|p| p[3] > 0.0),
            "frame {i} shows (coarse) data"
        );
    }
    assert!(
        frames_with_work_in_flight >= 4,
        "frames went on while producers worked ({frames_with_work_in_flight})"
    );
    // The camera stops: the still loop converges to the deterministic image.
    let stopped = orbit(&view, 7.0 / 40.0);
    let still = s.render_still(&stopped, 200, |_| {}).unwrap();
    assert_eq!(still.convergence, Convergence::Converged);
    let reference = converge(Arc::new(MengerSponge::new(9, 5).unwrap()), &stopped, BIG);
    assert_eq!(still.image.rgba, reference.image.rgba);
}

/// A producer whose data arrives later, as over a browser's `fetch`: each node's first two calls
/// (its children's classification, its brick) answer [`ProduceError::Later`], as when the reads have
/// only started; later calls answer. The root is at hand from the start.
#[derive(Debug)]
struct Fetching {
    inner: Arc<dyn Producer>,
    asked: std::sync::Mutex<std::collections::HashMap<(NodeKey, bool), u32>>,
}

impl Fetching {
    fn arrived(&self, key: NodeKey, brick: bool) -> Result<(), ProduceError> {
        let mut asked = self.asked.lock().unwrap();
        let count = asked.entry((key, brick)).or_insert(0);
        *count += 1;
        if *count <= 2 {
            Err(ProduceError::Later {
                key,
                what: "its read".into(),
            })
        } else {
            Ok(())
        }
    }
}

impl Producer for Fetching {
    fn info(&self) -> &gigavox::volume::VolumeInfo {
        self.inner.info()
    }
    fn classify(&self, key: NodeKey) -> Result<gigavox::producer::NodeClass, ProduceError> {
        // A subdivision classifies the N³ children together: their reads are the parent's. The root's
        // class and brick are made when the session starts, before any frame, so they are at hand.
        if let Some(parent) = key.parent(self.inner.info().tree.n) {
            self.arrived(parent, false)?;
        }
        self.inner.classify(key)
    }
    fn produce_brick(
        &self,
        key: NodeKey,
        brick: &mut [gigavox::brick::Voxel],
    ) -> Result<(), ProduceError> {
        if key != NodeKey::ROOT {
            self.arrived(key, true)?;
        }
        self.inner.produce_brick(key, brick)
    }
}

#[test]
fn a_still_waits_for_data_on_its_way_and_converges_to_the_image_of_data_at_hand() {
    let inner: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 5).unwrap());
    let view = sponge_view(&*inner, 32);
    let reference = converge(inner.clone(), &view, BIG);
    let p: Arc<dyn Producer> = Arc::new(Fetching {
        inner,
        asked: Default::default(),
    });
    let mut s = session(p, BIG, CacheConfig::default());
    let still = s.render_still(&view, 400, |_| {}).unwrap();
    assert_eq!(
        still.convergence,
        Convergence::Converged,
        "not taken for a stall"
    );
    assert!(still.cache.awaiting_data > 0, "the producer did say later");
    assert_eq!(still.cache.produce_errors, 0, "later is not an error");
    assert!(s.cache().failures().is_empty(), "no node given up");
    assert_eq!(still.image.rgba, reference.image.rgba, "bit-identical");
}
