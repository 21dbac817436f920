//! Interop with zarr-python and ome-zarr-py through `tests/python/check_store.py`. Skips with one line
//! when `python3 -c "import zarr, ome_zarr"` fails, unless `GIGAVOX_REQUIRE_PYTHON_ZARR=1` (then fails).

mod common;

use std::path::Path;
use std::process::Command;

use gigavox::mip::DType;
use gigavox::producer::Producer;
use gigavox::tree::NodeKey;
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer, convert};

fn python_ready() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import zarr, ome_zarr"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        if std::env::var("GIGAVOX_REQUIRE_PYTHON_ZARR").as_deref() == Ok("1") {
            panic!("GIGAVOX_REQUIRE_PYTHON_ZARR=1 but python3 cannot import zarr and ome_zarr");
        }
        eprintln!(
            "skipping: python3 with zarr and ome_zarr not available (pip install zarr ome-zarr)"
        );
    }
    ok
}

fn script(args: &[&str], cwd: &Path) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_store.py");
    let out = Command::new("python3")
        .arg(path)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "check_store.py {args:?} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn python_reads_gigavox_stores() {
    if !python_ready() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    for (dtype, n, unit) in [(DType::U16, 2, Some("micrometer")), (DType::F32, 3, None)] {
        let vol = common::synthetic([37, 20, 13], dtype);
        let raw = dir.path().join(format!("{dtype}.raw"));
        common::write_raw(&raw, &vol, dtype);
        let opts = RawOptions {
            dims: Some(vol.dims),
            dtype: StoredType::parse(dtype.name()),
            spacing: Some([0.5, 1.0, 2.0]),
            ..Default::default()
        };
        let out = dir.path().join(format!("{dtype}.zarr"));
        let co = ConvertOptions {
            n,
            brick_size: 8,
            shard: 2,
            unit: unit.map(str::to_owned),
            ..Default::default()
        };
        convert(
            source::open(&raw, &opts).expect("open"),
            &out,
            &co,
            &NoProgress,
        )
        .expect("convert");
        let np = if dtype == DType::U16 {
            "uint16"
        } else {
            "float32"
        };
        let (store, raw, n) = (
            out.display().to_string(),
            raw.display().to_string(),
            n.to_string(),
        );
        let mut args = vec!["check", &store, &raw, "37", "20", "13", np, &n];
        args.extend(unit);
        script(&args, dir.path());
    }
}

#[test]
fn gigavox_reads_ome_zarr_py_output() {
    if !python_ready() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    script(&["write", "py.zarr", "py.raw"], dir.path());
    let bytes = std::fs::read(dir.path().join("py.raw")).expect("raw");
    let vol = common::Vol {
        dims: [30, 20, 12],
        v: bytes
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]) as f64)
            .collect(),
    };
    let p = StoreProducer::open(&dir.path().join("py.zarr").display().to_string())
        .expect("open py store");
    let info = p.info().clone();
    assert_eq!(info.dims, [30, 20, 12]);
    assert_eq!(info.spacing, [0.5, 1.0, 2.0]);
    assert_eq!(info.tree.brick_size, 8); // from the chunk shape
    assert_eq!(info.tree.depth, 3); // two stored levels, the third synthesised
    let m = 8;
    let mut level = vol;
    for l in (0..info.tree.depth).rev() {
        let k = 1u32 << l;
        for z in 0..k {
            for y in 0..k {
                for x in 0..k {
                    let inside = [x, y, z]
                        .iter()
                        .zip(level.dims)
                        .all(|(&c, d)| (c as usize) * m < d);
                    if !inside {
                        continue;
                    }
                    let key = NodeKey::new(l, x, y, z);
                    let mut b = vec![0u16; (m + 2).pow(3)];
                    p.produce_brick(key, &mut b).expect("brick");
                    let want =
                        common::brick(&level, m, [x, y, z].map(|c| c as usize), [0.0, 65535.0]);
                    assert!(b == want, "brick {key} differs");
                    let class = p.classify(key).expect("classify");
                    let (lo, hi) = (
                        *want.iter().min().expect("v"),
                        *want.iter().max().expect("v"),
                    );
                    match class.content {
                        gigavox::producer::Content::Empty => assert_eq!((lo, hi), (0, 0)),
                        gigavox::producer::Content::Constant(c) => assert_eq!(
                            (lo, hi),
                            (gigavox::brick::quantize(c), gigavox::brick::quantize(c))
                        ),
                        // Data bounds cover the node's whole subtree, so they contain its own brick's
                        // range (without gigavox statistics they are the whole range).
                        gigavox::producer::Content::Data { min, max } => assert!(
                            gigavox::brick::quantize(min) <= lo
                                && hi <= gigavox::brick::quantize(max),
                            "{key}: [{min}, {max}] does not bound [{lo}, {hi}]"
                        ),
                    }
                }
            }
        }
        level = common::reduce(&level, 2, DType::U16);
    }
}
