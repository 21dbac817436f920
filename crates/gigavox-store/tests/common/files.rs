//! Writers of small test inputs in every format the readers accept (shared with the CLI's tests).
#![allow(dead_code)]

use std::io::Write;
use std::path::Path;

use dicom_core::{DataElement, PrimitiveValue, VR};
use dicom_dictionary_std::tags;
use dicom_object::{FileMetaTableBuilder, InMemDicomObject};

pub fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).expect("gzip");
    e.finish().expect("gzip")
}

/// A NRRD file with `header_fields` after the magic line, then `data` attached.
pub fn nrrd(path: &Path, header_fields: &str, data: &[u8]) {
    let mut f = b"NRRD0004\n".to_vec();
    f.extend(header_fields.as_bytes());
    f.extend(b"\n");
    f.extend(data);
    std::fs::write(path, f).expect("write nrrd");
}

/// A NIfTI-1 single file (little endian) with the given (datatype code, bitpix), dims, pixdim and
/// (scl_slope, scl_inter).
pub fn nifti(
    path: &Path,
    (datatype, bitpix): (i16, i16),
    dims: [i16; 3],
    pixdim: [f32; 3],
    (slope, inter): (f32, f32),
    data: &[u8],
) {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    let dim = [3i16, dims[0], dims[1], dims[2], 1, 1, 1, 1];
    for (i, d) in dim.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    let pd = [1.0f32, pixdim[0], pixdim[1], pixdim[2], 0.0, 0.0, 0.0, 0.0];
    for (i, p) in pd.iter().enumerate() {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[112..116].copy_from_slice(&slope.to_le_bytes());
    h[116..120].copy_from_slice(&inter.to_le_bytes());
    h[123] = 2; // millimetres
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend(data);
    let bytes = if path.to_string_lossy().ends_with(".gz") {
        gzip(&h)
    } else {
        h
    };
    std::fs::write(path, bytes).expect("write nifti");
}

/// A version-1 `.npy` of shape (z, y, x).
pub fn npy(path: &Path, descr: &str, dims: [usize; 3], data: &[u8]) {
    let mut dict = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}, {}, {}), }}",
        dims[2], dims[1], dims[0]
    );
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut f = b"\x93NUMPY\x01\x00".to_vec();
    f.extend((dict.len() as u16).to_le_bytes());
    f.extend(dict.as_bytes());
    f.extend(data);
    std::fs::write(path, f).expect("write npy");
}

/// One 16-bit grayscale TIFF page per slice, each `[w, h]`, in `dir/slice_<i>.tif`.
pub fn tiff_folder(dir: &Path, slices: &[([u32; 2], Vec<u16>)]) {
    std::fs::create_dir_all(dir).expect("mkdir");
    for (i, (size, data)) in slices.iter().enumerate() {
        let f = std::fs::File::create(dir.join(format!("slice_{i}.tif"))).expect("create tif");
        let mut enc = tiff::encoder::TiffEncoder::new(f).expect("tiff encoder");
        enc.write_image::<tiff::encoder::colortype::Gray16>(size[0], size[1], data)
            .expect("write tif");
    }
}

/// A multipage 16-bit TIFF.
pub fn tiff_multipage(path: &Path, size: [u32; 2], pages: &[Vec<u16>]) {
    let f = std::fs::File::create(path).expect("create tif");
    let mut enc = tiff::encoder::TiffEncoder::new(f).expect("tiff encoder");
    for p in pages {
        enc.write_image::<tiff::encoder::colortype::Gray16>(size[0], size[1], p)
            .expect("write page");
    }
}

/// One DICOM slice: signed 16-bit CT, explicit VR little endian, at z position `z` mm.
pub fn dicom_slice(
    path: &Path,
    series: &str,
    size: [u16; 2],
    z: f64,
    slope: f64,
    intercept: f64,
    pixels: &[i16],
) {
    let bytes: Vec<u8> = pixels.iter().flat_map(|v| v.to_le_bytes()).collect();
    let sop = format!(
        "1.2.826.0.1.3680043.2.1125.{}",
        (z * 1000.0).round() as i64 + 100000
    );
    let obj = InMemDicomObject::from_element_iter([
        DataElement::new(
            tags::SOP_CLASS_UID,
            VR::UI,
            PrimitiveValue::from("1.2.840.10008.5.1.4.1.1.2"),
        ),
        DataElement::new(
            tags::SOP_INSTANCE_UID,
            VR::UI,
            PrimitiveValue::from(sop.as_str()),
        ),
        DataElement::new(tags::MODALITY, VR::CS, PrimitiveValue::from("CT")),
        DataElement::new(
            tags::SERIES_INSTANCE_UID,
            VR::UI,
            PrimitiveValue::from(series),
        ),
        DataElement::new(
            tags::IMAGE_POSITION_PATIENT,
            VR::DS,
            PrimitiveValue::from(format!("-10\\-20\\{z}")),
        ),
        DataElement::new(
            tags::IMAGE_ORIENTATION_PATIENT,
            VR::DS,
            PrimitiveValue::from("1\\0\\0\\0\\1\\0"),
        ),
        DataElement::new(
            tags::PIXEL_SPACING,
            VR::DS,
            PrimitiveValue::from("0.75\\0.5"),
        ),
        DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
        DataElement::new(
            tags::PHOTOMETRIC_INTERPRETATION,
            VR::CS,
            PrimitiveValue::from("MONOCHROME2"),
        ),
        DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(size[1])),
        DataElement::new(tags::COLUMNS, VR::US, PrimitiveValue::from(size[0])),
        DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16)),
        DataElement::new(tags::BITS_STORED, VR::US, PrimitiveValue::from(12u16)),
        DataElement::new(tags::HIGH_BIT, VR::US, PrimitiveValue::from(11u16)),
        DataElement::new(
            tags::PIXEL_REPRESENTATION,
            VR::US,
            PrimitiveValue::from(1u16),
        ),
        DataElement::new(
            tags::RESCALE_SLOPE,
            VR::DS,
            PrimitiveValue::from(format!("{slope}")),
        ),
        DataElement::new(
            tags::RESCALE_INTERCEPT,
            VR::DS,
            PrimitiveValue::from(format!("{intercept}")),
        ),
        DataElement::new(tags::PIXEL_DATA, VR::OW, PrimitiveValue::from(bytes)),
    ]);
    let file = obj
        .with_meta(
            FileMetaTableBuilder::new()
                .transfer_syntax("1.2.840.10008.1.2.1")
                .media_storage_sop_class_uid("1.2.840.10008.5.1.4.1.1.2"),
        )
        .expect("dicom meta");
    file.write_to_file(path).expect("write dicom");
}
