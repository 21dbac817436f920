//! NIfTI-1 single files (`.nii`, `.nii.gz`): 3-D (or 4-D with one volume), spacing from `pixdim`, values
//! rescaled by `scl_slope`/`scl_inter` when set (see [`super::decode`] for the output type).

use std::fs::File;
use std::io::Read;
use std::path::Path;

use super::decode::{Decoder, Endian, Rescale, StoredType};
use super::stream::{self, Compression};
use super::{Header, SlabReader};
use crate::error::{Error, Result};

const HEADER_BYTES: usize = 348;

pub fn open(path: &Path) -> Result<Box<dyn SlabReader>> {
    let compression = Compression::from_name(path);
    let file = File::open(path).map_err(|e| Error::open(path, e))?;
    let mut h = [0u8; HEADER_BYTES];
    let read = match compression {
        Compression::Gzip => flate2::read::MultiGzDecoder::new(file).read_exact(&mut h),
        _ => {
            let mut f = file;
            f.read_exact(&mut h)
        }
    };
    read.map_err(|e| {
        Error::bad(
            path,
            format!("too short or corrupt for a NIfTI-1 header: {e}"),
        )
    })?;
    let endian = match (
        i32::from_le_bytes([h[0], h[1], h[2], h[3]]),
        i32::from_be_bytes([h[0], h[1], h[2], h[3]]),
    ) {
        (348, _) => Endian::Little,
        (_, 348) => Endian::Big,
        (v, _) => {
            return Err(Error::bad(
                path,
                format!("sizeof_hdr is {v}, not 348: not a NIfTI-1 file"),
            ));
        }
    };
    let i16_at = |o: usize| match endian {
        Endian::Little => i16::from_le_bytes([h[o], h[o + 1]]),
        Endian::Big => i16::from_be_bytes([h[o], h[o + 1]]),
    };
    let f32_at = |o: usize| {
        let b = [h[o], h[o + 1], h[o + 2], h[o + 3]];
        match endian {
            Endian::Little => f32::from_le_bytes(b),
            Endian::Big => f32::from_be_bytes(b),
        }
    };
    let magic = &h[344..348];
    if magic != b"n+1\0" {
        return Err(Error::unsupported(
            path,
            format!("NIfTI magic {magic:?}: only single-file NIfTI-1 (\"n+1\") is read"),
        ));
    }
    let dim: Vec<i16> = (0..8).map(|i| i16_at(40 + 2 * i)).collect();
    let ndim = dim[0];
    let extra_volumes = (4..=ndim.clamp(0, 7) as usize).any(|i| dim[i] > 1);
    if !(3..=7).contains(&ndim) || extra_volumes {
        return Err(Error::unsupported(
            path,
            format!("dim {dim:?}: gigavox reads one 3-D volume"),
        ));
    }
    if dim[1..4].iter().any(|&d| d < 1) {
        return Err(Error::bad(
            path,
            format!("dims {:?} must be positive", &dim[1..4]),
        ));
    }
    let dims = [dim[1] as usize, dim[2] as usize, dim[3] as usize];
    let datatype = i16_at(70);
    let stored = match datatype {
        2 => StoredType::U8,
        4 => StoredType::I16,
        8 => StoredType::I32,
        16 => StoredType::F32,
        64 => StoredType::F64,
        256 => StoredType::I8,
        512 => StoredType::U16,
        768 => StoredType::U32,
        1024 => StoredType::I64,
        1280 => StoredType::U64,
        other => {
            return Err(Error::unsupported(
                path,
                format!("NIfTI datatype code {other}"),
            ));
        }
    };
    let pixdim = [f32_at(80), f32_at(84), f32_at(88)].map(|v| v.abs() as f64);
    let spacing = pixdim.map(|v| if v > 0.0 && v.is_finite() { v } else { 1.0 });
    let vox_offset = f32_at(108);
    if vox_offset.is_nan() || vox_offset < HEADER_BYTES as f32 || vox_offset.fract() != 0.0 {
        return Err(Error::bad(
            path,
            format!("vox_offset {vox_offset} is not a whole offset ≥ 348"),
        ));
    }
    let rescale = Rescale::new(f32_at(112) as f64, f32_at(116) as f64);
    let unit = match h[123] & 7 {
        1 => Some("meter".to_owned()),
        2 => Some("millimeter".to_owned()),
        3 => Some("micrometer".to_owned()),
        _ => None,
    };
    let decoder = Decoder::new(path, stored, endian, rescale, None)?;
    let header = Header {
        dims,
        dtype: decoder.output,
        spacing,
        unit,
        origin: [0.0; 3],
    };
    header.validate(path)?;
    stream::open(path, header, decoder, compression, 0, vox_offset as u64)
}
