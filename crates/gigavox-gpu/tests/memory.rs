//! Resident memory stays flat over many frames: 1000 interactive frames and 1000 still passes of a
//! converged view leave the process's RSS within a few MiB of where it was after warming up. On lavapipe a
//! uniform buffer for the frame uniforms grew it by ~6 MB per dispatch (see `FrameBinding`); this file is
//! its own test binary so that no other test's allocations run beside it.

mod common;

use common::{Scene, layout, producer, view};
use gigavox::cache::CacheConfig;
use gigavox::render::Shading;
use gigavox::session::{Convergence, Session};
use gigavox_gpu::GpuBackend;

/// The process's resident set in KiB, from /proc (Linux only; the CI machine's).
fn rss_kib() -> i64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .expect("VmRSS in /proc/self/status")
}

/// Growth allowed over 1000 frames or passes: allocator noise and caches that settle late, three orders
/// of magnitude below the 6 GB the leak made of 1000 frames.
const BOUND_KIB: i64 = 16 << 10;

#[test]
#[cfg(target_os = "linux")]
fn a_thousand_frames_and_a_thousand_still_passes_leave_memory_flat() {
    let Some(gpu) = common::gpu() else { return };
    let producer = producer(Scene::Sponge, 3);
    let info = producer.info().clone();
    let backend =
        GpuBackend::new(info.clone(), layout(gpu, &info.tree, 8 << 20), gpu).expect("gpu backend");
    let mut v = view(Scene::Sponge, &info, false, Shading::Phong);
    (v.width, v.height) = (16, 16);
    v.settings.spp = 1;
    let mut session = Session::new(producer, backend, CacheConfig::default()).expect("session");
    let warm = session.render_still(&v, 64, |_| {}).expect("still");
    assert_eq!(warm.convergence, Convergence::Converged);
    for _ in 0..50 {
        session.frame(&v).expect("frame");
    }

    let before = rss_kib();
    for _ in 0..1000 {
        session.frame(&v).expect("frame");
    }
    let after_frames = rss_kib();
    let mut passes = 0;
    while passes < 1000 {
        let still = session.render_still(&v, 64, |_| {}).expect("still");
        assert_eq!(still.convergence, Convergence::Converged);
        passes += still.passes;
    }
    let after_passes = rss_kib();
    println!(
        "RSS {before} KiB; after 1000 frames {:+} KiB; after {passes} still passes {:+} KiB",
        after_frames - before,
        after_passes - after_frames
    );
    assert!(
        after_frames - before < BOUND_KIB,
        "1000 interactive frames grew RSS by {} KiB",
        after_frames - before
    );
    assert!(
        after_passes - after_frames < BOUND_KIB,
        "{passes} still passes grew RSS by {} KiB",
        after_passes - after_frames
    );
}
