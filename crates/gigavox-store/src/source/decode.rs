//! Stored element types, byte order and the lossless mapping of stored samples onto gigavox's types.
//!
//! Mapping (the output type is chosen from the stored type alone, never from the data, so a file's
//! output type is known before reading it): u8, u16, i16, f32 stay; i8 widens to i16 (lossless). Other
//! stored types (32/64-bit integers, f64) have no lossless gigavox type and are rejected. A linear rescale
//! `v·slope + intercept` (NIfTI `scl_slope/scl_inter`, DICOM RescaleSlope/Intercept) keeps an integer type
//! when slope and intercept are integers and the rescaled range of the stored type fits it (trying i16,
//! then u16), and produces f32 otherwise.

use std::path::Path;

use gigavox::mip::DType;

use crate::error::{Error, Result};
use crate::samples::Samples;

/// Byte order of multi-byte samples in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Endian {
    #[default]
    Little,
    Big,
}

impl Endian {
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "little" | "le" => Some(Endian::Little),
            "big" | "be" => Some(Endian::Big),
            _ => None,
        }
    }
}

/// Element types as files store them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoredType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl StoredType {
    pub fn size_bytes(self) -> usize {
        match self {
            StoredType::I8 | StoredType::U8 => 1,
            StoredType::I16 | StoredType::U16 => 2,
            StoredType::I32 | StoredType::U32 | StoredType::F32 => 4,
            StoredType::I64 | StoredType::U64 | StoredType::F64 => 8,
        }
    }

    /// Parses the common spellings: `u8`, `uint8`, `uchar`, `int16`, `short`, `float`, `float32`…
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s.trim().to_ascii_lowercase().as_str() {
            "i8" | "int8" | "int8_t" | "signed char" | "char" => StoredType::I8,
            "u8" | "uint8" | "uint8_t" | "uchar" | "unsigned char" => StoredType::U8,
            "i16" | "int16" | "int16_t" | "short" | "short int" | "signed short" => StoredType::I16,
            "u16" | "uint16" | "uint16_t" | "ushort" | "unsigned short" | "unsigned short int" => {
                StoredType::U16
            }
            "i32" | "int32" | "int32_t" | "int" | "signed int" => StoredType::I32,
            "u32" | "uint32" | "uint32_t" | "uint" | "unsigned int" => StoredType::U32,
            "i64" | "int64" | "int64_t" | "longlong" | "long long" => StoredType::I64,
            "u64" | "uint64" | "uint64_t" | "ulonglong" | "unsigned long long" => StoredType::U64,
            "f32" | "float32" | "float" => StoredType::F32,
            "f64" | "float64" | "double" => StoredType::F64,
            _ => return None,
        })
    }

    fn range(self) -> [f64; 2] {
        match self {
            StoredType::I8 => [-128.0, 127.0],
            StoredType::U8 => [0.0, 255.0],
            StoredType::I16 => [-32768.0, 32767.0],
            StoredType::U16 => [0.0, 65535.0],
            StoredType::I32 => [i32::MIN as f64, i32::MAX as f64],
            StoredType::U32 => [0.0, u32::MAX as f64],
            StoredType::I64 => [i64::MIN as f64, i64::MAX as f64],
            StoredType::U64 => [0.0, u64::MAX as f64],
            StoredType::F32 | StoredType::F64 => [f64::NEG_INFINITY, f64::INFINITY],
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, StoredType::F32 | StoredType::F64)
    }
}

/// A linear map applied to stored values: `value·slope + intercept`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rescale {
    pub slope: f64,
    pub intercept: f64,
}

impl Rescale {
    /// `None` for the identity (and for a zero slope, which NIfTI defines as "no scaling").
    pub fn new(slope: f64, intercept: f64) -> Option<Self> {
        let identity = slope == 0.0 || !slope.is_finite() || (slope == 1.0 && intercept == 0.0);
        (!identity && intercept.is_finite()).then_some(Self { slope, intercept })
    }
}

/// Turns stored bytes into [`Samples`] of the output type. Invariant: `output` is what
/// [`Decoder::new`] chose for `stored` and `rescale`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoder {
    pub stored: StoredType,
    pub endian: Endian,
    pub rescale: Option<Rescale>,
    /// The gigavox type the samples come out as.
    pub output: DType,
}

impl Decoder {
    /// Chooses the output type (module docs); `stored_range` narrows the stored type's range when the
    /// format says (DICOM BitsStored); `path` names the input in the error.
    pub fn new(
        path: &Path,
        stored: StoredType,
        endian: Endian,
        rescale: Option<Rescale>,
        stored_range: Option<[f64; 2]>,
    ) -> Result<Self> {
        let output = match rescale {
            None => match stored {
                StoredType::U8 => DType::U8,
                StoredType::U16 => DType::U16,
                StoredType::I16 | StoredType::I8 => DType::I16,
                StoredType::F32 => DType::F32,
                other => {
                    return Err(Error::unsupported(
                        path,
                        format!(
                            "sample type {other:?} has no lossless gigavox type (u8, u16, i16, f32; i8 is widened to i16)"
                        ),
                    ));
                }
            },
            Some(r) => {
                if !(stored.is_integer() || stored == StoredType::F32) {
                    return Err(Error::unsupported(
                        path,
                        format!("sample type {stored:?} has no lossless gigavox type"),
                    ));
                }
                let [lo, hi] = stored_range.unwrap_or(stored.range());
                let (a, b) = (lo * r.slope + r.intercept, hi * r.slope + r.intercept);
                let (lo, hi) = (a.min(b), a.max(b));
                let integral = r.slope.fract() == 0.0 && r.intercept.fract() == 0.0;
                if stored.is_integer() && integral && lo >= -32768.0 && hi <= 32767.0 {
                    DType::I16
                } else if stored.is_integer() && integral && lo >= 0.0 && hi <= 65535.0 {
                    DType::U16
                } else {
                    DType::F32
                }
            }
        };
        Ok(Self {
            stored,
            endian,
            rescale,
            output,
        })
    }

    /// Decodes `bytes` (a whole number of stored samples).
    pub fn decode(&self, bytes: &[u8]) -> Samples {
        let size = self.stored.size_bytes();
        debug_assert_eq!(bytes.len() % size, 0);
        let values = bytes.chunks_exact(size).map(|b| self.value(b));
        match self.output {
            DType::U8 => Samples::U8(values.map(|v| v as u8).collect()),
            DType::U16 => Samples::U16(values.map(|v| v as u16).collect()),
            DType::I16 => Samples::I16(values.map(|v| v as i16).collect()),
            DType::F32 => Samples::F32(values.map(|v| v as f32).collect()),
        }
    }

    /// One stored sample as f64 (exact for every accepted type), rescaled.
    #[inline]
    fn value(&self, b: &[u8]) -> f64 {
        let mut buf = [0u8; 8];
        let n = b.len();
        buf[..n].copy_from_slice(b);
        if self.endian == Endian::Big {
            buf[..n].reverse();
        }
        let v = match self.stored {
            StoredType::I8 => buf[0] as i8 as f64,
            StoredType::U8 => buf[0] as f64,
            StoredType::I16 => i16::from_le_bytes([buf[0], buf[1]]) as f64,
            StoredType::U16 => u16::from_le_bytes([buf[0], buf[1]]) as f64,
            StoredType::I32 => i32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
            StoredType::U32 => u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
            StoredType::I64 => i64::from_le_bytes(buf) as f64,
            StoredType::U64 => u64::from_le_bytes(buf) as f64,
            StoredType::F32 => f32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as f64,
            StoredType::F64 => f64::from_le_bytes(buf),
        };
        match self.rescale {
            Some(r) => v * r.slope + r.intercept,
            None => v,
        }
    }
}
