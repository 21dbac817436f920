//! DICOM series folders: one single-frame grayscale image per file, native (uncompressed) pixel data in
//! the implicit/explicit little-endian or explicit big-endian transfer syntaxes, read with dicom-object.
//!
//! Slices are ordered by ImagePositionPatient projected on the slice normal (the cross product of the two
//! ImageOrientationPatient direction cosines). Spacing: x and y from PixelSpacing (row spacing is y), z
//! from the distance between consecutive slice positions, which must be even: an uneven gap means a
//! missing slice and is an error, as are files from more than one SeriesInstanceUID. RescaleSlope and
//! RescaleIntercept apply (see [`super::decode`] for the output type).

use std::path::{Path, PathBuf};

use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, OpenFileOptions, Tag};

use super::decode::{Decoder, Endian, Rescale, StoredType};
use super::{Header, SlabReader};
use crate::error::{Error, Result};
use crate::samples::Samples;

/// Relative tolerance on slice gaps before one counts as missing slices.
const GAP_TOLERANCE: f64 = 0.01;

pub struct DicomReader {
    header: Header,
    decoder: Decoder,
    /// Files in z order.
    files: Vec<PathBuf>,
    next: usize,
}

impl std::fmt::Debug for DicomReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DicomReader")
            .field("header", &self.header)
            .field("slices", &self.files.len())
            .finish_non_exhaustive()
    }
}

/// What one file's header says.
struct Slice {
    path: PathBuf,
    series: String,
    position: f64,
    size: [usize; 2],
    pixel_spacing: [f64; 2],
    stored: StoredType,
    endian: Endian,
    bits_stored: u32,
    rescale: (f64, f64),
}

fn text(obj: &DefaultDicomObject, tag: Tag) -> Option<String> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_str().ok())
        .map(|s| s.trim().to_owned())
}

fn floats(obj: &DefaultDicomObject, tag: Tag) -> Option<Vec<f64>> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_multi_float64().ok())
}

fn int(obj: &DefaultDicomObject, tag: Tag) -> Option<i64> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_int::<i64>().ok())
}

fn read_slice(path: &Path) -> Result<Slice> {
    let obj = OpenFileOptions::new()
        .read_until(tags::PIXEL_DATA)
        .open_file(path)
        .map_err(|e| Error::bad(path, format!("not a readable DICOM file: {e}")))?;
    let need_int = |tag: Tag, name: &str| {
        int(&obj, tag).ok_or_else(|| Error::bad(path, format!("lacks {name}")))
    };
    let rows = need_int(tags::ROWS, "Rows")? as usize;
    let cols = need_int(tags::COLUMNS, "Columns")? as usize;
    let samples = int(&obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    if samples != 1 {
        return Err(Error::unsupported(
            path,
            format!("{samples} samples per pixel; gigavox reads grayscale"),
        ));
    }
    if int(&obj, tags::NUMBER_OF_FRAMES).unwrap_or(1) > 1 {
        return Err(Error::unsupported(path, "multi-frame images"));
    }
    let bits = need_int(tags::BITS_ALLOCATED, "BitsAllocated")?;
    let signed = int(&obj, tags::PIXEL_REPRESENTATION).unwrap_or(0) == 1;
    let stored = match (bits, signed) {
        (8, false) => StoredType::U8,
        (8, true) => StoredType::I8,
        (16, false) => StoredType::U16,
        (16, true) => StoredType::I16,
        _ => return Err(Error::unsupported(path, format!("BitsAllocated {bits}"))),
    };
    let bits_stored = int(&obj, tags::BITS_STORED).unwrap_or(bits) as u32;
    let ts = obj
        .meta()
        .transfer_syntax()
        .trim_end_matches('\0')
        .to_owned();
    let endian = match ts.as_str() {
        "1.2.840.10008.1.2" | "1.2.840.10008.1.2.1" => Endian::Little,
        "1.2.840.10008.1.2.2" => Endian::Big,
        other => {
            return Err(Error::unsupported(
                path,
                format!(
                    "transfer syntax {other} (compressed pixel data); gigavox reads native pixel data"
                ),
            ));
        }
    };
    let series = text(&obj, tags::SERIES_INSTANCE_UID)
        .ok_or_else(|| Error::bad(path, "lacks SeriesInstanceUID"))?;
    let pos = floats(&obj, tags::IMAGE_POSITION_PATIENT)
        .filter(|v| v.len() == 3)
        .ok_or_else(|| Error::bad(path, "lacks ImagePositionPatient"))?;
    let orient = floats(&obj, tags::IMAGE_ORIENTATION_PATIENT)
        .filter(|v| v.len() == 6)
        .unwrap_or_else(|| vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let normal = [
        orient[1] * orient[5] - orient[2] * orient[4],
        orient[2] * orient[3] - orient[0] * orient[5],
        orient[0] * orient[4] - orient[1] * orient[3],
    ];
    let spacing = floats(&obj, tags::PIXEL_SPACING)
        .filter(|v| v.len() == 2)
        .map(|v| [v[0], v[1]])
        .unwrap_or([1.0, 1.0]);
    let slope = floats(&obj, tags::RESCALE_SLOPE)
        .and_then(|v| v.first().copied())
        .unwrap_or(1.0);
    let intercept = floats(&obj, tags::RESCALE_INTERCEPT)
        .and_then(|v| v.first().copied())
        .unwrap_or(0.0);
    Ok(Slice {
        path: path.to_owned(),
        series,
        position: (0..3).map(|i| pos[i] * normal[i]).sum(),
        size: [cols, rows],
        pixel_spacing: spacing,
        stored,
        endian,
        bits_stored,
        rescale: (slope, intercept),
    })
}

impl DicomReader {
    pub fn open(dir: &Path) -> Result<Self> {
        let entries = std::fs::read_dir(dir).map_err(|e| Error::open(dir, e))?;
        let mut paths: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.is_file()
                    && !p.file_name().is_some_and(|n| {
                        let n = n.to_string_lossy();
                        n.starts_with('.') || n.eq_ignore_ascii_case("DICOMDIR")
                    })
            })
            .collect();
        paths.sort();
        if paths.is_empty() {
            return Err(Error::bad(
                dir,
                "folder holds no files (expected DICOM, TIFF or OME-Zarr)",
            ));
        }
        let mut slices = paths
            .iter()
            .map(|p| read_slice(p))
            .collect::<Result<Vec<_>>>()?;
        let first = &slices[0];
        for s in &slices[1..] {
            if s.series != first.series {
                return Err(Error::bad(
                    dir,
                    format!(
                        "mixed series: {} is SeriesInstanceUID {} but {} is {}",
                        first.path.display(),
                        first.series,
                        s.path.display(),
                        s.series
                    ),
                ));
            }
            let same = s.size == first.size
                && s.stored == first.stored
                && s.endian == first.endian
                && s.rescale == first.rescale
                && s.pixel_spacing == first.pixel_spacing;
            if !same {
                return Err(Error::bad(
                    &s.path,
                    format!(
                        "differs from {} in size, pixel type, spacing or rescale",
                        first.path.display()
                    ),
                ));
            }
        }
        slices.sort_by(|a, b| a.position.total_cmp(&b.position));
        let dz = if slices.len() > 1 {
            let gaps: Vec<f64> = slices
                .windows(2)
                .map(|w| w[1].position - w[0].position)
                .collect();
            let smallest = gaps.iter().cloned().fold(f64::INFINITY, f64::min);
            if smallest <= 1e-6 {
                let i = gaps.iter().position(|&g| g <= 1e-6).unwrap_or(0);
                return Err(Error::bad(
                    dir,
                    format!(
                        "{} and {} are at the same slice position {}",
                        slices[i].path.display(),
                        slices[i + 1].path.display(),
                        slices[i].position
                    ),
                ));
            }
            if let Some(i) = gaps
                .iter()
                .position(|&g| (g - smallest).abs() > GAP_TOLERANCE * smallest)
            {
                return Err(Error::bad(
                    dir,
                    format!(
                        "missing slice: gap of {:.4} between {} and {} (positions {:.4}, {:.4}), but slices are {:.4} apart elsewhere",
                        gaps[i],
                        slices[i].path.display(),
                        slices[i + 1].path.display(),
                        slices[i].position,
                        slices[i + 1].position,
                        smallest
                    ),
                ));
            }
            gaps.iter().sum::<f64>() / gaps.len() as f64
        } else {
            1.0
        };
        let first = &slices[0];
        let signed = matches!(first.stored, StoredType::I8 | StoredType::I16);
        let b = first.bits_stored.clamp(1, 16) as i32;
        let range = if signed {
            [-(2f64.powi(b - 1)), 2f64.powi(b - 1) - 1.0]
        } else {
            [0.0, 2f64.powi(b) - 1.0]
        };
        let rescale = Rescale::new(first.rescale.0, first.rescale.1);
        let decoder = Decoder::new(
            &first.path,
            first.stored,
            first.endian,
            rescale,
            Some(range),
        )?;
        let header = Header {
            dims: [first.size[0], first.size[1], slices.len()],
            dtype: decoder.output,
            spacing: [first.pixel_spacing[1], first.pixel_spacing[0], dz],
            unit: Some("millimeter".to_owned()),
            origin: [0.0; 3],
        };
        header.validate(dir)?;
        Ok(Self {
            header,
            decoder,
            files: slices.into_iter().map(|s| s.path).collect(),
            next: 0,
        })
    }
}

impl SlabReader for DicomReader {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_planes(&mut self, planes: usize) -> Result<Samples> {
        let plane_bytes = self.header.plane_len() * self.decoder.stored.size_bytes();
        let mut bytes = Vec::with_capacity(planes * plane_bytes);
        for _ in 0..planes {
            let path = &self.files[self.next];
            let obj = dicom_object::open_file(path)
                .map_err(|e| Error::bad(path, format!("not a readable DICOM file: {e}")))?;
            let pixels = obj
                .element(tags::PIXEL_DATA)
                .map_err(|_| Error::bad(path, "lacks PixelData"))?
                .to_bytes()
                .map_err(|e| Error::bad(path, format!("PixelData: {e}")))?;
            if pixels.len() < plane_bytes {
                return Err(Error::bad(
                    path,
                    format!(
                        "PixelData holds {} bytes, the image needs {plane_bytes}",
                        pixels.len()
                    ),
                ));
            }
            bytes.extend_from_slice(&pixels[..plane_bytes]);
            self.next += 1;
        }
        Ok(self.decoder.decode(&bytes))
    }
}
