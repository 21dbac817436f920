//! convert → store → read back: level 0 equals the source, level k the box-filtered level 0, statistics
//! are exact with their border, and StoreProducer's bricks equal bricks cut from the source directly.

mod common;

use std::time::Instant;

use common::{Vol, synthetic};
use gigavox::mip::DType;
use gigavox::producer::{Content, Producer};
use gigavox::tree::NodeKey;
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer, convert};

const DIMS: [usize; 3] = [100, 37, 64];
const SPACING: [f64; 3] = [0.5, 0.75, 2.0];
const M: usize = 8;

fn stored(dtype: DType) -> StoredType {
    StoredType::parse(dtype.name()).expect("dtype name parses")
}

fn check(dtype: DType, n: usize) {
    let t0 = Instant::now();
    let dir = tempfile::tempdir().expect("tempdir");
    let vol = synthetic(DIMS, dtype);
    let raw = dir.path().join("v.raw");
    common::write_raw(&raw, &vol, dtype);
    let reader = source::open(
        &raw,
        &RawOptions {
            dims: Some(DIMS),
            dtype: Some(stored(dtype)),
            spacing: Some(SPACING),
            ..Default::default()
        },
    )
    .expect("open raw");
    let out = dir.path().join("v.zarr");
    let options = ConvertOptions {
        n: n as u32,
        brick_size: M as u32,
        shard: 2,
        ..Default::default()
    };
    let summary = convert(reader, &out, &options, &NoProgress).expect("convert");
    let depth = summary.tree.depth as usize;
    assert_eq!(summary.attrs.levels as usize, depth);
    assert!(
        !std::fs::read_dir(dir.path())
            .expect("list")
            .flatten()
            .any(|e| e.file_name().to_string_lossy().contains(".partial-"))
    );

    // Levels: 0 is the source, k the reference box filter of k−1.
    let mut level = vol.clone();
    let mut levels: Vec<Vol> = Vec::new();
    for k in 0..depth {
        if k > 0 {
            level = common::reduce(&level, n, dtype);
        }
        let (shape, got) = common::read_array(&out, &format!("/{k}"), dtype);
        assert_eq!(
            shape,
            vec![
                level.dims[2] as u64,
                level.dims[1] as u64,
                level.dims[0] as u64
            ]
        );
        assert!(
            got == level.v,
            "{dtype} N={n} level {k} differs from the reference box filter"
        );
        // Statistics with border.
        let (sshape, stats) =
            common::read_array(&out, &gigavox_store::layout::stats_path(k), dtype);
        let b = level.dims.map(|d| d.div_ceil(M));
        assert_eq!(sshape, vec![b[2] as u64, b[1] as u64, b[0] as u64, 2]);
        for bz in 0..b[2] {
            for by in 0..b[1] {
                for bx in 0..b[0] {
                    let i = ((bz * b[1] + by) * b[0] + bx) * 2;
                    let want = common::brick_range(&level, M, [bx, by, bz]);
                    assert_eq!(
                        (stats[i], stats[i + 1]),
                        want,
                        "{dtype} level {k} brick {bx},{by},{bz}"
                    );
                }
            }
        }
        levels.push(level.clone());
    }

    // The producer: every node of every tree level.
    let producer = StoreProducer::open(&out.display().to_string()).expect("open store");
    let info = producer.info().clone();
    assert_eq!(info.dims, DIMS.map(|d| d as u64));
    assert_eq!(info.spacing, SPACING);
    assert_eq!(info.tree.depth as usize, depth);
    let range = match dtype.natural_range() {
        Some(r) => r,
        None => {
            let lo = vol.v.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = vol.v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            [lo, hi]
        }
    };
    assert_eq!(info.value_range, range);
    let mut buf = vec![0u16; (M + 2).pow(3)];
    let mut kinds = [0usize; 3];
    for l in 0..depth {
        let lv: &Vol = &levels[depth - 1 - l];
        let per_axis = n.pow(l as u32);
        for z in 0..per_axis {
            for y in 0..per_axis {
                for x in 0..per_axis {
                    let key = NodeKey::new(l as u32, x as u32, y as u32, z as u32);
                    let class = producer.classify(key).expect("classify");
                    producer.produce_brick(key, &mut buf).expect("produce");
                    let inside = [x, y, z].iter().zip(lv.dims).all(|(&c, d)| c * M < d);
                    if !inside {
                        assert_eq!(class.content, Content::Empty, "{key}");
                        assert!(buf.iter().all(|&v| v == 0));
                        continue;
                    }
                    let want = common::brick(lv, M, [x, y, z], range);
                    assert!(buf == want, "{dtype} N={n} brick {key} differs");
                    // Classes describe the subtree: the union of this brick's range and every finer
                    // brick's below it, computed here from the independently reduced levels.
                    let (lo, hi) = subtree_range(&levels, n, depth, range, l, [x, y, z]);
                    match class.content {
                        Content::Empty => {
                            assert_eq!((lo, hi), (0, 0), "{key}");
                            kinds[0] += 1;
                        }
                        Content::Constant(v) => {
                            assert_eq!(lo, hi, "{key}");
                            assert_eq!(gigavox::brick::quantize(v), lo);
                            kinds[1] += 1;
                        }
                        Content::Data { min, max } => {
                            assert_eq!(
                                (gigavox::brick::quantize(min), gigavox::brick::quantize(max)),
                                (lo, hi)
                            );
                            assert_eq!(class.terminal, l == depth - 1);
                            kinds[2] += 1;
                        }
                    }
                }
            }
        }
    }
    assert!(
        kinds[2] > 0 && kinds[1] + kinds[0] > 0,
        "{dtype}: {kinds:?}"
    );
    eprintln!(
        "{dtype} N={n}: {:?} (empty, constant, data) in {:.2?}",
        kinds,
        t0.elapsed()
    );
}

#[test]
fn u8_n2() {
    check(DType::U8, 2);
}
#[test]
fn u16_n2() {
    check(DType::U16, 2);
}
#[test]
fn i16_n2() {
    check(DType::I16, 2);
}
#[test]
fn f32_n2() {
    check(DType::F32, 2);
}
#[test]
fn u8_n3() {
    check(DType::U8, 3);
}
#[test]
fn u16_n3() {
    check(DType::U16, 3);
}
#[test]
fn i16_n3() {
    check(DType::I16, 3);
}
#[test]
fn f32_n3() {
    check(DType::F32, 3);
}

/// Range (normalised) of the brick of tree level `l` at `coords` and of every brick below it.
fn subtree_range(
    levels: &[Vol],
    n: usize,
    depth: usize,
    range: [f64; 2],
    l: usize,
    coords: [usize; 3],
) -> (u16, u16) {
    let lv = &levels[depth - 1 - l];
    let b = common::brick(lv, M, coords, range);
    let mut r = (
        *b.iter().min().expect("voxels"),
        *b.iter().max().expect("voxels"),
    );
    if l + 1 < depth {
        let finer = &levels[depth - 2 - l];
        for cz in 0..n {
            for cy in 0..n {
                for cx in 0..n {
                    let c = [coords[0] * n + cx, coords[1] * n + cy, coords[2] * n + cz];
                    if c.iter().zip(finer.dims).all(|(&c, d)| c * M < d) {
                        let s = subtree_range(levels, n, depth, range, l + 1, c);
                        r = (r.0.min(s.0), r.1.max(s.1));
                    }
                }
            }
        }
    }
    r
}
