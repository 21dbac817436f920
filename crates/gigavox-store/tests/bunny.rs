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
