//! The OpenVDB reader against files OpenVDB 10 wrote (tests/fixtures/vdb, made by make_fixtures.py):
//! each grid decodes to exactly the values OpenVDB itself reads, with OpenVDB's bounding box, spacing
//! and origin; bad files (truncated, corrupt, wrong magic, a vector or unknown grid) are errors, never
//! panics.

use std::io::Read;
use std::path::{Path, PathBuf};

use gigavox_store::Error;
use gigavox_store::source::vdb::{self, Class, Kind, Values};
use gigavox_store::source::{self, RawOptions, SlabReader};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vdb")
}

fn fixture(name: &str) -> PathBuf {
    dir().join(format!("{name}.vdb"))
}

fn index() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir().join("index.json")).unwrap()).unwrap()
}

fn expected_meta(file: &str, grid: &str) -> serde_json::Value {
    let p = dir().join(format!("expected/{file}.{grid}.json"));
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The expected values (float64 .npy, gzipped) and their shape (z, y, x).
fn expected_values(file: &str, grid: &str) -> (Vec<f64>, [usize; 3]) {
    let p = dir().join(format!("expected/{file}.{grid}.npy.gz"));
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(p).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    assert_eq!(&bytes[..6], b"\x93NUMPY");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
    assert!(
        header.contains("'<f8'") && header.contains("False"),
        "{header}"
    );
    let shape: Vec<usize> = header
        .split_once("'shape': (")
        .unwrap()
        .1
        .split_once(')')
        .unwrap()
        .0
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let values = bytes[10 + len..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (values, [shape[0], shape[1], shape[2]])
}

/// Every sample of `reader`, read a few planes at a time so slabs cut through leaves and tiles.
fn read_all(reader: &mut dyn SlabReader) -> Result<Vec<f32>, Error> {
    let h = reader.header().clone();
    let mut out = Vec::new();
    let mut z = 0;
    while z < h.dims[2] {
        let n = 3.min(h.dims[2] - z);
        match reader.read_planes(n)? {
            gigavox_store::Samples::F32(v) => out.extend(v),
            other => panic!("vdb yields f32, got {:?}", other.dtype()),
        }
        z += n;
    }
    Ok(out)
}

fn check_grid(file: &str, grid: Option<&str>, expected_grid: &str) {
    let mut reader =
        vdb::open(&fixture(file), grid, Values::AsStored).unwrap_or_else(|e| panic!("{file}: {e}"));
    let meta = expected_meta(file, expected_grid);
    let (want, [z, y, x]) = expected_values(file, expected_grid);
    let h = reader.header().clone();
    assert_eq!(h.dims, [x, y, z], "{file}: dims");
    let voxel: Vec<f64> = serde_json::from_value(meta["voxel_size"].clone()).unwrap();
    let centre: Vec<f64> = serde_json::from_value(meta["world_of_min"].clone()).unwrap();
    for a in 0..3 {
        assert_eq!(h.spacing[a], voxel[a], "{file}: spacing");
        let origin = centre[a] - 0.5 * voxel[a];
        assert!(
            (h.origin[a] - origin).abs() < 1e-12,
            "{file}: origin {:?}",
            h.origin
        );
    }
    assert_eq!(reader.grid().summary.name, expected_grid);
    let got = read_all(&mut reader).unwrap();
    assert_eq!(got.len(), want.len());
    let mismatches = got
        .iter()
        .zip(&want)
        .filter(|(g, w)| g.to_bits() != (**w as f32).to_bits())
        .count();
    assert_eq!(
        mismatches, 0,
        "{file}: {mismatches} voxels differ from OpenVDB's"
    );
}

#[test]
fn every_fixture_decodes_to_openvdbs_values() {
    let index = index();
    for (file, entry) in index.as_object().unwrap() {
        if file == "rotated" {
            continue;
        }
        let default = entry["default"].as_str().unwrap();
        check_grid(file, None, default);
    }
}

#[test]
fn a_grid_is_chosen_by_name_and_density_by_default() {
    check_grid("two_grids", Some("temperature"), "temperature");
    check_grid("two_grids", Some("density"), "density");
    check_grid("two_grids", None, "density");
    // No density: the first scalar grid, past the vector one.
    check_grid("vector", None, "smoke");
}

#[test]
fn sparse_tiles_and_inactive_regions() {
    let (want, [z, y, x]) = expected_values("sparse", "density");
    let at = |i: usize, j: usize, k: usize| want[(k * y + j) * x + i];
    // The active 128³ tile, the 8³ one, the inactive tile of −1, a lone voxel, the background.
    assert_eq!((at(0, 0, 0), at(127, 127, 127)), (2.0, 2.0));
    assert_eq!(at(130, 3, 3), 3.0);
    assert_eq!(at(130, 10, 3), -1.0);
    assert_eq!(at(140, 20, 5), 5.0);
    assert_eq!(at(130, 101, 120), 9.0);
    assert_eq!(at(139, 60, 60), 0.25);
    assert_eq!([x, y, z], [141, 128, 128]);
    check_grid("sparse", None, "density");
}

#[test]
fn level_sets_render_as_the_depth_inside() {
    let mut reader = vdb::open(&fixture("level_set"), None, Values::ForRendering).unwrap();
    assert_eq!(reader.grid().summary.class, Class::LevelSet);
    let (want, _) = expected_values("level_set", "surface");
    let got = read_all(&mut reader).unwrap();
    let inside = want.iter().filter(|&&w| w < 0.0).count();
    assert!(inside > 100, "the sphere has an inside");
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(*g, (-(*w as f32)).max(0.0));
    }
}

#[test]
fn listing_matches_openvdb() {
    let index = index();
    for (file, entry) in index.as_object().unwrap() {
        let grids = vdb::list(&fixture(file)).unwrap();
        let mut got: Vec<(String, String)> = grids
            .iter()
            .map(|g| (g.name.clone(), g.grid_type.clone()))
            .collect();
        got.sort();
        let want: Vec<(String, String)> = entry["grids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| {
                (
                    g["name"].as_str().unwrap().to_owned(),
                    g["type"].as_str().unwrap().to_owned(),
                )
            })
            .collect();
        assert_eq!(got, want, "{file}");
        for g in &grids {
            if g.kind == Kind::Vector {
                continue;
            }
            let meta = expected_meta(file, &g.name);
            assert_eq!(
                g.active_voxels,
                meta["active_voxels"].as_u64(),
                "{file}/{}",
                g.name
            );
            if file != "rotated" {
                let lo: [i64; 3] = serde_json::from_value(meta["index_min"].clone()).unwrap();
                let hi: [i64; 3] = serde_json::from_value(meta["index_max"].clone()).unwrap();
                assert_eq!(g.bbox, Some([lo, hi]), "{file}/{}", g.name);
            }
            assert_eq!(g.class.to_string(), meta["class"].as_str().unwrap());
        }
    }
    let half = vdb::list(&fixture("half")).unwrap();
    assert!(half[0].half);
    let vector = vdb::list(&fixture("vector")).unwrap();
    assert!(
        vector
            .iter()
            .any(|g| g.kind == Kind::Vector && g.name == "velocity")
    );
}

fn open_error(path: &Path, grid: Option<&str>) -> Error {
    match source::open_grid(path, &RawOptions::default(), grid) {
        Ok(mut r) => match read_all(r.as_mut()) {
            Ok(_) => panic!("{} opened and read", path.display()),
            Err(e) => e,
        },
        Err(e) => e,
    }
}

#[test]
fn refusals_name_the_problem() {
    let e = open_error(&fixture("two_grids"), Some("pressure")).to_string();
    assert!(
        e.contains("pressure") && e.contains("density") && e.contains("temperature"),
        "{e}"
    );
    let e = open_error(&fixture("vector"), Some("velocity"));
    assert!(matches!(e, Error::Unsupported { .. }), "{e}");
    assert!(e.to_string().contains("vector grid"), "{e}");
    let e = open_error(&fixture("rotated"), None);
    assert!(e.to_string().contains("rotation"), "{e}");
    assert!(e.is_user_error());

    let tmp = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(fixture("float")).unwrap();
    bytes[0] ^= 0xff;
    let bad = tmp.path().join("magic.vdb");
    std::fs::write(&bad, &bytes).unwrap();
    let e = open_error(&bad, None);
    assert!(e.to_string().contains("magic number"), "{e}");
    // --grid for a format without grids is refused rather than ignored.
    let e = source::open_grid(
        &fixture("float").with_extension("npy"),
        &RawOptions::default(),
        Some("x"),
    );
    assert!(e.is_err());
}

/// Truncated at every offset of the small files (strided on the larger): always an error, never a
/// panic.
#[test]
fn truncated_files_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    for file in [
        "float",
        "half",
        "double",
        "compress_zip",
        "two_grids",
        "level_set",
        "sparse",
    ] {
        let bytes = std::fs::read(fixture(file)).unwrap();
        let stride = (bytes.len() / 400).max(1);
        let path = tmp.path().join(format!("{file}.vdb"));
        for cut in (0..bytes.len()).step_by(stride).chain([bytes.len() - 1]) {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let e = open_error(&path, None);
            assert!(e.is_user_error(), "{file} cut at {cut}: {e}");
            assert!(vdb::list(&path).is_err(), "{file} cut at {cut} lists");
        }
    }
}

/// Corrupted bytes anywhere (a deterministic spread of offsets and values): an error or a decode,
/// never a panic, and never a huge allocation.
#[test]
fn corrupt_files_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    for file in [
        "float",
        "compress_zip",
        "compress_none",
        "half",
        "level_set",
        "vector",
    ] {
        let bytes = std::fs::read(fixture(file)).unwrap();
        let path = tmp.path().join(format!("{file}.vdb"));
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..300 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let mut b = bytes.clone();
            let at = (state % b.len() as u64) as usize;
            b[at] = (state >> 32) as u8;
            if state & 1 == 0 && at + 4 < b.len() {
                b[at..at + 4].copy_from_slice(&[0xff, 0xff, 0xff, 0x7f]);
            }
            std::fs::write(&path, &b).unwrap();
            if let Ok(mut r) = vdb::open(&path, None, Values::AsStored) {
                // A corrupt node position can make the box huge; its first planes are enough.
                if r.header().dims.iter().product::<usize>() < 1 << 22 {
                    let _ = read_all(&mut r);
                } else {
                    let _ = r.read_planes(1);
                }
            }
            let _ = vdb::list(&path);
        }
    }
}
