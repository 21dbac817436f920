//! Node value arrays as OpenVDB writes them (`io::writeCompressedValues`), for internal nodes' tile
//! values and leaf buffers alike:
//!
//! ```text
//! u8   mask-compression code (0..=6, below)
//! 0–2  inactive values, each the grid's full value type (also when saved as half)
//! mask selection mask (one bit per value) choosing between the two inactive values
//! data the values: all of them, or with COMPRESS_ACTIVE_MASK only the active ones (the value mask's
//!      on bits, in order); 16-bit floats when saved as half; raw, or (zip, blosc) an i64 byte count
//!      (≤ 0: |count| raw bytes follow) and a zlib stream or a blosc frame; when saved as half and
//!      no value is stored, nothing at all
//! ```
//!
//! Inactive values are restored as OpenVDB restores them (the background, its negation, or the stored
//! inactive values the selection mask picks), so a decoded node equals what OpenVDB's `getValue`
//! returns. Every size is checked against the file before anything is allocated.

use std::io::Read;

use super::blosc;
use super::input::Input;
use super::topology::Mask;
use crate::error::Result;

pub const COMPRESS_ZIP: u32 = 0x1;
pub const COMPRESS_ACTIVE_MASK: u32 = 0x2;
pub const COMPRESS_BLOSC: u32 = 0x4;
const KNOWN_COMPRESSION: u32 = COMPRESS_ZIP | COMPRESS_ACTIVE_MASK | COMPRESS_BLOSC;

// io::compression.h's mask-compression codes.
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;
// 1, NO_MASK_AND_MINUS_BG: every inactive value is −background (the default below).
const NO_MASK_AND_ONE_INACTIVE_VAL: u8 = 2;
const MASK_AND_NO_INACTIVE_VALS: u8 = 3;
const MASK_AND_ONE_INACTIVE_VAL: u8 = 4;
const MASK_AND_TWO_INACTIVE_VALS: u8 = 5;
const NO_MASK_AND_ALL_VALS: u8 = 6;

/// The scalar value types read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueKind {
    Float,
    Double,
}

impl ValueKind {
    pub fn size(self) -> u64 {
        match self {
            ValueKind::Float => 4,
            ValueKind::Double => 8,
        }
    }

    /// A value of this type from its little-endian bytes (`bytes.len() == size()`), narrowed to f32.
    pub fn decode(self, bytes: &[u8]) -> f32 {
        match self {
            ValueKind::Float => f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]),
            ValueKind::Double => {
                let mut a = [0u8; 8];
                a.copy_from_slice(&bytes[..8]);
                f64::from_le_bytes(a) as f32
            }
        }
    }
}

/// How one grid's values are stored.
#[derive(Debug, Clone, Copy)]
pub struct Codec {
    pub compression: u32,
    pub kind: ValueKind,
    pub half: bool,
    /// The root's background, as stored.
    pub background: f32,
}

impl Codec {
    pub fn new(input: &Input, compression: u32, kind: ValueKind, half: bool) -> Result<Self> {
        if compression & !KNOWN_COMPRESSION != 0 {
            return Err(input.unsupported(format!(
                "OpenVDB compression flags {compression:#x} (none, zip, blosc and active-mask \
                 are read)"
            )));
        }
        Ok(Self {
            compression,
            kind,
            half,
            background: 0.0,
        })
    }

    pub fn value(&self, input: &mut Input, what: &str) -> Result<f32> {
        let mut b = [0u8; 8];
        let n = self.kind.size() as usize;
        input.fill(&mut b[..n], what)?;
        Ok(self.kind.decode(&b[..n]))
    }

    /// Reads `count` values whose activity `value_mask` gives into `out` (`out.len() == count`), or
    /// with `out = None` only steps over them.
    pub fn read(
        &self,
        input: &mut Input,
        count: usize,
        value_mask: &Mask,
        out: Option<&mut [f32]>,
        what: &str,
    ) -> Result<()> {
        let code = input.u8(what)?;
        if code > NO_MASK_AND_ALL_VALS {
            return Err(input.bad(format!("{what}: unknown mask-compression code {code}")));
        }
        let bg = self.background;
        let mut inactive = [
            if code == NO_MASK_OR_INACTIVE_VALS {
                bg
            } else {
                -bg
            },
            bg,
        ];
        if matches!(
            code,
            NO_MASK_AND_ONE_INACTIVE_VAL | MASK_AND_ONE_INACTIVE_VAL | MASK_AND_TWO_INACTIVE_VALS
        ) {
            inactive[0] = self.value(input, what)?;
            if code == MASK_AND_TWO_INACTIVE_VALS {
                inactive[1] = self.value(input, what)?;
            }
        }
        let selection = if matches!(
            code,
            MASK_AND_NO_INACTIVE_VALS | MASK_AND_ONE_INACTIVE_VAL | MASK_AND_TWO_INACTIVE_VALS
        ) {
            Some(Mask::read(input, count, what)?)
        } else {
            None
        };
        let masked = self.compression & COMPRESS_ACTIVE_MASK != 0 && code != NO_MASK_AND_ALL_VALS;
        let stored = if masked { value_mask.count_on() } else { count };
        let elem = if self.half { 2 } else { self.kind.size() };
        let bytes = (stored as u64)
            .checked_mul(elem)
            .ok_or_else(|| input.bad(format!("{what}: value count overflows")))?;
        // OpenVDB's half writer writes nothing at all (not even a size) for zero values.
        let data = if self.half && stored == 0 {
            Vec::new()
        } else {
            self.payload(input, bytes, out.is_some(), what)?
        };
        let Some(out) = out else { return Ok(()) };
        let value = |i: usize| -> f32 {
            let e = elem as usize;
            let b = &data[i * e..(i + 1) * e];
            if self.half {
                half::f16::from_bits(u16::from_le_bytes([b[0], b[1]])).to_f32()
            } else {
                self.kind.decode(b)
            }
        };
        if stored == count {
            for (i, o) in out.iter_mut().enumerate() {
                *o = value(i);
            }
        } else {
            let mut next = 0;
            for (i, o) in out.iter_mut().enumerate() {
                if value_mask.is_on(i) {
                    *o = value(next);
                    next += 1;
                } else {
                    let pick = selection.as_ref().is_some_and(|s| s.is_on(i));
                    *o = inactive[usize::from(pick)];
                }
            }
        }
        Ok(())
    }

    /// The `bytes` bytes of stored values, decompressed; empty when `keep` is false (only stepped over).
    fn payload(&self, input: &mut Input, bytes: u64, keep: bool, what: &str) -> Result<Vec<u8>> {
        let compressed = self.compression & (COMPRESS_BLOSC | COMPRESS_ZIP) != 0;
        if !compressed {
            if !keep {
                input.skip(bytes, what)?;
                return Ok(Vec::new());
            }
            return input.bytes(bytes, what);
        }
        let n = input.i64(what)?;
        if n <= 0 {
            let raw = n.unsigned_abs();
            if raw != bytes {
                return Err(input.bad(format!(
                    "{what}: {raw} stored bytes where {bytes} are expected"
                )));
            }
            if !keep {
                input.skip(raw, what)?;
                return Ok(Vec::new());
            }
            return input.bytes(raw, what);
        }
        let n = n as u64;
        if !keep {
            input.skip(n, what)?;
            return Ok(Vec::new());
        }
        let packed = input.bytes(n, what)?;
        // The decompressed length is `bytes`, which the node's size bounds; check it fits memory.
        let expected = usize::try_from(bytes).map_err(|_| input.bad("values too large"))?;
        let out = if self.compression & COMPRESS_BLOSC != 0 {
            blosc::decode(&packed, expected)
        } else {
            unzip(&packed, expected)
        };
        out.map_err(|e| input.bad(format!("{what}: corrupt compressed values: {e}")))
    }
}

fn unzip(packed: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(expected);
    flate2::read::ZlibDecoder::new(packed)
        .take(expected as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("zlib: {e}"))?;
    if out.len() != expected {
        return Err(format!(
            "zlib stream holds {} bytes, expected {expected}",
            out.len()
        ));
    }
    Ok(out)
}
