//! `StoreProducer` passes the producer conformance suite every producer promises to pass
//! (`gigavox::producer::conformance`): determinism across threads, errors not panics, classes (subtree
//! ranges, constants, Empty beyond the dims), constant bricks, bounds, borders against face neighbours
//! and clamp-to-edge, and the mip pyramid — on stores of small volumes with N=2 and N=3, for every
//! dtype, with and without the per-brick statistics, and with coarse levels synthesised in memory.

mod common;

use std::path::{Path, PathBuf};

use common::synthetic;
use gigavox::mip::DType;
use gigavox::producer::Producer;
use gigavox::producer::conformance::{self, ConformanceOptions, ConformanceReport, QUANTUM};
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer, convert};

/// No multiple of either brick size on any axis, and odd at most levels.
const DIMS: [usize; 3] = [43, 23, 31];
const SPACING: [f64; 3] = [0.5, 0.8, 1.25];

fn store_of(dir: &Path, dtype: DType, n: u32, m: u32) -> PathBuf {
    let vol = synthetic(DIMS, dtype);
    let raw = dir.join(format!("v-{dtype}-{n}-{m}.raw"));
    common::write_raw(&raw, &vol, dtype);
    let opts = RawOptions {
        dims: Some(DIMS),
        dtype: StoredType::parse(dtype.name()),
        spacing: Some(SPACING),
        ..Default::default()
    };
    let out = dir.join(format!("v-{dtype}-{n}-{m}.zarr"));
    let co = ConvertOptions {
        n,
        brick_size: m,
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

/// The dense producer's tolerance for the mip check: two quantizations, plus half a source step for
/// integer types, whose reduction rounds the mean to an integer.
fn options(p: &StoreProducer) -> ConformanceOptions {
    let [lo, hi] = p.info().value_range;
    let rounding = match p.dtype() {
        DType::F32 => 0.0,
        _ => 0.5 / (hi - lo),
    };
    ConformanceOptions {
        mip_tolerance: Some(rounding as f32 + 1.01 * QUANTUM),
        ..ConformanceOptions::default()
    }
}

fn open(path: &Path) -> StoreProducer {
    StoreProducer::open(&path.display().to_string()).expect("open store")
}

fn assert_not_vacuous(report: &ConformanceReport, what: &str, constants: bool) {
    assert!(
        report.data_nodes > 5 && report.mip_nodes > 2 && report.faces > 10,
        "{what}: {report:?}"
    );
    if constants {
        assert!(report.constant_nodes > 0, "{what}: {report:?}");
    }
}

#[test]
fn every_dtype_with_n2_and_n3() {
    let dir = tempfile::tempdir().expect("tempdir");
    for dtype in [DType::U8, DType::U16, DType::I16, DType::F32] {
        for (n, m) in [(2, 8), (3, 5), (2, 6)] {
            let p = open(&store_of(dir.path(), dtype, n, m));
            let what = format!("{dtype} N={n} M={m}");
            let report = conformance::check(&p, &options(&p));
            // The synthetic volume's empty slab and constant block make constant nodes.
            assert_not_vacuous(&report, &what, true);
        }
    }
}

/// A store without gigavox's statistics (as other tools write them) classifies every node inside the
/// volume as data over the whole range: loose bounds, still within the contract.
#[test]
fn a_store_without_statistics() {
    let dir = tempfile::tempdir().expect("tempdir");
    for n in [2, 3] {
        let path = store_of(dir.path(), DType::U16, n, 6);
        let levels = open(&path).info().tree.depth as usize;
        for k in 0..levels {
            std::fs::remove_dir_all(stats_dir(&path, k)).expect("remove statistics");
        }
        let p = open(&path);
        let report = conformance::check(&p, &options(&p));
        assert_not_vacuous(&report, &format!("no statistics N={n}"), false);
    }
}

/// Level `k`'s statistics folder in a store `convert` wrote.
fn stats_dir(store: &Path, k: usize) -> PathBuf {
    store.join(gigavox_store::layout::stats_path(k).trim_start_matches('/'))
}

/// Every node's class down to `levels` levels, in a fixed order.
fn classes(p: &StoreProducer, levels: u32) -> Vec<gigavox::producer::NodeClass> {
    let tree = p.info().tree;
    let mut out = Vec::new();
    for level in 0..levels.min(tree.depth) {
        let per_axis = tree.nodes_per_axis(level) as u32;
        for z in 0..per_axis {
            for y in 0..per_axis {
                for x in 0..per_axis {
                    let key = gigavox::tree::NodeKey::new(level, x, y, z);
                    out.push(p.classify(key).expect("classify"));
                }
            }
        }
    }
    out
}

/// A store of format version 1 kept its statistics in a `stats` group (`stats/k`): readers still
/// find them there, and classify every node exactly as from today's layout (where the statistics
/// make empty and constant nodes that a store without them would call data).
#[test]
fn statistics_in_the_version_1_layout_are_still_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = store_of(dir.path(), DType::U16, 2, 6);
    let depth = open(&path).info().tree.depth;
    let today = classes(&open(&path), depth);
    let constant = |c: &[gigavox::producer::NodeClass]| {
        c.iter().filter(|c| c.constant_value().is_some()).count()
    };
    assert!(
        constant(&today) > 0,
        "the synthetic volume makes constant nodes"
    );
    std::fs::create_dir(path.join("stats")).expect("stats group");
    std::fs::write(
        path.join("stats/zarr.json"),
        r#"{"zarr_format":3,"node_type":"group","attributes":{}}"#,
    )
    .expect("stats group metadata");
    for k in 0..depth as usize {
        std::fs::rename(stats_dir(&path, k), path.join(format!("stats/{k}"))).expect("move");
    }
    assert_eq!(classes(&open(&path), depth), today);
    std::fs::remove_dir_all(path.join("stats")).expect("remove statistics");
    let none = classes(&open(&path), depth);
    assert!(
        constant(&none) < constant(&today),
        "without statistics: {}",
        constant(&none)
    );
}

/// A store with fewer levels than its tree (as other tools may write it): the missing coarse levels are
/// box-filtered in memory at open time and must still form a conforming pyramid.
#[test]
fn a_store_whose_coarse_levels_are_synthesised() {
    let dir = tempfile::tempdir().expect("tempdir");
    for n in [2, 3] {
        let path = store_of(dir.path(), DType::I16, n, 5);
        let p = open(&path);
        let depth = p.info().tree.depth as usize;
        assert!(depth >= 3, "N={n}: depth {depth}");
        drop(p);
        // Keep store levels 0 and 1; drop the rest and say so in the OME metadata.
        for level in 2..depth {
            std::fs::remove_dir_all(path.join(level.to_string())).expect("remove level");
        }
        let meta_path = path.join("zarr.json");
        let mut meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&meta_path).expect("read zarr.json"))
                .expect("zarr.json is JSON");
        let datasets = &mut meta["attributes"]["ome"]["multiscales"][0]["datasets"];
        datasets
            .as_array_mut()
            .expect("datasets is an array")
            .truncate(2);
        meta["attributes"]["gigavox"]["levels"] = serde_json::json!(2);
        std::fs::write(&meta_path, meta.to_string()).expect("write zarr.json");
        let p = open(&path);
        let stored = p.level_summaries().iter().filter(|l| l.stored).count();
        assert_eq!(stored, 2, "N={n}: two levels read from the store");
        let report = conformance::check(&p, &options(&p));
        assert_not_vacuous(&report, &format!("synthesised N={n}"), false);
    }
}
