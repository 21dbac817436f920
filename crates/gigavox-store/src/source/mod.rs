//! Readers of volume formats. Each yields a [`Header`] (dims, dtype, spacing) and a [`SlabReader`] that
//! hands out the volume in z order, a slab of whole xy planes at a time, so that no reader ever holds the
//! whole volume.
//!
//! Formats: raw (plain, `.gz`, `.zst`), NRRD, NIfTI-1, DICOM series folders, TIFF stacks, `.npy`,
//! OpenVDB (`.vdb`, one scalar grid: [`vdb`]) and OME-Zarr. [`open`] picks the reader from the input's name and contents. [`procedural::ProducerReader`]
//! reads any producer's finest level instead (procedural scenes).

pub mod decode;
pub mod dense;
pub mod dicom;
pub mod nifti;
pub mod npy;
pub mod nrrd;
pub mod procedural;
pub mod raw;
pub mod stream;
pub mod tiff;
pub mod vdb;
pub mod zarr;

use std::path::Path;

use gigavox::mip::DType;

use crate::error::{Error, Result};
use crate::samples::Samples;
pub use decode::{Endian, StoredType};

/// What a reader knows about its volume before reading any voxel.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Voxels per axis, (x, y, z); every entry ≥ 1.
    pub dims: [usize; 3],
    /// The type of the samples the reader yields (after any lossless widening or rescaling).
    pub dtype: DType,
    /// World size of a voxel per axis, (x, y, z); every entry finite and > 0.
    pub spacing: [f64; 3],
    /// The unit of `spacing` as an OME-Zarr axis unit name ("millimeter"…), when the format says.
    pub unit: Option<String>,
    /// World position of the volume's low corner, (x, y, z): voxel i's centre is at
    /// `origin + (i + ½)·spacing`. Zero for formats that do not place their volume (every one but
    /// OpenVDB and OME-Zarr); finite.
    pub origin: [f64; 3],
}

impl Header {
    pub fn plane_len(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    /// Checks the invariants stated on the fields, naming `path` in the error.
    pub fn validate(&self, path: &Path) -> Result<()> {
        if self.dims.contains(&0) {
            return Err(Error::bad(
                path,
                format!("dims {:?} contain a zero", self.dims),
            ));
        }
        if self.origin.iter().any(|o| !o.is_finite()) {
            return Err(Error::bad(
                path,
                format!("origin {:?} must be finite", self.origin),
            ));
        }
        if self.spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(Error::bad(
                path,
                format!("spacing {:?} must be finite and positive", self.spacing),
            ));
        }
        Ok(())
    }
}

/// A volume read in z order, one slab of whole planes at a time.
pub trait SlabReader: Send {
    fn header(&self) -> &Header;

    /// Reads the next `planes` planes (the first call starts at z = 0), `planes·X·Y` samples of
    /// `header().dtype`, x fastest. The caller never asks beyond the last plane. After the last plane a
    /// reader checks that its input holds nothing more, so a file longer than its dims is an error.
    fn read_planes(&mut self, planes: usize) -> Result<Samples>;
}

/// How to read a headerless raw file; ignored by formats that carry their own header, except `spacing`,
/// which overrides the header's when given.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawOptions {
    pub dims: Option<[usize; 3]>,
    pub dtype: Option<StoredType>,
    pub endian: Endian,
    pub spacing: Option<[f64; 3]>,
}

/// Opens `input` with the reader its name and contents call for: a folder holding `zarr.json` is
/// OME-Zarr, a folder of `.tif` files a TIFF stack, any other folder a DICOM series; files go by extension
/// (`.nrrd`/`.nhdr`, `.nii`/`.nii.gz`, `.npy`, `.tif`/`.tiff`, `.vdb`); anything else is raw and needs
/// `raw.dims` and `raw.dtype`. An OpenVDB file yields its default grid ([`open_grid`] picks another).
pub fn open(input: &Path, raw: &RawOptions) -> Result<Box<dyn SlabReader>> {
    open_grid(input, raw, None)
}

/// [`open`], with `grid` naming the grid of an OpenVDB file (default: `density`, else the first
/// scalar grid). Giving a grid for any other format is an error, so a mistaken `--grid` is not
/// silently ignored.
pub fn open_grid(
    input: &Path,
    raw: &RawOptions,
    grid: Option<&str>,
) -> Result<Box<dyn SlabReader>> {
    if let Some(location) = input.to_str() {
        crate::producer::location::check_scheme(location)?;
    }
    let meta = std::fs::metadata(input).map_err(|e| Error::open(input, e))?;
    if grid.is_some() && (meta.is_dir() || !is_vdb(input)) {
        return Err(Error::BadOptions(format!(
            "{}: a grid is chosen only in an OpenVDB (.vdb) file",
            input.display()
        )));
    }
    let mut reader: Box<dyn SlabReader> = if meta.is_dir() {
        if input.join("zarr.json").is_file() {
            Box::new(zarr::ZarrReader::open(input)?)
        } else if tiff::folder_has_tiffs(input)? {
            Box::new(tiff::TiffReader::open_folder(input)?)
        } else {
            Box::new(dicom::DicomReader::open(input)?)
        }
    } else {
        let name = input
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
            nrrd::open(input)?
        } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
            nifti::open(input)?
        } else if name.ends_with(".npy") {
            npy::open(input)?
        } else if name.ends_with(".tif") || name.ends_with(".tiff") {
            Box::new(tiff::TiffReader::open_multipage(input)?)
        } else if is_vdb(input) {
            Box::new(vdb::open(input, grid, vdb::Values::ForRendering)?)
        } else {
            raw::open(input, raw)?
        }
    };
    if let Some(spacing) = raw.spacing {
        reader = Box::new(WithSpacing::new(reader, spacing));
    }
    reader.header().validate(input)?;
    Ok(reader)
}

/// Whether `path` names an OpenVDB file (by its `.vdb` extension).
pub fn is_vdb(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("vdb"))
}

/// A reader whose spacing the user overrode.
struct WithSpacing {
    inner: Box<dyn SlabReader>,
    header: Header,
}

impl WithSpacing {
    fn new(inner: Box<dyn SlabReader>, spacing: [f64; 3]) -> Self {
        let header = Header {
            spacing,
            ..inner.header().clone()
        };
        Self { inner, header }
    }
}

impl SlabReader for WithSpacing {
    fn header(&self) -> &Header {
        &self.header
    }
    fn read_planes(&mut self, planes: usize) -> Result<Samples> {
        self.inner.read_planes(planes)
    }
}
