//! A volume held in memory (`DenseProducer`) and the same volume converted to a store (`StoreProducer`)
//! are one volume: the same `VolumeInfo`, the same class and the same brick, border included, for every
//! node of every level (beyond the dims too), and bit-identical converged images. The volume is chosen to
//! make the two paths disagree if anything differs: dims that are no multiple of the brick and odd at
//! every level, anisotropic spacing, CT-like i16 values (air, an outside-the-scan fill, tissue and bone)
//! with negative numbers, and f32 data whose normalisation depends on the data range.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use common::Vol;
use gigavox::backend::CpuBackend;
use gigavox::brick::BrickLayout;
use gigavox::cache::CacheConfig;
use gigavox::mip::DType;
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{Image, RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session};
use gigavox::tree::NodeKey;
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer, convert};

const DIMS: [usize; 3] = [37, 29, 23];
const SPACING: [f64; 3] = [0.957, 0.957, 1.5];
const M: u32 = 8;

/// CT numbers: air (−1024) below z = 10, the scanner's outside-the-field fill (−3024) from x = 30, and
/// above the air an ellipsoid of soft tissue (≈40 ± noise) holding a bone rod (≈1200). Bricks of every
/// kind: constant air, constant fill, data, and (the dims being no multiple of M) nodes beyond the dims.
fn ct(dims: [usize; 3]) -> Vol {
    let mut v = Vec::with_capacity(dims.iter().product());
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let noise = ((state >> 40) % 61) as f64 - 30.0;
                let p = [x as f64 - 15.0, y as f64 - 14.0, z as f64 - 16.0];
                let body = (p[0] / 12.0).powi(2) + (p[1] / 11.0).powi(2) + (p[2] / 7.0).powi(2);
                let value = if z < 10 {
                    -1024.0
                } else if x >= 30 {
                    -3024.0
                } else if body > 1.0 {
                    -1024.0 + noise.abs() / 3.0
                } else if (p[0] - 3.0).powi(2) + (p[1] + 1.0).powi(2) < 6.0 {
                    1200.0 + 8.0 * noise
                } else {
                    40.0 + noise
                };
                v.push(value.round());
            }
        }
    }
    Vol { dims, v }
}

fn store_of(dir: &Path, vol: &Vol, dtype: DType, n: u32) -> PathBuf {
    let raw = dir.join(format!("ct-{dtype}-{n}.raw"));
    common::write_raw(&raw, vol, dtype);
    let opts = RawOptions {
        dims: Some(vol.dims),
        dtype: StoredType::parse(dtype.name()),
        spacing: Some(SPACING),
        ..Default::default()
    };
    let out = dir.join(format!("ct-{dtype}-{n}.zarr"));
    let co = ConvertOptions {
        n,
        brick_size: M,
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

fn dense_of(vol: &Vol, dtype: DType, n: u32) -> DenseProducer {
    let data = match dtype {
        DType::I16 => DenseData::I16(vol.v.iter().map(|&v| v as i16).collect()),
        DType::F32 => DenseData::F32(vol.v.iter().map(|&v| v as f32).collect()),
        DType::U16 => DenseData::U16(vol.v.iter().map(|&v| v as u16).collect()),
        DType::U8 => DenseData::U8(vol.v.iter().map(|&v| v as u8).collect()),
    };
    let volume = DenseVolume::new(data, vol.dims.map(|d| d as u64), SPACING).expect("volume");
    DenseProducer::new(volume, n, M).expect("dense producer")
}

/// Every node of every level: the same class and the same brick from both producers. Returns how many
/// nodes were data, constant/empty inside the dims, and beyond the dims.
fn assert_same_nodes(dense: &dyn Producer, store: &dyn Producer, what: &str) -> [usize; 3] {
    let (d, s) = (dense.info(), store.info());
    assert_eq!(d.tree, s.tree, "{what}: trees differ");
    assert_eq!(d.dims, s.dims, "{what}: dims differ");
    assert_eq!(d.spacing, s.spacing, "{what}: spacing differs");
    assert_eq!(d.value_range, s.value_range, "{what}: value ranges differ");
    let tree = d.tree;
    let voxels = BrickLayout::new(M).voxels();
    let (mut bd, mut bs) = (vec![0u16; voxels], vec![0u16; voxels]);
    let mut kinds = [0usize; 3];
    for level in 0..tree.depth {
        let per_axis = tree.nodes_per_axis(level) as u32;
        for z in 0..per_axis {
            for y in 0..per_axis {
                for x in 0..per_axis {
                    let key = NodeKey::new(level, x, y, z);
                    let (cd, cs) = (dense.classify(key).expect("dense"), store.classify(key));
                    // Dense says Constant(0) inside the volume where the store says Empty: the same
                    // node for the renderer (Empty is Constant(0)), so compare constant values.
                    let cs = cs.expect("store");
                    match (cd.constant_value(), cs.constant_value()) {
                        (Some(a), Some(b)) => assert_eq!(a, b, "{what}: {key} constants"),
                        _ => assert_eq!(cd, cs, "{what}: {key} classes differ"),
                    }
                    dense.produce_brick(key, &mut bd).expect("dense brick");
                    store.produce_brick(key, &mut bs).expect("store brick");
                    if let Some(i) = (0..voxels).find(|&i| bd[i] != bs[i]) {
                        panic!(
                            "{what}: brick {key} differs at voxel {i}: dense {} vs store {} \
                             ({} voxels differ)",
                            bd[i],
                            bs[i],
                            (0..voxels).filter(|&i| bd[i] != bs[i]).count()
                        );
                    }
                    let inside = key
                        .first_voxel(M)
                        .iter()
                        .zip(gigavox::producer::grid::level_dims(d, level))
                        .all(|(&f, dim)| (f as u64) < dim);
                    kinds[match (inside, cd.constant_value()) {
                        (false, _) => 2,
                        (true, Some(_)) => 1,
                        (true, None) => 0,
                    }] += 1;
                }
            }
        }
    }
    kinds
}

fn render(producer: Arc<dyn Producer>, dtype: DType) -> Image {
    let info = producer.info().clone();
    let tf = TransferFunction::preset("bone", info.world_extent().max_element()).expect("preset");
    // The window of the report: CT numbers −1024..2000 (for f32 the same numbers, in its own range).
    let window = match dtype {
        DType::I16 | DType::F32 => Window::new(info.value_range, -1024.0, 2000.0).expect("window"),
        _ => Window::IDENTITY,
    };
    let view = View {
        camera: Camera::framing(info.world_extent()),
        width: 40,
        height: 36,
        tf: Arc::new(TfTables::new(&tf)),
        window,
        settings: RenderSettings {
            shading: Shading::None,
            ..Default::default()
        },
    };
    let budget = PoolBudget {
        node_pool_bytes: 1 << 20,
        brick_pool_bytes: 2 << 20,
    };
    let layout = PoolLayout::new(&info.tree, budget, 4096).expect("layout");
    let mut session = Session::new(
        producer,
        CpuBackend::new(info, layout),
        CacheConfig::default(),
    )
    .expect("session");
    let still = session.render_still(&view, 100, |_| {}).expect("render");
    assert_eq!(still.convergence, Convergence::Converged);
    still.image
}

fn check(dtype: DType, n: u32) {
    let dir = tempfile::tempdir().expect("tempdir");
    let vol = ct(DIMS);
    let path = store_of(dir.path(), &vol, dtype, n);
    let store = StoreProducer::open(&path.display().to_string()).expect("open store");
    let dense = dense_of(&vol, dtype, n);
    let what = format!("{dtype} N={n}");
    let kinds = assert_same_nodes(&dense, &store, &what);
    assert!(
        kinds.iter().all(|&k| k > 0),
        "{what}: data, constant and outside nodes all met: {kinds:?}"
    );
    let from_store = render(Arc::new(store), dtype);
    let from_memory = render(Arc::new(dense), dtype);
    assert!(
        from_memory.rgba.iter().filter(|p| p[3] > 0.05).count() > 40,
        "{what}: the view shows the volume"
    );
    assert!(
        from_store.rgba == from_memory.rgba,
        "{what}: store and memory renders differ in {} of {} pixels",
        from_store
            .rgba
            .iter()
            .zip(&from_memory.rgba)
            .filter(|(a, b)| a != b)
            .count(),
        from_store.rgba.len()
    );
}

#[test]
fn i16_ct_n2() {
    check(DType::I16, 2);
}

#[test]
fn i16_ct_n3() {
    check(DType::I16, 3);
}

#[test]
fn f32_ct_n2() {
    check(DType::F32, 2);
}

#[test]
fn f32_ct_n3() {
    check(DType::F32, 3);
}

/// An f32 volume of one value has no range of its own: both paths widen it the same way.
#[test]
fn a_uniform_f32_volume_has_the_same_value_range_in_memory_and_in_its_store() {
    let dir = tempfile::tempdir().expect("tempdir");
    let vol = Vol {
        dims: [9, 5, 3],
        v: vec![2.5; 9 * 5 * 3],
    };
    let path = store_of(dir.path(), &vol, DType::F32, 2);
    let store = StoreProducer::open(&path.display().to_string()).expect("open store");
    let dense = dense_of(&vol, DType::F32, 2);
    assert_eq!(dense.info().value_range, [2.5, 3.5]);
    assert_same_nodes(&dense, &store, "uniform f32");
}
