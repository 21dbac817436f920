//! NumPy `.npy` files (format versions 1–3): a 3-D C-order array of shape `(z, y, x)`. The header is
//! parsed here (it is a short Python dict literal); Fortran order is rejected.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use super::decode::{Decoder, Endian, StoredType};
use super::stream::{self, Compression};
use super::{Header, SlabReader};
use crate::error::{Error, Result};

pub fn open(path: &Path) -> Result<Box<dyn SlabReader>> {
    let mut file = File::open(path).map_err(|e| Error::open(path, e))?;
    let mut pre = [0u8; 8];
    file.read_exact(&mut pre)
        .map_err(|_| Error::bad(path, "too short for a .npy file"))?;
    if &pre[..6] != b"\x93NUMPY" {
        return Err(Error::bad(
            path,
            "missing the \\x93NUMPY magic: not a .npy file",
        ));
    }
    let (len, prefix) = match pre[6] {
        1 => {
            let mut b = [0u8; 2];
            file.read_exact(&mut b)
                .map_err(|_| Error::bad(path, "truncated .npy header"))?;
            (u16::from_le_bytes(b) as usize, 10)
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            file.read_exact(&mut b)
                .map_err(|_| Error::bad(path, "truncated .npy header"))?;
            (u32::from_le_bytes(b) as usize, 12)
        }
        v => return Err(Error::unsupported(path, format!(".npy format version {v}"))),
    };
    if len > 1 << 20 {
        return Err(Error::bad(
            path,
            format!(".npy header length {len} is implausible"),
        ));
    }
    let mut text = vec![0u8; len];
    file.read_exact(&mut text)
        .map_err(|_| Error::bad(path, "truncated .npy header"))?;
    let text = String::from_utf8_lossy(&text).into_owned();
    let field = |name: &str| -> Option<String> {
        let start = text.find(&format!("'{name}'"))? + name.len() + 2;
        let rest = text[start..].trim_start().strip_prefix(':')?.trim_start();
        let end = if rest.starts_with('(') {
            rest.find(')')? + 1
        } else {
            rest.find([',', '}']).unwrap_or(rest.len())
        };
        Some(rest[..end].trim().to_owned())
    };
    let descr = field("descr").ok_or_else(|| Error::bad(path, "npy header lacks 'descr'"))?;
    let descr = descr.trim_matches(['\'', '"']);
    if field("fortran_order").as_deref() != Some("False") {
        return Err(Error::unsupported(
            path,
            "Fortran-order arrays (save with C order)",
        ));
    }
    let (endian, kind) = match descr.split_at_checked(1) {
        Some(("<", k)) | Some(("|", k)) => (Endian::Little, k),
        Some((">", k)) => (Endian::Big, k),
        _ => return Err(Error::bad(path, format!("npy descr {descr:?}"))),
    };
    let stored = match kind {
        "u1" => StoredType::U8,
        "i1" => StoredType::I8,
        "u2" => StoredType::U16,
        "i2" => StoredType::I16,
        "u4" => StoredType::U32,
        "i4" => StoredType::I32,
        "u8" => StoredType::U64,
        "i8" => StoredType::I64,
        "f4" => StoredType::F32,
        "f8" => StoredType::F64,
        other => return Err(Error::unsupported(path, format!("npy dtype {other:?}"))),
    };
    let shape = field("shape").ok_or_else(|| Error::bad(path, "npy header lacks 'shape'"))?;
    let shape: Vec<usize> = shape
        .trim_matches(['(', ')'])
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse()
                .map_err(|_| Error::bad(path, format!("npy shape entry {s:?}")))
        })
        .collect::<Result<_>>()?;
    let [z, y, x] = shape[..] else {
        return Err(Error::unsupported(
            path,
            format!("shape {shape:?}; gigavox reads 3-D (z, y, x) arrays"),
        ));
    };
    let decoder = Decoder::new(path, stored, endian, None, None)?;
    let header = Header {
        dims: [x, y, z],
        dtype: decoder.output,
        spacing: [1.0; 3],
        unit: None,
        origin: [0.0; 3],
    };
    header.validate(path)?;
    stream::open(
        path,
        header,
        decoder,
        Compression::None,
        (prefix + len) as u64,
        0,
    )
}
