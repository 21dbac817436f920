//! Ray-guided requests on the GPU: from a cold cache, the compacted lists equal the CPU backend's as sets
//! (frame by frame, with both caches fed the same way); the bytes read back are the counts and the lists;
//! `apply` writes only what the updates list; and a small brick pool still converges to the CPU's image
//! while one below the still minimum is refused up front.

mod common;

use std::collections::BTreeSet;
use std::sync::Arc;

use common::{Scene, compare, layout, producer, view};
use gigavox::backend::{Backend, CpuBackend};
use gigavox::brick::BrickLayout;
use gigavox::cache::{CacheConfig, CacheManager};
use gigavox::pool::{Feedback, PoolLayout, PoolUpdates, Request, RequestKind};
use gigavox::producer::Producer;
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::{Shading, View};
use gigavox::session::{Convergence, Session};
use gigavox::tree::NodeKey;
use gigavox_gpu::{GpuBackend, UploadCounters};
use glam::Vec3;

fn sets(f: &Feedback) -> (BTreeSet<u32>, BTreeSet<u32>, BTreeSet<Request>) {
    (
        f.used_tiles.iter().copied().collect(),
        f.used_slots.iter().copied().collect(),
        f.requests.iter().copied().collect(),
    )
}

/// What the GPU reads back for `f`: three counts, then one word per used tile, used slot and requesting
/// node (a node's subdivision and brick requests share one packed entry).
fn expected_bytes_read_back(f: &Feedback) -> u64 {
    let nodes: BTreeSet<u32> = f.requests.iter().map(|r| r.node).collect();
    12 + 4 * (f.used_tiles.len() + f.used_slots.len() + nodes.len()) as u64
}

#[test]
fn compacted_feedback_equals_the_cpu_backends_frame_by_frame() {
    let Some(gpu) = common::gpu() else { return };
    for (scene, n) in [(Scene::Sponge, 3), (Scene::Noise, 2)] {
        let producer = producer(scene, n);
        let info = producer.info().clone();
        let layout = layout(gpu, &info.tree, 16 << 20);
        let view = view(scene, &info, false, Shading::Phong);
        let mut cpu = CpuBackend::new(info.clone(), layout);
        let mut gpu_backend = GpuBackend::new(info.clone(), layout, gpu).unwrap();
        let mut cpu_cache =
            CacheManager::new(producer.clone(), layout, CacheConfig::default()).unwrap();
        let mut gpu_cache =
            CacheManager::new(producer.clone(), layout, CacheConfig::default()).unwrap();
        cpu.apply(&cpu_cache.take_initial_updates().unwrap())
            .unwrap();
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
            saw_requests |= !a.requests.is_empty();
            cpu_cache.end_frame(&a);
            gpu_cache.end_frame(&b);
        }
        assert!(saw_requests, "{scene:?}: the cold cache asked for nothing");
    }
}

#[test]
fn bytes_read_back_are_the_three_counts_and_the_compacted_lists() {
    let Some(gpu) = common::gpu() else { return };
    let scene = Scene::Sponge;
    let producer = producer(scene, 3);
    let info = producer.info().clone();
    let layout = layout(gpu, &info.tree, 16 << 20);
    let view = view(scene, &info, false, Shading::None);
    let mut backend = GpuBackend::new(info.clone(), layout, gpu).unwrap();
    let mut cache = CacheManager::new(producer.clone(), layout, CacheConfig::default()).unwrap();
    backend
        .apply(&cache.take_initial_updates().unwrap())
        .unwrap();

    // Frame 1 from a cold cache: only the root tile is resident and its nodes ask for everything the
    // view needs below them. The count is exact, not a bound: 12 + 4·(tiles + slots + requests).
    backend.apply(&cache.begin_frame(1)).unwrap();
    let first = backend.render(&view, 1).unwrap().feedback;
    assert_eq!(
        first.used_tiles,
        vec![0],
        "a cold frame uses the root tile only"
    );
    assert!(!first.requests.is_empty());
    assert_eq!(first.bytes_read_back, expected_bytes_read_back(&first));
    let entries = first
        .requests
        .iter()
        .map(|r| r.node)
        .collect::<BTreeSet<_>>()
        .len();
    assert_eq!(
        first.bytes_read_back,
        12 + 4 * (1 + first.used_slots.len() + entries) as u64
    );
    cache.end_frame(&first);

    // Feed the cache until the rays stop asking; that frame reads back the counts and the used lists.
    let mut last = first;
    for frame in 2..=32 {
        backend.apply(&cache.begin_frame(frame)).unwrap();
        last = backend.render(&view, frame).unwrap().feedback;
        assert_eq!(last.bytes_read_back, expected_bytes_read_back(&last));
        cache.end_frame(&last);
        if last.requests.is_empty() && cache.pending() == 0 {
            break;
        }
    }
    assert!(last.requests.is_empty(), "the view never converged");
    assert_eq!(
        last.bytes_read_back,
        12 + 4 * (last.used_tiles.len() + last.used_slots.len()) as u64
    );
}

/// What `apply(updates)` must write: 12 bytes per tile node, each brick's texels in the texture's
/// format, its normals (4 bytes each, Rgba8Snorm) and its macro-cell ranges (4 bytes per cell), 8 bytes
/// per patch, and one submission when there is anything at all.
fn expected_uploads(
    updates: &PoolUpdates,
    layout: &PoolLayout,
    texel_bytes: u32,
) -> UploadCounters {
    let tile_nodes = layout.tile_nodes;
    let brick_bytes: usize = updates
        .bricks
        .iter()
        .map(|b| {
            b.voxels.len() * texel_bytes as usize
                + b.normals.len() * 4
                + layout.cells_per_brick() * 4
        })
        .sum();
    UploadCounters {
        tiles: updates.tiles.len() as u64,
        bricks: updates.bricks.len() as u64,
        patches: updates.patches.len() as u64,
        bytes: (updates.tiles.len() * tile_nodes as usize * 12
            + brick_bytes
            + updates.patches.len() * 8) as u64,
        submissions: u64::from(!updates.is_empty()),
    }
}

fn delta(after: UploadCounters, before: UploadCounters) -> UploadCounters {
    UploadCounters {
        tiles: after.tiles - before.tiles,
        bricks: after.bricks - before.bricks,
        patches: after.patches - before.patches,
        bytes: after.bytes - before.bytes,
        submissions: after.submissions - before.submissions,
    }
}

#[test]
fn apply_writes_only_the_listed_tiles_bricks_and_patches() {
    let Some(gpu) = common::gpu() else { return };
    let scene = Scene::Noise;
    let producer = producer(scene, 2);
    let info = producer.info().clone();
    let layout = layout(gpu, &info.tree, 16 << 20);
    let view = view(scene, &info, true, Shading::Phong);
    let mut backend = GpuBackend::new(info.clone(), layout, gpu).unwrap();
    let texel_bytes = backend.brick_format().bytes_per_voxel();
    // The CPU backend takes the same updates: its node pool is what the GPU's must hold, word for word.
    let mut cpu = CpuBackend::new(info.clone(), layout);
    let mut cache = CacheManager::new(producer.clone(), layout, CacheConfig::default()).unwrap();
    assert_eq!(backend.uploads(), UploadCounters::default());
    let mut total = UploadCounters::default();
    // Tiles never written hold whatever each backend starts with; no ray reads them.
    let mut written = BTreeSet::new();
    let mut check = |updates: &PoolUpdates, backend: &mut GpuBackend, what: &str| {
        let before = backend.uploads();
        backend.apply(updates).unwrap();
        cpu.apply(updates).unwrap();
        let moved = delta(backend.uploads(), before);
        assert_eq!(
            moved,
            expected_uploads(updates, &layout, texel_bytes),
            "{what}"
        );
        total.tiles += moved.tiles;
        total.bricks += moved.bricks;
        total.patches += moved.patches;
        written.extend(updates.tiles.iter().map(|t| t.tile));
        let gpu_nodes = backend.read_nodes().unwrap();
        let tile_nodes = layout.tile_nodes as usize;
        for &tile in &written {
            let nodes = tile as usize * tile_nodes..(tile as usize + 1) * tile_nodes;
            assert_eq!(
                gpu_nodes[nodes.clone()],
                cpu.pools().nodes[nodes],
                "{what}: tile {tile}"
            );
        }
    };
    check(
        &cache.take_initial_updates().unwrap(),
        &mut backend,
        "initial",
    );
    for frame in 1..=8 {
        let updates = cache.begin_frame(frame);
        check(&updates, &mut backend, &format!("frame {frame}"));
        let feedback = backend.render(&view, frame).unwrap().feedback;
        cache.end_frame(&feedback);
    }
    // Nothing changes: nothing is written, not even an empty submission.
    let before = backend.uploads();
    backend.apply(&PoolUpdates::default()).unwrap();
    assert_eq!(backend.uploads(), before);
    assert!(
        total.tiles > 1 && total.bricks > 0 && total.patches > 0,
        "the run exercised every kind of update: {total:?}"
    );
}

/// A narrow view down +z through the column of the unit cube around `(x, y)`.
fn column_view(base: &View, x: f32, y: f32) -> View {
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
fn a_small_brick_pool_streams_to_the_cpu_image_and_a_tiny_one_is_refused() {
    let Some(gpu) = common::gpu() else { return };
    let scene = Scene::Sponge;
    let producer: Arc<dyn Producer> = producer(scene, 3);
    let info = producer.info().clone();
    let base = view(scene, &info, false, Shading::Phong);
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
        let result = session.render_still(view, 64, |_| {}).unwrap();
        assert_eq!(result.convergence, Convergence::Converged);
        // A still's last pass reports nothing (its rays finish without stopping): the working set is
        // what an interactive frame over the converged pools uses.
        working_sets[i] = session.frame(view).unwrap().working_set_slots;
        reference = Some(result.image);
    }
    let reference = reference.expect("two views rendered");

    let brick_bytes = BrickLayout::new(info.tree.brick_size).bytes() as u64;
    let needed = *working_sets.iter().max().unwrap_or(&0) as u64;
    // The near-cubic slot grid rounds the budget down (by up to a few percent): grow the budget until
    // the grid holds the larger working set with a little room.
    let small = (needed + 2..)
        .map(|slots| layout(gpu, &info.tree, slots * brick_bytes))
        .find(|l| l.slots() as u64 > needed + 2)
        .expect("some budget holds the working set");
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
            match compare(&reference, &result.image) {
                Ok(worst) => println!(
                    "small pool ({} slots, working sets {working_sets:?}): worst {worst:.3}/255",
                    small.slots()
                ),
                Err(e) => panic!("small pool ({} slots): {e}", small.slots()),
            }
        }
    }
    let evicted = session.cache().stats().bricks_evicted;
    assert!(evicted > 0, "the pool never had to evict");
    println!("bricks evicted: {evicted}");

    // GPU stills resume their rays, so any pool that passes the still minimum converges (tests/stills.rs);
    // one below it is refused before any pass.
    let mut tiny = layout(gpu, &info.tree, 3 * brick_bytes);
    tiny.slot_grid = [gigavox::pool::STILL_MIN_SLOTS - 1, 1, 1];
    let mut session = Session::new(
        producer,
        GpuBackend::new(info.clone(), tiny, gpu).unwrap(),
        CacheConfig::default(),
    )
    .unwrap();
    let mut passes = 0;
    let e = session
        .render_still(&first, 64, |_| passes += 1)
        .unwrap_err();
    assert_eq!(passes, 0, "no pass was rendered");
    assert!(e.to_string().contains("at least 3 bricks"), "{e}");
}
