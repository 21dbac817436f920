//! OpenVDB files through the binary: `render FILE.vdb` equals rendering the store `convert` makes of
//! it, and equals rendering the same values given as a raw file; `info` lists the grids; bad files exit
//! 2 with one line and write nothing. The fixtures and their expected values (OpenVDB's own reading)
//! are the store crate's (crates/gigavox-store/tests/fixtures/vdb).

use std::io::Read;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../gigavox-store/tests/fixtures/vdb")
}

mod common;

use common::{gigavox, gigavox_ok};

fn ok(args: &[&str], dir: &Path) -> String {
    String::from_utf8_lossy(&gigavox_ok(args, dir).stdout).into_owned()
}

/// OpenVDB's values of `grid` in `file` (float64 .npy, gzipped, z, y, x) as f32, and the expected
/// metadata.
fn expected(file: &str, grid: &str) -> (Vec<f32>, serde_json::Value) {
    let dir = fixtures().join("expected");
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(
        std::fs::File::open(dir.join(format!("{file}.{grid}.npy.gz"))).unwrap(),
    )
    .read_to_end(&mut bytes)
    .unwrap();
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let values = bytes[10 + len..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32)
        .collect();
    let meta = std::fs::read_to_string(dir.join(format!("{file}.{grid}.json"))).unwrap();
    (values, serde_json::from_str(&meta).unwrap())
}

fn pixels(path: &Path) -> Vec<u8> {
    image::open(path).unwrap().to_rgba8().into_raw()
}

const LOOK: [&str; 6] = ["--size", "40x40", "--shading", "none", "--backend", "cpu"];

/// Renders `file`'s grid three ways (the .vdb, its store, its values as raw f32) and compares.
fn three_ways(file: &str, grid: &str, level_set: bool) {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path();
    let vdb = fixtures().join(format!("{file}.vdb"));
    let vdb = vdb.to_str().unwrap();
    let pick = ["--grid", grid];
    ok(&[&["convert", vdb, "s.zarr"][..], &pick].concat(), dir);
    ok(
        &[&["render", vdb, "-o", "vdb.png"][..], &pick, &LOOK].concat(),
        dir,
    );
    ok(
        &[&["render", "s.zarr", "-o", "store.png"][..], &LOOK].concat(),
        dir,
    );

    let (mut values, meta) = expected(file, grid);
    if level_set {
        for v in &mut values {
            *v = (-*v).max(0.0);
        }
    }
    let lo: Vec<i64> = serde_json::from_value(meta["index_min"].clone()).unwrap();
    let hi: Vec<i64> = serde_json::from_value(meta["index_max"].clone()).unwrap();
    let voxel: Vec<f64> = serde_json::from_value(meta["voxel_size"].clone()).unwrap();
    let dims: Vec<String> = (0..3).map(|a| (hi[a] - lo[a] + 1).to_string()).collect();
    let spacing: Vec<String> = voxel.iter().map(|v| v.to_string()).collect();
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(dir.join("v.raw"), bytes).unwrap();
    let (dims, spacing) = (dims.join(","), spacing.join(","));
    let raw = ["--dims", &dims, "--dtype", "f32", "--spacing", &spacing];
    ok(
        &[&["render", "v.raw", "-o", "raw.png"][..], &raw, &LOOK].concat(),
        dir,
    );

    let v = pixels(&dir.join("vdb.png"));
    assert!(
        v.chunks_exact(4).filter(|p| p[3] > 10).count() > 50,
        "{file}: the view shows the volume"
    );
    assert!(
        v == pixels(&dir.join("store.png")),
        "{file}: .vdb and its store differ"
    );
    assert!(
        v == pixels(&dir.join("raw.png")),
        "{file}: .vdb and its raw values differ"
    );
}

#[test]
fn a_vdb_renders_as_its_store_and_as_its_raw_values() {
    three_ways("float", "density", false);
    three_ways("half", "density", false);
    three_ways("double", "density", false);
    three_ways("sparse", "density", false);
    three_ways("two_grids", "temperature", false);
    three_ways("level_set", "surface", true);
}

#[test]
fn info_lists_the_grids() {
    let t = tempfile::tempdir().unwrap();
    let vector = fixtures().join("vector.vdb");
    let out = ok(&["info", vector.to_str().unwrap()], t.path());
    for needle in [
        "velocity",
        "Tree_vec3s_5_4_3 vector",
        "smoke",
        "default    smoke",
    ] {
        assert!(out.contains(needle), "info lacks {needle:?}:\n{out}");
    }
    let ls = fixtures().join("level_set.vdb");
    let out = ok(&["info", ls.to_str().unwrap()], t.path());
    assert!(out.contains("level set") && out.contains("7674"), "{out}");
}

/// Exit 2, one line on stderr containing `needle`, and nothing written in `dir`.
fn fails(dir: &Path, args: &[&str], needle: &str) {
    let before = std::fs::read_dir(dir).unwrap().count();
    let out = gigavox(args, dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    assert!(
        stderr.contains(needle),
        "{args:?}: {stderr:?} lacks {needle:?}"
    );
    assert_eq!(
        std::fs::read_dir(dir).unwrap().count(),
        before,
        "{args:?} wrote something"
    );
}

#[test]
fn bad_vdb_input_exits_2_with_one_line_and_writes_nothing() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path();
    let input = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixtures().join("float.vdb")).unwrap();
    let cut = input.path().join("cut.vdb");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let mut wrong = bytes.clone();
    wrong[1] = b'X';
    let magic = input.path().join("magic.vdb");
    std::fs::write(&magic, &wrong).unwrap();
    let two = fixtures().join("two_grids.vdb");
    let vector = fixtures().join("vector.vdb");
    let [cut, magic, two, vector] = [&cut, &magic, &two, &vector].map(|p| p.to_str().unwrap());
    for (source, grid, needle) in [
        (cut, None, "truncated"),
        (magic, None, "magic number"),
        (two, Some("pressure"), "temperature"),
        (vector, Some("velocity"), "vector grid"),
    ] {
        let pick: Vec<&str> = grid.map(|g| vec!["--grid", g]).unwrap_or_default();
        fails(
            dir,
            &[&["convert", source, "o.zarr"][..], &pick].concat(),
            needle,
        );
        fails(
            dir,
            &[&["render", source, "-o", "o.png"][..], &pick, &LOOK].concat(),
            needle,
        );
        if grid.is_none() {
            fails(dir, &["info", source], needle);
        }
    }
    fails(
        dir,
        &["render", "sphere", "--grid", "density", "-o", "o.png"],
        "--grid",
    );
}
