//! Shared bricks end to end (issue 12): instancing renders exactly like the materialised volume from
//! fewer bricks, and the recursive fractal dives without producing.

mod common;

use std::sync::Arc;

use common::{BIG, settings, view_of};
use gigavox::cache::CacheConfig;
use gigavox::pool::PoolBudget;
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::producer::fractal::FractalProducer;
use gigavox::producer::instance::InstanceProducer;
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::TransferFunction;
use gigavox::render::{Image, Shading, View};
use glam::Vec3;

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
    let a = common::converge(instanced.clone(), &view, BIG);
    let b = common::converge(materialised, &view, BIG);
    assert_eq!(
        a.image.rgba, b.image.rgba,
        "bit-identical on the CPU backend"
    );
    // One copy alone at half the image size: the same voxels per pixel, so the same levels.
    let one = common::converge(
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
    // Measured: instanced 1267 (3295 attachments shared), materialised 4544, one copy alone 563. The
    // excess over one copy is the nodes on a face between copies (1 − (7/8)³ = 33% of each copy's finest
    // nodes here): their borders read the neighbouring copy, as the materialised volume's do — which is
    // what makes the image bit-identical — so they are produced once per face pattern (module docs of
    // `producer::instance`). Their share falls as copies grow relative to bricks.
    assert!(a.cache.bricks_shared > 2 * a.cache.bricks_produced);
    assert!(3 * a.cache.bricks_produced < b.cache.bricks_produced);
    assert!(
        a.cache.bricks_produced * 2 <= one.cache.bricks_produced * 5,
        "at most 2.5 copies' bricks"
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
    let json = format!(r#"{{"points": [[0.0, 0,0,0, 0.0], [1.0, 0.9,0.8,0.6, {extinction}]]}}"#);
    let tf = TransferFunction::from_json(&json, "test").unwrap();
    let fractal = FractalProducer::menger(12).unwrap();
    let mut v = view_of(&fractal, 64, 64, &tf, settings(lod_bias, Shading::None));
    v.camera = camera;
    v.settings.spp = 1;
    v
}

#[test]
fn a_fractal_dive_produces_nothing_after_its_first_frames() {
    let fractal: Arc<dyn Producer> = Arc::new(FractalProducer::menger(12).unwrap());
    let budget = PoolBudget {
        node_pool_bytes: 8 << 20,
        brick_pool_bytes: 160 << 20,
    };
    let mut session = common::session(fractal, budget, CacheConfig::default());
    let target = Vec3::ZERO;
    let start = Camera {
        eye: Vec3::new(0.9, 0.7, 1.1),
        target,
        up: Vec3::Y,
        projection: Projection::Perspective {
            fov_y_degrees: 30.0,
        },
    };
    let frames = 60;
    let mut produced = Vec::new();
    let (mut slots, mut tiles, mut deepest) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..frames {
        let t = i as f32 / (frames - 1) as f32;
        let scale = 3f32.powf(-7.0 * t);
        let camera = Camera {
            eye: target + (start.eye - target) * scale,
            ..start
        };
        let report = session
            .frame(&fractal_view(camera, 30.0 / scale, 1.0))
            .unwrap();
        produced.push(report.cache.bricks_produced);
        slots.push(session.cache().occupancy().0);
        tiles.push(session.cache().occupancy().1);
        deepest.push(report.render.nodes_visited.iter().rposition(|&v| v > 0));
    }
    eprintln!(
        "bricks per frame {produced:?}\nslots {slots:?}\ntiles {tiles:?}\ndeepest level {deepest:?}"
    );
    // The dive goes down the levels (a factor 3 of zoom per level)...
    assert!(deepest[frames - 1] >= Some(8), "{deepest:?}");
    // ...from one brick, the root's: every data node of the Menger fractal shares it (module docs of
    // `producer::fractal`). Node tiles are not shared: they grow with the levels in view.
    let settle = 1;
    assert!(produced[settle..].iter().all(|&p| p == 0), "{produced:?}");
    assert!(
        slots[settle..].windows(2).all(|w| w[0] == w[1]),
        "{slots:?}"
    );
    let stats = session.cache().stats();
    assert!(
        stats.bricks_shared > 10 * stats.bricks_produced,
        "{stats:?}"
    );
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
