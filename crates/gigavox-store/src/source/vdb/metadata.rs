//! OpenVDB metadata maps (file-level and per-grid): a count, then `(name, type name, size, value)`
//! entries. Values of the types gigavox uses are decoded; any other type is skipped by its size, which
//! is checked against the file before it is skipped.

use super::input::Input;
use crate::error::Result;

#[derive(Debug, Clone, PartialEq)]
pub enum MetaValue {
    Str(String),
    Bool(bool),
    I32(i32),
    I64(i64),
    F32(f32),
    F64(f64),
    Vec3i([i32; 3]),
    Vec3d([f64; 3]),
    /// A type gigavox does not decode, by its type name.
    Other(String),
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetaMap(pub Vec<(String, MetaValue)>);

impl MetaMap {
    pub fn get(&self, name: &str) -> Option<&MetaValue> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }

    pub fn string(&self, name: &str) -> Option<&str> {
        match self.get(name) {
            Some(MetaValue::Str(s)) => Some(s),
            _ => None,
        }
    }
}

/// Smallest entry: an empty name, an empty type name and a zero size.
const MIN_ENTRY_BYTES: u64 = 12;

pub fn read(input: &mut Input, what: &str) -> Result<MetaMap> {
    let count = input.i32(what)?;
    let count = u64::try_from(count)
        .map_err(|_| input.bad(format!("{what}: negative entry count {count}")))?;
    if count.saturating_mul(MIN_ENTRY_BYTES) > input.remaining() {
        return Err(input.bad(format!(
            "truncated or corrupt OpenVDB file: {what} claims {count} entries, more than the \
             {} bytes left hold",
            input.remaining()
        )));
    }
    let mut entries = Vec::with_capacity(count as usize);
    for _ in 0..count {
        let name = input.string(what)?;
        let ty = input.string(what)?;
        let size = u64::from(input.u32(what)?);
        input.need(size, what)?;
        let fixed = |n: u64| size == n;
        let value = match ty.as_str() {
            "string" => {
                let bytes = input.bytes(size, what)?;
                MetaValue::Str(String::from_utf8_lossy(&bytes).into_owned())
            }
            "bool" if fixed(1) => MetaValue::Bool(input.u8(what)? != 0),
            "int32" if fixed(4) => MetaValue::I32(input.i32(what)?),
            "int64" if fixed(8) => MetaValue::I64(input.i64(what)?),
            "float" if fixed(4) => MetaValue::F32(f32::from_le_bytes(input.array(what)?)),
            "double" if fixed(8) => MetaValue::F64(input.f64(what)?),
            "vec3i" if fixed(12) => MetaValue::Vec3i(input.vec3i(what)?),
            "vec3d" if fixed(24) => MetaValue::Vec3d(input.vec3d(what)?),
            _ => {
                input.skip(size, what)?;
                MetaValue::Other(ty)
            }
        };
        entries.push((name, value));
    }
    Ok(MetaMap(entries))
}
