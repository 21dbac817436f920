//! Rendering from a store: a converted volume renders bit-identically to the same volume held in memory
//! (both converged), and the same store served over HTTP renders the same image as from disk.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use gigavox::backend::CpuBackend;
use gigavox::cache::CacheConfig;
use gigavox::mip::DType;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{Image, RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session};
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer, convert};

const DIMS: [usize; 3] = [100, 37, 64];
const SPACING: [f64; 3] = [0.5, 1.25, 0.8];

fn store_of(dir: &Path, vol: &common::Vol, dtype: DType, n: u32) -> PathBuf {
    let raw = dir.join(format!("v{n}.raw"));
    common::write_raw(&raw, vol, dtype);
    let opts = RawOptions {
        dims: Some(vol.dims),
        dtype: StoredType::parse(dtype.name()),
        spacing: Some(SPACING),
        ..Default::default()
    };
    let out = dir.join(format!("v{n}.zarr"));
    let co = ConvertOptions {
        n,
        brick_size: 8,
        shard: 2,
        ..Default::default()
    };
    convert(
        source::open(&raw, &opts).expect("open raw"),
        &out,
        &co,
        &NoProgress,
    )
    .expect("convert");
    out
}

fn view_of(info: &gigavox::volume::VolumeInfo, lod_bias: f32) -> View {
    let tf = TransferFunction::preset("bone", info.world_extent().max_element()).expect("preset");
    View {
        camera: Camera::framing(info.world_extent()),
        width: 48,
        height: 40,
        tf: Arc::new(TfTables::new(&tf)),
        window: Window::IDENTITY,
        settings: RenderSettings {
            shading: Shading::Phong,
            lod_bias,
            ..Default::default()
        },
    }
}

/// A converged still of `producer` at `lod_bias` with a brick pool of `brick_pool_bytes`, the working set
/// of the converged view (bricks an interactive frame over the converged pools uses), and the bricks
/// produced again after eviction.
fn still_with_pool(
    producer: Arc<dyn Producer>,
    lod_bias: f32,
    brick_pool_bytes: u64,
) -> (Image, usize, u64) {
    let info = producer.info().clone();
    let view = view_of(&info, lod_bias);
    let budget = PoolBudget {
        node_pool_bytes: 1 << 20,
        brick_pool_bytes,
    };
    let layout =
        PoolLayout::new(&info.tree, budget, gigavox::pool::CPU_MAX_TEXTURE_EDGE).expect("layout");
    let mut session = Session::new(
        producer,
        CpuBackend::new(info, layout),
        CacheConfig::default(),
    )
    .expect("session");
    let still = session
        .render_still(&view, 100_000, |_| {})
        .expect("render");
    assert_eq!(still.convergence, Convergence::Converged);
    let frame = session.frame(&view).expect("frame");
    (
        still.image,
        frame.working_set_slots,
        still.cache.bricks_reproduced,
    )
}

#[test]
fn a_store_through_a_twentieth_of_its_working_set_renders_exactly_the_unlimited_image() {
    let dir = tempfile::tempdir().expect("tempdir");
    let vol = common::synthetic(DIMS, DType::U16);
    let store = store_of(dir.path(), &vol, DType::U16, 2);
    let open = || -> Arc<dyn Producer> {
        Arc::new(StoreProducer::open(&store.display().to_string()).expect("open"))
    };
    let (unlimited, working_set, _) = still_with_pool(open(), 0.5, 64 << 20);
    assert!(
        working_set >= 60,
        "the view needs many bricks ({working_set})"
    );
    let brick = gigavox::brick::BrickLayout::new(8).bytes() as u64;
    let slots = (working_set as u64 / 20).max(u64::from(gigavox::pool::STILL_MIN_SLOTS));
    let (small, _, reproduced) = still_with_pool(open(), 0.5, slots * brick);
    assert!(reproduced > 0, "the small pool had to read bricks again");
    assert_eq!(small.rgba, unlimited.rgba, "bit-identical colour");
    assert_eq!(small.depth, unlimited.depth, "bit-identical depth");
}

/// A converged still at the default level of detail through a brick pool far smaller than the volume:
/// bricks stream in as rays ask for them.
fn render(producer: Arc<dyn Producer>) -> Image {
    still_with_pool(producer, 1.0, 4 << 20).0
}

#[test]
fn a_store_renders_exactly_like_the_volume_in_memory() {
    let dir = tempfile::tempdir().expect("tempdir");
    let vol = common::synthetic(DIMS, DType::U16);
    let data: Vec<u16> = vol.v.iter().map(|&v| v as u16).collect();
    for n in [2, 3] {
        let store = store_of(dir.path(), &vol, DType::U16, n);
        let from_store = render(Arc::new(
            StoreProducer::open(&store.display().to_string()).expect("open"),
        ));
        let volume = DenseVolume::new(
            DenseData::U16(data.clone()),
            DIMS.map(|d| d as u64),
            SPACING,
        )
        .expect("volume");
        let from_memory = render(Arc::new(DenseProducer::new(volume, n, 8).expect("dense")));
        assert!(
            from_memory.rgba.iter().any(|p| p[3] > 0.05),
            "N={n}: the view shows the volume"
        );
        assert_eq!(
            from_store.rgba, from_memory.rgba,
            "N={n}: store and memory renders differ"
        );
    }
}

#[test]
fn a_store_over_http_renders_like_the_local_store() {
    let dir = tempfile::tempdir().expect("tempdir");
    let vol = common::synthetic(DIMS, DType::U16);
    let store = store_of(dir.path(), &vol, DType::U16, 2);
    let local = render(Arc::new(
        StoreProducer::open(&store.display().to_string()).expect("open"),
    ));
    let server = common::http::serve(dir.path().to_owned());
    let name = store
        .file_name()
        .expect("name")
        .to_string_lossy()
        .into_owned();
    let remote = render(Arc::new(
        StoreProducer::open(&format!("{}/{name}", server.url)).expect("open over http"),
    ));
    assert_eq!(local.rgba, remote.rgba);
}
