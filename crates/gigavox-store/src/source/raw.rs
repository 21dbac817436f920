//! Headerless raw files: the user states dims, sample type, byte order and spacing. Plain, `.gz` and
//! `.zst` files are streamed.

use std::path::Path;

use super::decode::Decoder;
use super::stream::{self, Compression};
use super::{Header, RawOptions, SlabReader};
use crate::error::{Error, Result};

pub fn open(path: &Path, options: &RawOptions) -> Result<Box<dyn SlabReader>> {
    let (Some(dims), Some(stored)) = (options.dims, options.dtype) else {
        return Err(Error::RawLayoutMissing {
            path: path.to_path_buf(),
            needs_dims: options.dims.is_none(),
            needs_dtype: options.dtype.is_none(),
        });
    };
    let decoder = Decoder::new(path, stored, options.endian, None, None)?;
    let header = Header {
        dims,
        dtype: decoder.output,
        spacing: options.spacing.unwrap_or([1.0; 3]),
        unit: None,
        origin: [0.0; 3],
    };
    header.validate(path)?;
    stream::open(path, header, decoder, Compression::from_name(path), 0, 0)
}
