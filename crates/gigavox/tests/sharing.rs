//! Shared bricks and node tiles end to end (issue 12): instancing renders exactly like the materialised
//! volume from fewer bricks and tiles, the recursive fractal dives without producing bricks and with one
//! node tile per level, and sharing never changes an image.

mod common;

use std::sync::Arc;

use common::{BIG, settings, view_of};
use gigavox::backend::CpuBackend;
use gigavox::brick::{Normal, Voxel};
use gigavox::cache::{CacheConfig, ProductionMode};
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::producer::fractal::FractalProducer;
use gigavox::producer::instance::InstanceProducer;
use gigavox::producer::{ContentKey, NodeClass, ProduceError, Producer};
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::TransferFunction;
use gigavox::render::{Image, Shading, View};
use gigavox::session::{Convergence, Session, StillResult};
use gigavox::tree::NodeKey;
use gigavox::volume::VolumeInfo;
use glam::Vec3;

/// A producer with tile sharing off: everything else, brick contents included, is the inner one's.
#[derive(Debug)]
struct Unshared(Arc<dyn Producer>);

impl Producer for Unshared {
    fn info(&self) -> &VolumeInfo {
        self.0.info()
    }
    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        self.0.classify(key)
    }
    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        self.0.produce_brick(key, brick)
    }
    fn produce_normals(
        &self,
        key: NodeKey,
        brick: &[Voxel],
        normals: &mut Vec<Normal>,
    ) -> Result<(), ProduceError> {
        self.0.produce_normals(key, brick, normals)
    }
    fn brick_content(&self, key: NodeKey) -> Option<ContentKey> {
        self.0.brick_content(key)
    }
}

/// A converged still on a fresh session with `budget`, and the session's (distinct tiles, tile
/// references) afterwards.
fn converge_counting_tiles(
    producer: Arc<dyn Producer>,
    view: &View,
    budget: PoolBudget,
) -> (StillResult, (u32, u64)) {
    let mut s = common::session(producer, budget, CacheConfig::default());
    let still = s.render_still(view, 200, |_| {}).expect("renders");
    assert_eq!(still.convergence, Convergence::Converged);
    (still, s.cache().tile_sharing())
}

/// A smooth u8 field with no uniform region, so every node is data.
fn field(x: u64, y: u64, z: u64) -> u8 {
    let (x, y, z) = (x as f64, y as f64, z as f64);
    (100.0 + 60.0 * (0.31 * x).sin() * (0.23 * y).cos() + 40.0 * (0.17 * z + 0.05 * x).sin()) as u8
}

fn dense(dims: [u64; 3], f: impl Fn(u64, u64, u64) -> u8) -> Arc<DenseProducer> {
    let mut data = Vec::with_capacity((dims[0] * dims[1] * dims[2]) as usize);
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                data.push(f(x, y, z));
            }
        }
    }
    let volume = DenseVolume::new(DenseData::U8(data), dims, [1.0; 3]).unwrap();
    Arc::new(DenseProducer::new(volume, 2, 8).unwrap())
}

fn tf() -> TransferFunction {
    TransferFunction::from_json(
        r#"{"points": [[0.0, 0,0,0, 0.0], [0.45, 0.2,0.5,0.9, 0.0], [1.0, 1,0.8,0.3, 0.08]]}"#,
        "test",
    )
    .unwrap()
}

#[test]
fn an_instanced_grid_renders_like_the_materialised_volume_from_one_copys_bricks() {
    // 64³ copies of 8³ bricks: most nodes in view lie inside one copy (away from the faces between
    // copies), so all eight copies share their bricks.
    let copy = dense([64; 3], field);
    let instanced: Arc<dyn Producer> =
        Arc::new(InstanceProducer::new(copy.clone(), [2, 2, 2]).unwrap());
    let materialised: Arc<dyn Producer> = dense([128; 3], |x, y, z| field(x % 64, y % 64, z % 64));
    assert_eq!(instanced.info().tree, materialised.info().tree);
    assert_eq!(instanced.info().dims, materialised.info().dims);
    // A low lod bias takes the finest level (8 nodes per copy and axis), where nodes lie inside a copy.
    let view = view_of(
        &*materialised,
        64,
        64,
        &tf(),
        settings(0.25, Shading::Phong),
    );
    let (a, a_tiles) = converge_counting_tiles(instanced.clone(), &view, BIG);
    let (b, b_tiles) = converge_counting_tiles(materialised, &view, BIG);
    assert_eq!(
        a.image.rgba, b.image.rgba,
        "bit-identical on the CPU backend"
    );
    let (c, c_tiles) = converge_counting_tiles(Arc::new(Unshared(instanced.clone())), &view, BIG);
    assert!(a.image.rgba == c.image.rgba, "tile sharing changes nothing");
    // One copy alone at half the image size: the same voxels per pixel, so the same levels.
    let (one, one_tiles) = converge_counting_tiles(
        copy.clone(),
        &view_of(&*copy, 32, 32, &tf(), view.settings),
        BIG,
    );
    eprintln!(
        "bricks produced: instanced {} (shared {}), materialised {}, one copy alone {}",
        a.cache.bricks_produced,
        a.cache.bricks_shared,
        b.cache.bricks_produced,
        one.cache.bricks_produced
    );
    eprintln!(
        "tiles (distinct, references): instanced {a_tiles:?} (produced {}, shared {}), without tile \
         sharing {c_tiles:?}, materialised {b_tiles:?}, one copy alone {one_tiles:?}",
        a.cache.tiles_produced, a.cache.tiles_shared
    );
    // Measured: instanced 1267 (3295 attachments shared), materialised 4544, one copy alone 563. The
    // excess over one copy is the nodes on a face between copies (1 − (7/8)³ = 33% of each copy's finest
    // nodes here): their borders read the neighbouring copy, as the materialised volume's do — which is
    // what makes the image bit-identical — so they are produced once per face pattern (module docs of
    // `producer::instance`). Their share falls as copies grow relative to bricks.
    // Before tile sharing (measured: 3295 attachments) every copy's node attached to the shared slot;
    // now a node of a shared tile is one node for all copies, attached once (measured: 1007), and the
    // bricks produced are the same.
    assert_eq!(a.cache.bricks_produced, c.cache.bricks_produced);
    assert!(c.cache.bricks_shared > 2 * c.cache.bricks_produced);
    assert!(
        a.cache.bricks_shared * 2 < c.cache.bricks_shared,
        "{} vs {}",
        a.cache.bricks_shared,
        c.cache.bricks_shared
    );
    assert!(3 * a.cache.bricks_produced < b.cache.bricks_produced);
    assert!(
        a.cache.bricks_produced * 2 <= one.cache.bricks_produced * 5,
        "at most 2.5 copies' bricks"
    );
    // Tiles likewise: the instanced tree points at each subtree that lies away from the faces between
    // copies once for all copies. Without tile sharing it holds a tile per copy and node, as the
    // materialised volume does (measured: 586 tiles, one copy alone 74: 7.9 copies' worth); with it,
    // 290 (3.9 copies). The excess over one copy is the tiles of nodes whose region touches a face
    // between copies: their descendants next to it read the neighbouring copy, so their subtrees
    // differ per face pattern, and in a 2×2×2 grid every copy is a corner copy with three such faces
    // (at the level with 4 nodes per copy and axis, 1 − (3/4)³ = 58% of the nodes touch one).
    assert_eq!(
        c_tiles.0, b_tiles.0,
        "unshared: the materialised volume's tiles"
    );
    assert_eq!(c_tiles.0 as u64, c_tiles.1);
    assert_eq!(a_tiles.1, c_tiles.1, "the same tree, pointer for pointer");
    assert!(a.cache.tiles_shared > 0);
    assert!(
        a_tiles.0 * 2 <= c_tiles.0,
        "at most half the unshared tiles: {a_tiles:?}"
    );
    assert!(
        a_tiles.0 <= 4 * one_tiles.0,
        "at most 4 copies' tiles: {a_tiles:?} vs {one_tiles:?}"
    );
}

#[test]
fn instance_copies_are_padded_to_their_tree_cube() {
    // 20×32×32 copies (not a brick multiple on x): each copy is followed by 12 empty voxels on x.
    let copy = dense([20, 32, 32], field);
    let instanced = InstanceProducer::new(copy, [2, 1, 1]).unwrap();
    assert_eq!(instanced.info().dims, [32 + 20, 32, 32]);
    let padded: Arc<dyn Producer> = dense([52, 32, 32], |x, y, z| {
        if x < 20 {
            field(x, y, z)
        } else if x < 32 {
            0
        } else {
            field(x - 32, y, z)
        }
    });
    // Bricks away from the padding edge are the materialised volume's (checked by voxels).
    let layout = gigavox::brick::BrickLayout::new(8);
    let mut same = 0;
    for x in 0..7u32 {
        let key = gigavox::tree::NodeKey::new(3, x, 1, 1);
        let (mut p, mut q) = (vec![0; layout.voxels()], vec![0; layout.voxels()]);
        instanced.produce_brick(key, &mut p).unwrap();
        padded.produce_brick(key, &mut q).unwrap();
        if p == q {
            same += 1;
        }
    }
    // Node x=2 straddles the copy's data edge at 20 (the source clamps beyond its dims, the padding is
    // zero there), and x=3 borders it: the rest agree.
    assert!(same >= 5, "{same} of 7 bricks agree");
    assert!(InstanceProducer::new(dense([8; 3], field), [0, 1, 1]).is_err());
}

fn fractal_view(camera: Camera, extinction: f32, lod_bias: f32) -> View {
    fractal_view_sized(camera, extinction, lod_bias, 64)
}

fn fractal_view_sized(camera: Camera, extinction: f32, lod_bias: f32, size: u32) -> View {
    let json = format!(r#"{{"points": [[0.0, 0,0,0, 0.0], [1.0, 0.9,0.8,0.6, {extinction}]]}}"#);
    let tf = TransferFunction::from_json(&json, "test").unwrap();
    let fractal = FractalProducer::menger(12).unwrap();
    let mut v = view_of(&fractal, size, size, &tf, settings(lod_bias, Shading::None));
    v.camera = camera;
    v.settings.spp = 1;
    v
}

const DIVE_FRAMES: usize = 60;

/// The dive's view at frame `i` of [`DIVE_FRAMES`]: towards the corner (0,0,0), a factor 3 of zoom (one
/// level) every 8.4 frames, extinction scaled with the zoom.
fn dive_view(i: usize, size: u32) -> View {
    let target = Vec3::ZERO;
    let start = Camera {
        eye: Vec3::new(0.9, 0.7, 1.1),
        target,
        up: Vec3::Y,
        projection: Projection::Perspective {
            fov_y_degrees: 30.0,
        },
    };
    let t = i as f32 / (DIVE_FRAMES - 1) as f32;
    let scale = 3f32.powf(-7.0 * t);
    let camera = Camera {
        eye: target + (start.eye - target) * scale,
        ..start
    };
    fractal_view_sized(camera, 30.0 / scale, 1.0, size)
}

const DIVE_POOLS: PoolBudget = PoolBudget {
    node_pool_bytes: 8 << 20,
    brick_pool_bytes: 160 << 20,
};

/// Per frame of an interactive dive: bricks produced, slots and tiles in use, the deepest level visited.
#[derive(Debug)]
struct Dive {
    produced: Vec<u64>,
    slots: Vec<u32>,
    tiles: Vec<u32>,
    deepest: Vec<usize>,
    images: Vec<Image>,
    stats: gigavox::cache::CacheStats,
}

/// The dive through every `step`-th of its positions.
fn dive(fractal: Arc<dyn Producer>, size: u32, step: usize) -> Dive {
    let mut session = common::session(fractal, DIVE_POOLS, CacheConfig::default());
    let mut d = Dive {
        produced: Vec::new(),
        slots: Vec::new(),
        tiles: Vec::new(),
        deepest: Vec::new(),
        images: Vec::new(),
        stats: Default::default(),
    };
    for i in (0..DIVE_FRAMES).step_by(step) {
        let report = session.frame(&dive_view(i, size)).unwrap();
        d.produced.push(report.cache.bricks_produced);
        d.slots.push(session.cache().occupancy().0);
        d.tiles.push(session.cache().occupancy().1);
        let deepest = report.render.nodes_visited.iter().rposition(|&v| v > 0);
        d.deepest.push(deepest.expect("the root is visited"));
        d.images.push(report.image);
    }
    d.stats = session.cache().stats();
    d
}

#[test]
fn a_fractal_dive_produces_nothing_after_its_first_frames_and_holds_one_tile_per_level() {
    let fractal: Arc<dyn Producer> = Arc::new(FractalProducer::menger(12).unwrap());
    let unshared: Arc<dyn Producer> = Arc::new(Unshared(fractal.clone()));
    // 4× the pixels through every third position (the rays' cost dominates the test).
    let (small, large) = (dive(fractal.clone(), 64, 1), dive(fractal.clone(), 128, 3));
    let small_unshared = dive(unshared, 64, 1);
    for (name, d) in [
        ("64²", &small),
        ("128², every third position", &large),
        ("64² unshared", &small_unshared),
    ] {
        eprintln!(
            "{name}: bricks per frame {:?}\nslots {:?}\ntiles {:?}\ndeepest level {:?}\n{:?}",
            d.produced, d.slots, d.tiles, d.deepest, d.stats
        );
    }
    // The dive goes down the levels (a factor 3 of zoom per level)...
    assert!(small.deepest[DIVE_FRAMES - 1] >= 8, "{:?}", small.deepest);
    // ...from one brick, the root's: every data node of the Menger fractal shares it (module docs of
    // `producer::fractal`).
    let settle = 1;
    for d in [&small, &large] {
        assert!(
            d.produced[settle..].iter().all(|&p| p == 0),
            "{:?}",
            d.produced
        );
        assert!(
            d.slots[settle..].windows(2).all(|w| w[0] == w[1]),
            "{:?}",
            d.slots
        );
        assert!(
            d.stats.bricks_shared > 10 * d.stats.bricks_produced,
            "{:?}",
            d.stats
        );
    }
    // And every data node of a level has one subtree: the node pool holds the root tile and one tile
    // per level below the root brought so far. Rays that visit level `l` ask for level `l + 1`, which
    // lands in the next frame, so in frame `i` the tiles are at most 2 + the deepest level visited
    // before it, whatever the screen's area (bound: the tree's 12 levels, 13 tiles), and they grow only
    // by bringing the level below the deepest one visited: when the dive reaches a new level.
    // Measured: 64² 1 → 11 tiles; 128² through every third position 1 → 10 (through every position
    // 1 → 12, one level deeper than 64² at 4× the pixels); unshared, 64² 1 → 114 and 128² through
    // every position 1 → 247.
    let depth = 12;
    for d in [&small, &large] {
        for i in 1..d.tiles.len() {
            let deepest_before = d.deepest[..i].iter().max().copied().unwrap_or(0);
            assert!(
                d.tiles[i] as usize <= deepest_before + 2,
                "frame {i}: {:?} {:?}",
                d.tiles,
                d.deepest
            );
            if d.tiles[i] > d.tiles[i - 1] {
                assert_eq!(
                    d.tiles[i] as usize,
                    deepest_before + 2,
                    "frame {i}: tiles grew without a new level: {:?} {:?}",
                    d.tiles,
                    d.deepest
                );
            }
        }
        assert!(
            d.tiles.windows(2).all(|w| w[0] <= w[1]),
            "nothing is evicted"
        );
        assert!(
            d.tiles[d.tiles.len() - 1] as usize <= depth + 1,
            "{:?}",
            d.tiles
        );
        assert!(
            d.stats.tiles_shared > 5 * d.stats.tiles_produced,
            "{:?}",
            d.stats
        );
    }
    // Without tile sharing the node pool grows with the part of the screen the fractal covers.
    let last = |d: &Dive| d.tiles[d.tiles.len() - 1];
    assert!(
        last(&small_unshared) > 5 * last(&small),
        "{}",
        last(&small_unshared)
    );
    assert!(last(&large) <= last(&small) + 1);
    // Interactive frames show what is resident, and a shared tile brings the subtree already below it,
    // so frames with sharing show finer data sooner (measured: 37 of 60 frames differ from the
    // unshared dive's); the converged stills agree bit for bit.
    let differing = small
        .images
        .iter()
        .zip(&small_unshared.images)
        .filter(|(a, b)| a.rgba != b.rgba)
        .count();
    eprintln!(
        "interactive frames that differ from the unshared dive's: {differing} of {DIVE_FRAMES}"
    );
    let mut shared_session = common::session(fractal, DIVE_POOLS, CacheConfig::default());
    let unshared: Arc<dyn Producer> =
        Arc::new(Unshared(Arc::new(FractalProducer::menger(12).unwrap())));
    let mut unshared_session = common::session(unshared, DIVE_POOLS, CacheConfig::default());
    for i in [0, 20, 40, DIVE_FRAMES - 1] {
        let view = dive_view(i, 64);
        let a = shared_session.render_still(&view, 200, |_| {}).unwrap();
        let b = unshared_session.render_still(&view, 200, |_| {}).unwrap();
        assert_eq!(a.convergence, Convergence::Converged);
        assert!(a.image.rgba == b.image.rgba, "frame {i}: the still differs");
    }
}

/// Orthographic, looking down −z from the eye on the top face of the cube of edge `h` at the origin.
fn top_view(h: f32) -> Camera {
    Camera {
        eye: Vec3::new(0.5 * h, 0.5 * h, h),
        target: Vec3::new(0.5 * h, 0.5 * h, 0.0),
        up: Vec3::Y,
        projection: Projection::Orthographic { width: h },
    }
}

fn converge(view: &View) -> Image {
    let fractal: Arc<dyn Producer> = Arc::new(FractalProducer::menger(12).unwrap());
    common::converge(fractal, view, BIG).image
}

#[test]
fn a_corner_sub_cube_scaled_by_3_to_the_k_is_the_whole_cube() {
    // Bound: 2/255 per channel, every channel. The scaled view is the same image in exact arithmetic
    // (same bricks, every level shifted by k); f32 rounding of the scaled positions, steps and levels
    // leaves 1–2 quanta (measured: max 1 at k=1, 2 at k=2 and k=5). Before the merge of resumable
    // stills the k=1 view disagreed in 5.6% of channels (max 111); with rays that resume until the
    // image is exact at full detail it does not (the cause was outside the
    // fractal; main's still changes are where it went, not bisected further). Extinction scales with 3^k so the optical depth of the scaled cube is the cube's; the level of
    // detail follows the footprint, so every level shifts by exactly k (lod bias keeps the whole view
    // below the root).
    let whole = converge(&fractal_view(top_view(1.0), 8.0, 0.06));
    for k in [1, 2, 5] {
        let h = 3f32.powi(-k);
        let part = converge(&fractal_view(top_view(h), 8.0 / h, 0.06));
        let (within, max) = common::compare(&whole, &part, 2);
        eprintln!("k={k}: {within} of channels within 2/255, max {max}");
        assert!(within == 1.0 && max <= 2, "k={k}: {within}, max {max}");
    }
}

/// A session with `tiles` node tiles and `slots` brick slots (a flat grid), checking the cache
/// manager's invariants after every begin and end of a frame.
fn tiny_session(
    producer: Arc<dyn Producer>,
    tiles: u32,
    slots: u32,
    mode: ProductionMode,
) -> Session<CpuBackend> {
    let info = producer.info().clone();
    let mut layout = PoolLayout::new(&info.tree, BIG, gigavox::pool::CPU_MAX_TEXTURE_EDGE).unwrap();
    layout.tiles = tiles;
    layout.slot_grid = [slots, 1, 1];
    let config = CacheConfig {
        mode,
        ..CacheConfig::default()
    };
    let mut s = Session::new(producer, CpuBackend::new(info, layout), config).unwrap();
    s.cache_mut().set_self_check(true);
    s
}

fn orbit(view: &View, fraction: f32, zoom: f32) -> View {
    let c = view.camera;
    let q = glam::Quat::from_axis_angle(c.up.normalize(), fraction * std::f32::consts::TAU);
    View {
        camera: Camera {
            eye: c.target + q * (c.eye - c.target) * zoom,
            ..c
        },
        ..view.clone()
    }
}

/// Stills at five points of a camera path (`view_at(0..=1)`), with interactive frames on the way to
/// each, on pools far smaller than the views' working sets, with tile sharing (deterministic and
/// async production) and without: after every frame the cache's invariants hold (the self-check),
/// and every still equals the one from roomy pools without tile sharing bit for bit. Every session
/// evicts tiles and bricks, except that with `shared_fits` the shared sessions need not (their working
/// set may fit where the unshared one thrashes) and with `one_brick` no session evicts bricks.
fn thrash(
    producer: Arc<dyn Producer>,
    view_at: impl Fn(f32) -> View,
    (tiles, slots): (u32, u32),
    shared_fits: bool,
    one_brick: bool,
) {
    let unshared: Arc<dyn Producer> = Arc::new(Unshared(producer.clone()));
    let modes = [
        ("shared", producer.clone(), ProductionMode::Deterministic),
        (
            "shared async",
            producer.clone(),
            ProductionMode::Async { workers: 2 },
        ),
        ("unshared", unshared.clone(), ProductionMode::Deterministic),
    ];
    let mut sessions: Vec<_> = modes
        .iter()
        .map(|(name, p, mode)| (*name, tiny_session(p.clone(), tiles, slots, *mode)))
        .collect();
    for k in 0..5 {
        let t = k as f32 / 4.0;
        let still_view = view_at(t);
        let reference = common::converge(unshared.clone(), &still_view, BIG).image;
        for (name, session) in &mut sessions {
            // The camera moves: interactive frames on the way thrash the pools.
            for step in (1..=3).rev() {
                session.frame(&view_at(t - 0.04 * step as f32)).unwrap();
            }
            let still = session.render_still(&still_view, 5000, |_| {}).unwrap();
            assert_eq!(
                still.convergence,
                Convergence::Converged,
                "{name}, still {k}"
            );
            eprintln!("{name}, still {k}: {} passes", still.passes);
            assert!(
                still.image.rgba == reference.rgba,
                "{name}, still {k}: differs from the roomy still ({:?} within 0)",
                common::compare(&still.image, &reference, 0)
            );
        }
    }
    for (name, session) in &sessions {
        let cache = session.cache();
        let stats = cache.stats();
        eprintln!(
            "{name}: tiles (distinct, references) {:?}, bricks {:?}, {stats:?}",
            cache.tile_sharing(),
            cache.brick_sharing()
        );
        // The HUD's resident levels count every node that points at a brick once, as the references do.
        let per_level = cache.resident_bricks_per_level();
        assert_eq!(
            per_level.iter().map(|&c| c as u64).sum::<u64>(),
            cache.brick_sharing().1,
            "{name}: {per_level:?}"
        );
        assert!(per_level[0] <= 1, "{name}: one root");
        let shared = name.starts_with("shared");
        if !(shared && shared_fits) {
            assert!(
                stats.tiles_evicted > 0 && (one_brick || stats.bricks_evicted > 0),
                "{name} thrashed: {stats:?}"
            );
        }
        if shared {
            assert!(
                stats.tiles_shared > 0 && stats.bricks_shared > 0,
                "{name}: {stats:?}"
            );
        }
    }
}

#[test]
fn thrashing_tiny_pools_with_shared_tiles_and_bricks_stays_consistent_and_exact_instanced() {
    // Three copies on x: a node at a copy's low (high) face is one subtree for both copies with a
    // neighbour there, so tiles are shared from the copies' first level on (2×2×2 copies of depth 3
    // share none: every position is a face node in one of two copies).
    let copy = dense([32; 3], field);
    let instanced: Arc<dyn Producer> = Arc::new(InstanceProducer::new(copy, [3, 1, 1]).unwrap());
    let view = view_of(&*instanced, 48, 32, &tf(), settings(0.5, Shading::Phong));
    // Depth 5: the still minimum is 5 tiles and 3 bricks.
    let path = |t| orbit(&view, 0.6 * t, 1.0 - 0.5 * t);
    thrash(instanced, path, (7, 5), false, false);
}

#[test]
fn thrashing_tiny_pools_with_shared_tiles_and_bricks_stays_consistent_and_exact_fractal() {
    // The dive's path from its 8th frame (level 3) to its last (level 9), on 16 tiles (the still
    // minimum is the tree's depth, 12) and 3 bricks (the minimum). Shared, the view needs one tile per
    // level and the one brick of the Menger fractal, so it fits (measured: 12 tiles, 50 references);
    // unshared, the tiles thrash (measured: 52 produced, 37 evicted). With exact borders tiles are
    // rarely shared in so small a pool: a subtree key names the 26-neighbourhood, and the few tiles
    // resident are seldom asked for by another node before they go (measured: none in 44).
    let fractal: Arc<dyn Producer> = Arc::new(FractalProducer::menger(12).unwrap());
    let path = |t: f32| dive_view((8.0 + t * 51.0).round().max(0.0) as usize, 48);
    thrash(fractal, path, (16, 3), true, true);
}
