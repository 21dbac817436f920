//! Every reader yields the dims, dtype, spacing and samples its test file holds.

mod common;

use common::files;
use gigavox::mip::DType;
use gigavox_store::Samples;
use gigavox_store::source::{self, RawOptions, SlabReader};

const DIMS: [usize; 3] = [6, 5, 4];

fn values() -> Vec<i16> {
    (0..120).map(|i| (i * 37 % 200) as i16 - 50).collect()
}

fn le(v: &[i16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Reads everything, in uneven slabs to exercise slab boundaries.
fn read_all(mut r: Box<dyn SlabReader>) -> Vec<f64> {
    let dz = r.header().dims[2];
    let mut out = Vec::new();
    let mut z = 0;
    while z < dz {
        let n = if z == 0 { 1 } else { (dz - z).min(2) };
        out.extend(r.read_planes(n).expect("read planes").to_f64());
        z += n;
    }
    out
}

fn expect(r: Box<dyn SlabReader>, dtype: DType, spacing: [f64; 3], want: &[f64]) {
    assert_eq!(r.header().dims, DIMS);
    assert_eq!(r.header().dtype, dtype);
    assert_eq!(r.header().spacing, spacing);
    assert_eq!(read_all(r), want);
}

fn as_f64(v: &[i16]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

#[test]
fn raw_plain_gzip_zstd_and_big_endian() {
    let dir = tempfile::tempdir().expect("tempdir");
    let v = values();
    let opts = RawOptions {
        dims: Some(DIMS),
        dtype: source::StoredType::parse("i16"),
        spacing: Some([1.0, 2.0, 3.0]),
        ..Default::default()
    };
    let plain = dir.path().join("a.raw");
    std::fs::write(&plain, le(&v)).expect("write");
    expect(
        source::open(&plain, &opts).expect("open"),
        DType::I16,
        [1.0, 2.0, 3.0],
        &as_f64(&v),
    );
    let gz = dir.path().join("a.raw.gz");
    std::fs::write(&gz, files::gzip(&le(&v))).expect("write");
    expect(
        source::open(&gz, &opts).expect("open"),
        DType::I16,
        [1.0, 2.0, 3.0],
        &as_f64(&v),
    );
    let zst = dir.path().join("a.raw.zst");
    std::fs::write(&zst, zstd::encode_all(&le(&v)[..], 3).expect("zstd")).expect("write");
    expect(
        source::open(&zst, &opts).expect("open"),
        DType::I16,
        [1.0, 2.0, 3.0],
        &as_f64(&v),
    );
    let be = dir.path().join("b.raw");
    std::fs::write(
        &be,
        v.iter().flat_map(|x| x.to_be_bytes()).collect::<Vec<_>>(),
    )
    .expect("write");
    let big = RawOptions {
        endian: source::Endian::Big,
        ..opts.clone()
    };
    expect(
        source::open(&be, &big).expect("open"),
        DType::I16,
        [1.0, 2.0, 3.0],
        &as_f64(&v),
    );
    // i8 widens to i16.
    let i8s: Vec<u8> = (0..120).map(|i| (i as i8).wrapping_mul(3) as u8).collect();
    let p = dir.path().join("c.raw");
    std::fs::write(&p, &i8s).expect("write");
    let o8 = RawOptions {
        dtype: source::StoredType::parse("int8"),
        ..opts
    };
    let want: Vec<f64> = i8s.iter().map(|&b| b as i8 as f64).collect();
    expect(
        source::open(&p, &o8).expect("open"),
        DType::I16,
        [1.0, 2.0, 3.0],
        &want,
    );
}

#[test]
fn nrrd_raw_gzip_and_space_directions() {
    let dir = tempfile::tempdir().expect("tempdir");
    let v = values();
    let p = dir.path().join("a.nrrd");
    files::nrrd(
        &p,
        "type: short\ndimension: 3\nsizes: 6 5 4\nencoding: raw\nendian: little\nspacings: 0.5 0.5 2\n",
        &le(&v),
    );
    expect(
        source::open(&p, &RawOptions::default()).expect("open"),
        DType::I16,
        [0.5, 0.5, 2.0],
        &as_f64(&v),
    );
    let g = dir.path().join("b.nrrd");
    files::nrrd(
        &g,
        "type: int16\ndimension: 3\nspace: left-posterior-superior\nsizes: 6 5 4\nspace directions: (0.7,0,0) (0,0.8,0) (0,0,1.5)\nencoding: gzip\nendian: little\n",
        &files::gzip(&le(&v)),
    );
    expect(
        source::open(&g, &RawOptions::default()).expect("open"),
        DType::I16,
        [0.7, 0.8, 1.5],
        &as_f64(&v),
    );
}

#[test]
fn nifti_plain_gzip_and_rescale() {
    let dir = tempfile::tempdir().expect("tempdir");
    let v = values();
    let p = dir.path().join("a.nii");
    files::nifti(&p, (4, 16), [6, 5, 4], [0.5, 0.6, 0.7], (0.0, 0.0), &le(&v));
    let r = source::open(&p, &RawOptions::default()).expect("open");
    assert_eq!(r.header().unit.as_deref(), Some("millimeter"));
    expect(
        r,
        DType::I16,
        [0.5f32 as f64, 0.6f32 as f64, 0.7f32 as f64],
        &as_f64(&v),
    );
    let g = dir.path().join("b.nii.gz");
    files::nifti(
        &g,
        (4, 16),
        [6, 5, 4],
        [1.0, 1.0, 1.0],
        (2.0, -100.0),
        &le(&v),
    );
    let want: Vec<f64> = v.iter().map(|&x| x as f64 * 2.0 - 100.0).collect();
    // Integer slope and intercept on i16 overflow i16's range, so the output is f32.
    expect(
        source::open(&g, &RawOptions::default()).expect("open"),
        DType::F32,
        [1.0; 3],
        &want,
    );
}

#[test]
fn npy_c_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    let v: Vec<f32> = (0..120).map(|i| i as f32 * 0.25 - 3.0).collect();
    let p = dir.path().join("a.npy");
    files::npy(
        &p,
        "<f4",
        DIMS,
        &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<_>>(),
    );
    let want: Vec<f64> = v.iter().map(|&x| x as f64).collect();
    expect(
        source::open(&p, &RawOptions::default()).expect("open"),
        DType::F32,
        [1.0; 3],
        &want,
    );
}

#[test]
fn tiff_folder_and_multipage() {
    let dir = tempfile::tempdir().expect("tempdir");
    let v: Vec<u16> = (0..120u16).map(|i| i * 500).collect();
    let pages: Vec<Vec<u16>> = v.chunks(30).map(|c| c.to_vec()).collect();
    let folder = dir.path().join("stack");
    files::tiff_folder(
        &folder,
        &pages
            .iter()
            .map(|p| ([6, 5], p.clone()))
            .collect::<Vec<_>>(),
    );
    let want: Vec<f64> = v.iter().map(|&x| x as f64).collect();
    expect(
        source::open(&folder, &RawOptions::default()).expect("open"),
        DType::U16,
        [1.0; 3],
        &want,
    );
    let multi = dir.path().join("m.tif");
    files::tiff_multipage(&multi, [6, 5], &pages);
    expect(
        source::open(&multi, &RawOptions::default()).expect("open"),
        DType::U16,
        [1.0; 3],
        &want,
    );
}

#[test]
fn dicom_series_sorted_by_position_with_rescale() {
    let dir = tempfile::tempdir().expect("tempdir");
    let v = values();
    // Files named in reverse z order: the reader must sort by position, not name.
    for (z, plane) in v.chunks(30).enumerate() {
        let path = dir.path().join(format!("img{}.dcm", 9 - z));
        files::dicom_slice(
            &path,
            "1.2.3.4",
            [6, 5],
            10.0 + 2.5 * z as f64,
            1.0,
            -1024.0,
            plane,
        );
    }
    let want: Vec<f64> = v.iter().map(|&x| x as f64 - 1024.0).collect();
    let r = source::open(dir.path(), &RawOptions::default()).expect("open");
    expect(r, DType::I16, [0.5, 0.75, 2.5], &want);
}

#[test]
fn ome_zarr_input() {
    let dir = tempfile::tempdir().expect("tempdir");
    let v = values();
    let raw = dir.path().join("a.raw");
    std::fs::write(&raw, le(&v)).expect("write");
    let opts = RawOptions {
        dims: Some(DIMS),
        dtype: source::StoredType::parse("i16"),
        spacing: Some([0.5, 1.0, 2.0]),
        ..Default::default()
    };
    let out = dir.path().join("a.zarr");
    let co = gigavox_store::ConvertOptions {
        brick_size: 4,
        ..Default::default()
    };
    gigavox_store::convert(
        source::open(&raw, &opts).expect("open"),
        &out,
        &co,
        &gigavox_store::NoProgress,
    )
    .expect("convert");
    let r = source::open(&out, &RawOptions::default()).expect("open zarr");
    expect(r, DType::I16, [0.5, 1.0, 2.0], &as_f64(&v));
    assert!(matches!(Samples::I16(vec![1]).dtype(), DType::I16));
}
