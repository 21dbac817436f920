//! The non-blocking frame path the web viewer uses (`GpuBackend::submit_frame` + `collect`, with
//! `Session::begin_pass`/`end_pass` and a `StillRun`): a still driven pass by pass that way, under a pool
//! small enough to take many passes, is bit for bit the blocking `Session::render_still` of the same
//! view, and so is an interactive frame; a second submission while a frame is in flight is refused.

mod common;

use common::{Scene, layout, producer, view};
use gigavox::cache::CacheConfig;
use gigavox::pool::STILL_MIN_SLOTS;
use gigavox::render::Shading;
use gigavox::session::Session;
use gigavox_gpu::GpuBackend;

#[test]
fn a_still_collected_without_waiting_equals_the_blocking_still() {
    let Some(gpu) = common::gpu() else { return };
    let producer = producer(Scene::Sponge, 3);
    let info = producer.info().clone();
    let mut small = layout(gpu, &info.tree, 64 << 20);
    small.slot_grid = [STILL_MIN_SLOTS.max(6), 1, 1];
    let mut v = view(Scene::Sponge, &info, false, Shading::Phong);
    v.settings.spp = 2;

    let backend = GpuBackend::new(info.clone(), small, gpu).expect("gpu backend");
    let mut blocking = Session::new(producer.clone(), backend, CacheConfig::default()).unwrap();
    let expected = blocking.render_still(&v, 10_000, |_| {}).unwrap();
    assert!(
        expected.passes > 4,
        "the small pool takes many passes ({})",
        expected.passes
    );

    let backend = GpuBackend::new(info.clone(), small, gpu).expect("gpu backend");
    let mut session = Session::new(producer.clone(), backend, CacheConfig::default()).unwrap();
    let mut run = session.begin_still(&v, 10_000).unwrap();
    let mut polls_before_ready = 0u32;
    let result = loop {
        let (pass_view, restart, _) = run.next_pass();
        let pass = session.begin_pass().unwrap();
        session
            .backend_mut()
            .submit_frame(&pass_view, pass.frame, Some(restart))
            .unwrap();
        assert!(session.backend().in_flight());
        assert!(
            session
                .backend_mut()
                .submit_frame(&pass_view, pass.frame, Some(false))
                .is_err(),
            "one frame in flight at a time"
        );
        let frame = loop {
            if let Some(frame) = session.backend_mut().collect().unwrap() {
                break frame;
            }
            polls_before_ready += 1;
            std::thread::yield_now();
        };
        assert!(!session.backend().in_flight());
        let report = session.end_pass(pass, frame);
        if let Some(result) = run.absorb(&report, session.cache()) {
            break result;
        }
    };
    session.end_still();
    assert_eq!(result.passes, expected.passes);
    assert_eq!(result.convergence, expected.convergence);
    assert_eq!(result.spp, 2);
    assert!(
        result.image.rgba == expected.image.rgba,
        "the same image bit for bit"
    );
    // Two mappings per frame, each needing the GPU to finish: some polls found them not ready.
    eprintln!("{polls_before_ready} polls found a frame not ready yet");

    // An interactive frame over the same pools, both ways.
    let frame_blocking = blocking.frame(&v).unwrap();
    let pass = session.begin_pass().unwrap();
    session
        .backend_mut()
        .submit_frame(&v, pass.frame, None)
        .unwrap();
    let frame = loop {
        if let Some(frame) = session.backend_mut().collect().unwrap() {
            break frame;
        }
    };
    let report = session.end_pass(pass, frame);
    assert!(report.image.rgba == frame_blocking.image.rgba);
    assert_eq!(report.render.rays, frame_blocking.render.rays);
}
