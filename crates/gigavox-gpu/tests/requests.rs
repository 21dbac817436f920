//! Ray-guided requests on the GPU: from a cold cache, the compacted lists equal the CPU backend's as sets
//! (frame by frame, with both caches fed the same way), and a small brick pool still converges to the
//! CPU's image while a too-small one terminates.

mod common;

use std::collections::BTreeSet;

use common::{Scene, compare, layout, producer, still, transfer, view};
use gigavox::backend::{Backend, CpuBackend};
use gigavox::brick::BrickLayout;
use gigavox::cache::{CacheConfig, CacheManager};
use gigavox::pool::{Feedback, Request, RequestKind};
use gigavox::render::Shading;
use gigavox::render::camera::{Camera, Projection};
use gigavox::session::{Convergence, Session};
use gigavox::tree::NodeKey;
use gigavox_gpu::GpuBackend;
use glam::Vec3;

fn sets(f: &Feedback) -> (BTreeSet<u32>, BTreeSet<u32>, BTreeSet<Request>) {
    (
        f.used_tiles.iter().copied().collect(),
        f.used_slots.iter().copied().collect(),
        f.requests.iter().copied().collect(),
    )
}

#[test]
fn compacted_feedback_equals_the_cpu_backends_frame_by_frame() {
    let Some(gpu) = common::gpu() else { return };
    for (scene, n) in [(Scene::Sdf, 2), (Scene::Noise, 3)] {
        let producer = producer(scene, n);
        let info = producer.info.clone();
        let layout = layout(gpu, &info.tree, 16 << 20);
        let view = view(
            &info,
            transfer(scene, info.world_extent().max_element()),
            false,
            Shading::Phong,
        );
        let mut cpu = CpuBackend::new(info.clone(), layout);
        let mut gpu_backend = GpuBackend::new(info.clone(), layout, gpu).unwrap();
        let mut cpu_cache =
            CacheManager::new(producer.clone(), layout, CacheConfig::default()).unwrap();
        let mut gpu_cache =
            CacheManager::new(producer.clone(), layout, CacheConfig::default()).unwrap();
        let initial = cpu_cache.take_initial_updates().unwrap();
        cpu.apply(&initial).unwrap();
        gpu_backend
            .apply(&gpu_cache.take_initial_updates().unwrap())
            .unwrap();
        let mut saw_requests = false;
        for frame in 1..=4 {
            cpu.apply(&cpu_cache.begin_frame(frame)).unwrap();
            gpu_backend.apply(&gpu_cache.begin_frame(frame)).unwrap();
            let a = cpu.render(&view, frame).unwrap().feedback;
            let b = gpu_backend.render(&view, frame).unwrap().feedback;
            // Pool indices depend on allocation order, which follows request order (screen order on the
            // CPU, node order on the GPU), so compare what they name: tree keys.
            let keyed = |cache: &CacheManager, f: &Feedback| -> BTreeSet<(NodeKey, RequestKind)> {
                f.requests
                    .iter()
                    .map(|r| (cache.node_key(r.node), r.kind))
                    .collect()
            };
            let tiles = |cache: &CacheManager, f: &Feedback| -> BTreeSet<NodeKey> {
                f.used_tiles
                    .iter()
                    .map(|&t| cache.node_key(t * layout.tile_nodes))
                    .collect()
            };
            assert_eq!(
                keyed(&cpu_cache, &a),
                keyed(&gpu_cache, &b),
                "{scene:?} frame {frame}: requests"
            );
            assert_eq!(
                tiles(&cpu_cache, &a),
                tiles(&gpu_cache, &b),
                "{scene:?} frame {frame}: used tiles"
            );
            if frame == 1 {
                // From the same cold start the pools are identical: even the indices agree.
                assert_eq!(sets(&a), sets(&b), "{scene:?} frame 1");
            }
            assert_eq!(
                a.used_slots.len(),
                b.used_slots.len(),
                "{scene:?} frame {frame}: used slots"
            );
            assert_eq!(b.used_slots.len(), sets(&b).1.len(), "deduplicated");
            assert_eq!(b.requests.len(), sets(&b).2.len(), "deduplicated");
            // Three counts, then one word per used tile, used slot and requesting node.
            let nodes: BTreeSet<u32> = b.requests.iter().map(|r| r.node).collect();
            let words = 3 + b.used_tiles.len() + b.used_slots.len() + nodes.len();
            assert_eq!(b.bytes_read_back, 4 * words as u64);
            saw_requests |= !a.requests.is_empty();
            cpu_cache.end_frame(&a);
            gpu_cache.end_frame(&b);
        }
        assert!(saw_requests, "{scene:?}: the cold cache asked for nothing");
    }
}

/// A narrow view down +z through the column of the unit cube around `(x, y)`.
fn column_view(base: &gigavox::render::View, x: f32, y: f32) -> gigavox::render::View {
    let mut view = base.clone();
    view.camera = Camera {
        eye: Vec3::new(x, y, -0.6),
        target: Vec3::new(x, y, 0.5),
        up: Vec3::Y,
        projection: Projection::Perspective {
            fov_y_degrees: 12.0,
        },
    };
    view
}

#[test]
fn a_small_brick_pool_streams_to_the_cpu_image_and_a_tiny_one_terminates() {
    let Some(gpu) = common::gpu() else { return };
    let scene = Scene::Noise;
    let producer = producer(scene, 2);
    let info = producer.info.clone();
    let base = view(
        &info,
        transfer(scene, info.world_extent().max_element()),
        false,
        Shading::Phong,
    );
    // Two views of disjoint columns: the pool holds either working set but not both, so the second
    // still render must evict the first one's bricks.
    let (first, second) = (column_view(&base, 0.2, 0.2), column_view(&base, 0.8, 0.75));
    let big = layout(gpu, &info.tree, 16 << 20);
    let mut working_sets = [0usize; 2];
    let mut reference = None;
    for (i, view) in [&first, &second].into_iter().enumerate() {
        let mut session = Session::new(
            producer.clone(),
            CpuBackend::new(info.clone(), big),
            CacheConfig::default(),
        )
        .unwrap();
        let result = session
            .render_still(view, 64, |report| {
                working_sets[i] = report.working_set_slots
            })
            .unwrap();
        assert_eq!(result.convergence, Convergence::Converged);
        reference = Some(result.image);
    }
    let reference = reference.expect("two views rendered");

    let brick_bytes = BrickLayout::new(info.tree.brick_size).bytes() as u64;
    let needed = *working_sets.iter().max().unwrap_or(&0) as u64;
    // The near-cubic slot grid rounds the budget down by a few slots.
    let small = layout(gpu, &info.tree, (needed + 8) * brick_bytes);
    assert!(
        (small.slots() as usize) < working_sets[0] + working_sets[1]
            && small.slots() as u64 > needed,
        "{small:?}: working sets {working_sets:?}"
    );
    let mut session = Session::new(
        producer.clone(),
        GpuBackend::new(info.clone(), small, gpu).unwrap(),
        CacheConfig::default(),
    )
    .unwrap();
    for view in [&first, &second] {
        let result = session.render_still(view, 64, |_| {}).unwrap();
        assert_eq!(result.convergence, Convergence::Converged);
        if std::ptr::eq(view, &second) {
            if let Err(e) = compare(&reference, &result.image) {
                panic!("small pool ({} slots): {e}", small.slots());
            }
        }
    }
    assert!(
        session.cache().stats().bricks_evicted > 0,
        "the pool never had to evict"
    );

    let tiny = layout(gpu, &info.tree, 3 * brick_bytes);
    let result = still(
        producer,
        GpuBackend::new(info.clone(), tiny, gpu).unwrap(),
        &first,
    );
    assert!(
        matches!(
            result.convergence,
            Convergence::PoolTooSmall | Convergence::PassLimit
        ),
        "{:?}",
        result.convergence
    );
}
