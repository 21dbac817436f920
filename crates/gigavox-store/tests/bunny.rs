//! The real Stanford CT bunny (`<workspace>/../shared/data/bunny`): convert it and check dims, spacing,
//! value range and statistics. Skips with one line when the data is absent, unless
//! `GIGAVOX_REQUIRE_SHARED_DATA=1` (then it fails).

use std::io::Read;
use std::path::PathBuf;

use gigavox::backend::CpuBackend;
use gigavox::cache::CacheConfig;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::{Content, Producer};
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, View};
use gigavox::session::{Convergence, Session};
use gigavox::tree::NodeKey;
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer, convert};

fn shared_bunny() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bunny");
    let file = dir.join("bunny_512x512x361_int16le.raw.zst");
    if file.is_file() {
        return Some(file);
    }
    if std::env::var("GIGAVOX_REQUIRE_SHARED_DATA").as_deref() == Ok("1") {
        panic!(
            "GIGAVOX_REQUIRE_SHARED_DATA=1 but {} is missing",
            file.display()
        );
    }
    eprintln!("skipping: shared data {} not found", file.display());
    None
}

#[test]
fn bunny_converts_with_exact_metadata_and_stats() {
    let Some(file) = shared_bunny() else { return };
    let t0 = std::time::Instant::now();
    let json: serde_json::Value = serde_json::from_slice(
        &std::fs::read(file.with_file_name("bunny.json")).expect("bunny.json"),
    )
    .expect("bunny.json parses");
    let dims: Vec<usize> = json["dims_xyz"]
        .as_array()
        .expect("dims")
        .iter()
        .map(|v| v.as_u64().expect("dim") as usize)
        .collect();
    let spacing: Vec<f64> = json["spacing_mm_xyz"]
        .as_array()
        .expect("spacing")
        .iter()
        .map(|v| v.as_f64().expect("s"))
        .collect();
    let dims = [dims[0], dims[1], dims[2]];
    let spacing = [spacing[0], spacing[1], spacing[2]];
    let opts = RawOptions {
        dims: Some(dims),
        dtype: StoredType::parse("int16"),
        spacing: Some(spacing),
        ..Default::default()
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("bunny.zarr");
    let co = ConvertOptions {
        brick_size: 32,
        shard: 4,
        zstd_level: 1,
        ..Default::default()
    };
    let s = convert(
        source::open(&file, &opts).expect("open bunny"),
        &out,
        &co,
        &NoProgress,
    )
    .expect("convert bunny");
    assert_eq!(s.attrs.dims, [512, 512, 361]);
    assert_eq!(s.attrs.spacing, [0.337891, 0.337891, 0.5]);
    assert_eq!(s.attrs.levels, 5); // 32·2^4 = 512
    assert_eq!(s.attrs.data_range[0], -2000.0);
    assert!(
        s.attrs.data_range[1] <= 4095.0 && s.attrs.data_range[1] > 1000.0,
        "{:?}",
        s.attrs.data_range
    );

    // Level 0 statistics agree with the first 32 source slices, border included (z < 33).
    let mut dec =
        zstd::stream::read::Decoder::new(std::fs::File::open(&file).expect("open")).expect("zstd");
    let mut head = vec![0u8; 512 * 512 * 33 * 2];
    dec.read_exact(&mut head).expect("read head");
    let v: Vec<i16> = head
        .chunks_exact(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect();
    let p = StoreProducer::open(&out.display().to_string()).expect("open store");
    let finest = p.info().tree.finest_level();
    for (bx, by) in [(0u32, 0u32), (7, 7), (8, 3), (15, 15)] {
        let (mut lo, mut hi) = (i16::MAX, i16::MIN);
        for z in 0..33usize {
            for y in (by as usize * 32).saturating_sub(1)..((by as usize + 1) * 32 + 1).min(512) {
                for x in (bx as usize * 32).saturating_sub(1)..((bx as usize + 1) * 32 + 1).min(512)
                {
                    let s = v[(z * 512 + y) * 512 + x];
                    lo = lo.min(s);
                    hi = hi.max(s);
                }
            }
        }
        let norm = |s: i16| gigavox::brick::quantize(((s as f64 + 32768.0) / 65535.0) as f32);
        let class = p
            .classify(NodeKey::new(finest, bx, by, 0))
            .expect("classify");
        match class.content {
            Content::Constant(c) => assert_eq!(
                (norm(lo), norm(hi)),
                (gigavox::brick::quantize(c), gigavox::brick::quantize(c))
            ),
            Content::Data { min, max } => assert_eq!(
                (norm(lo), norm(hi)),
                (gigavox::brick::quantize(min), gigavox::brick::quantize(max))
            ),
            Content::Empty => {
                panic!("no bunny brick is empty (the -2000 surround is a non-zero constant)")
            }
        }
    }
    let summary = p.level_summaries();
    assert_eq!(summary.len(), 5);
    assert_eq!(summary[0].bricks, 16 * 16 * 12);
    assert!(summary[0].constant.expect("stats") > 0);
    // Rendered from the store with a brick pool an eighth of the raw volume: it streams and converges.
    let p: std::sync::Arc<dyn Producer> = std::sync::Arc::new(p);
    let info = p.info().clone();
    let raw_bytes = 512u64 * 512 * 361 * 2;
    let budget = PoolBudget {
        node_pool_bytes: 1 << 20,
        brick_pool_bytes: raw_bytes / 8,
    };
    let layout =
        PoolLayout::new(&info.tree, budget, gigavox::pool::CPU_MAX_TEXTURE_EDGE).expect("layout");
    let tf = TransferFunction::preset("bone", info.world_extent().max_element()).expect("preset");
    let view = View {
        camera: Camera::framing(info.world_extent()),
        width: 64,
        height: 64,
        tf: std::sync::Arc::new(TfTables::new(&tf)),
        window: Window::new(info.value_range, 0.0, 4095.0).expect("window"),
        settings: RenderSettings::default(),
    };
    let mut session =
        Session::new(p, CpuBackend::new(info, layout), CacheConfig::default()).expect("session");
    let still = session.render_still(&view, 100, |_| {}).expect("render");
    assert_eq!(still.convergence, Convergence::Converged);
    // At 64² a level's voxel spans ~11 of the bunny's: its thin shell, averaged with air, falls mostly
    // below the bone transfer function's threshold (mipmapping before classification), so the bunny is
    // faint but there.
    let covered = still.image.rgba.iter().filter(|px| px[3] > 0.1).count();
    assert!(
        covered > 200,
        "the bunny is visible: {covered} opaque pixels"
    );
    eprintln!(
        "bunny: {:.1} s, {:.1} MB on disk, peak RSS {:?} MB, level 0 constant bricks {:?}/{}",
        t0.elapsed().as_secs_f64(),
        s.bytes_on_disk as f64 / 1e6,
        s.peak_rss_bytes.map(|b| b / 1_000_000),
        summary[0].constant,
        summary[0].bricks
    );
}

/// Issue 31's case: the CT bunny reduced 4× (box mean of its first 360 slices, 128×128×90), padded with
/// its minimum to a 128³ cube, rendered `--instance 2x2x2` and as the cube tiled 2×2×2 into one dense
/// 256³ volume (numpy's `np.tile`): the same image, byte for byte, at the level of detail a 160² view
/// picks and coarser, with and without shading.
#[test]
fn the_instanced_bunny_renders_like_the_tiled_bunny() {
    use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
    use gigavox::producer::instance::InstanceProducer;
    use gigavox::render::Shading;
    use gigavox::render::camera::Projection;
    use std::sync::Arc;

    let Some(file) = shared_bunny() else { return };
    let opts = RawOptions {
        dims: Some([512, 512, 361]),
        dtype: StoredType::parse("int16"),
        ..Default::default()
    };
    let mut reader = source::open(&file, &opts).expect("open bunny");
    let gigavox_store::Samples::I16(ct) = reader.read_planes(361).expect("read") else {
        panic!("the bunny is int16");
    };
    let e = 128usize;
    let mut cube = vec![0i16; e * e * e];
    for z in 0..90 {
        for y in 0..e {
            for x in 0..e {
                let mut sum = 0i64;
                for dz in 0..4 {
                    for dy in 0..4 {
                        for dx in 0..4 {
                            sum += ct[((4 * z + dz) * 512 + 4 * y + dy) * 512 + 4 * x + dx] as i64;
                        }
                    }
                }
                cube[(z * e + y) * e + x] = (sum as f64 / 64.0).round() as i16;
            }
        }
    }
    let min = cube[..90 * e * e].iter().copied().min().expect("voxels");
    cube[90 * e * e..].fill(min);
    let n = 2 * e;
    let mut tiled = vec![0i16; n * n * n];
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                tiled[(z * n + y) * n + x] = cube[((z % e) * e + y % e) * e + x % e];
            }
        }
    }
    let dense = |v: Vec<i16>, d: u64| -> DenseProducer {
        let volume = DenseVolume::new(DenseData::I16(v), [d; 3], [2.0; 3]).expect("volume");
        DenseProducer::new(volume, 2, 32).expect("dense")
    };
    let tiled: Arc<dyn Producer> = Arc::new(dense(tiled, n as u64));
    let instanced: Arc<dyn Producer> = Arc::new(
        InstanceProducer::new(Arc::new(dense(cube, e as u64)), [2, 2, 2]).expect("instance"),
    );
    let info = tiled.info().clone();
    assert_eq!(instanced.info().tree, info.tree);
    let tf = TransferFunction::preset("bone", info.world_extent().max_element()).expect("preset");
    let render = |p: &Arc<dyn Producer>, lod_bias: f32, shading: Shading| {
        let view = View {
            camera: Camera {
                eye: glam::Vec3::new(700.0, -400.0, 300.0),
                target: glam::Vec3::new(256.0, 256.0, 128.0),
                up: glam::Vec3::Z,
                projection: Projection::Perspective {
                    fov_y_degrees: 30.0,
                },
            },
            width: 160,
            height: 160,
            tf: Arc::new(TfTables::new(&tf)),
            window: Window::new(info.value_range, 0.0, 4095.0).expect("window"),
            settings: RenderSettings {
                lod_bias,
                shading,
                ..Default::default()
            },
        };
        let budget = PoolBudget {
            node_pool_bytes: 8 << 20,
            brick_pool_bytes: 256 << 20,
        };
        let layout = PoolLayout::new(&p.info().tree, budget, gigavox::pool::CPU_MAX_TEXTURE_EDGE)
            .expect("layout");
        let backend = CpuBackend::new(p.info().clone(), layout);
        let mut session =
            Session::new(p.clone(), backend, CacheConfig::default()).expect("session");
        let still = session.render_still(&view, 200, |_| {}).expect("render");
        assert_eq!(still.convergence, Convergence::Converged);
        still.image.to_rgba8()
    };
    for (lod_bias, shading) in [
        (1.0, Shading::Phong),
        (1.0, Shading::None),
        (3.0, Shading::Phong),
    ] {
        let want = render(&tiled, lod_bias, shading);
        assert!(
            want.chunks(4).filter(|p| p[3] > 32).count() > 500,
            "the bunnies are visible"
        );
        let got = render(&instanced, lod_bias, shading);
        let differ = want
            .chunks(4)
            .zip(got.chunks(4))
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(
            differ, 0,
            "lod bias {lod_bias}, {shading:?}: {differ} pixels differ"
        );
    }
}
