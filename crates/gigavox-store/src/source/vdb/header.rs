//! The file header and the grid descriptors.
//!
//! ```text
//! i64  magic 0x56444220 ("VDB ")      u32 file version (≥ 222 read; OpenVDB 10 writes 224)
//! u32  library major, minor            u8  has grid offsets (1; files without are refused)
//! 36   UUID as ASCII (version ≥ 220)   metadata map (file level)
//! i32  grid count
//! per grid: string unique name (NAME or NAME\x1eN for duplicates), string grid type (with a
//!           "_HalfFloat" suffix when saved as half), string instance parent, i64 grid position,
//!           i64 block (leaf buffers) position, i64 end position; the grid itself follows, and the
//!           next descriptor starts at the end position.
//! ```
//!
//! Invariant of every [`Descriptor`] returned: `grid_pos ≤ block_pos ≤ end_pos ≤ file length`.

use super::input::Input;
use super::metadata::{self, MetaMap};
use crate::error::Result;

pub const MAGIC: i64 = 0x5644_4220;
/// The first version with node mask compression (OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION): the
/// oldest gigavox reads. Every OpenVDB since 2.0 writes a later one.
pub const MIN_VERSION: u32 = 222;
const HALF_SUFFIX: &str = "_HalfFloat";
const NAME_SEPARATOR: char = '\u{1e}';

#[derive(Debug, Clone)]
pub struct FileHeader {
    pub version: u32,
    pub library: [u32; 2],
    pub metadata: MetaMap,
}

#[derive(Debug, Clone)]
pub struct Descriptor {
    /// The grid's name (a duplicate's `\x1eN` suffix removed).
    pub name: String,
    /// The tree type without the half suffix, e.g. `Tree_float_5_4_3`.
    pub grid_type: String,
    /// Saved with `saveFloatAsHalf`: values are 16-bit floats on disk.
    pub half: bool,
    pub instance_parent: String,
    pub grid_pos: u64,
    pub block_pos: u64,
    pub end_pos: u64,
}

pub fn read_header(input: &mut Input) -> Result<FileHeader> {
    if input.file_len() < 8 {
        return Err(input.bad(format!(
            "not an OpenVDB file ({} bytes, shorter than its magic number)",
            input.file_len()
        )));
    }
    let magic = input.i64("magic number")?;
    if magic != MAGIC {
        return Err(input.bad(format!(
            "not an OpenVDB file (magic number {magic:#x}, expected {MAGIC:#x})"
        )));
    }
    let version = input.u32("file version")?;
    if version < MIN_VERSION {
        return Err(input.unsupported(format!(
            "OpenVDB file version {version} (gigavox reads {MIN_VERSION} and later)"
        )));
    }
    let library = [input.u32("library version")?, input.u32("library version")?];
    let has_offsets = input.u8("header")?;
    if has_offsets == 0 {
        return Err(input.unsupported(
            "an OpenVDB stream without grid offsets (written to a pipe); save it to a file",
        ));
    }
    input.skip(36, "file UUID")?;
    let metadata = metadata::read(input, "file metadata")?;
    Ok(FileHeader {
        version,
        library,
        metadata,
    })
}

/// Reads every grid descriptor, seeking past each grid.
pub fn read_descriptors(input: &mut Input) -> Result<Vec<Descriptor>> {
    let count = input.i32("grid count")?;
    let count =
        u64::try_from(count).map_err(|_| input.bad(format!("negative grid count {count}")))?;
    // A descriptor takes at least three empty strings and three offsets.
    if count.saturating_mul(36) > input.remaining() {
        return Err(input.bad(format!(
            "truncated or corrupt OpenVDB file: {count} grids cannot fit in the {} bytes left",
            input.remaining()
        )));
    }
    let mut grids = Vec::with_capacity(count as usize);
    for _ in 0..count {
        let unique = input.string("grid name")?;
        let stored_type = input.string("grid type")?;
        let instance_parent = input.string("grid instance parent")?;
        let mut pos = [0u64; 3];
        for p in &mut pos {
            let v = input.i64("grid offsets")?;
            *p = u64::try_from(v).map_err(|_| input.bad(format!("negative grid offset {v}")))?;
        }
        let [grid_pos, block_pos, end_pos] = pos;
        if !(input.pos() <= grid_pos && grid_pos <= block_pos && block_pos <= end_pos)
            || end_pos > input.file_len()
        {
            return Err(input.bad(format!(
                "truncated or corrupt OpenVDB file: grid {unique:?} spans bytes {grid_pos}..{end_pos} \
                 (blocks at {block_pos}) but the file has {} bytes",
                input.file_len()
            )));
        }
        let name = match unique.split_once(NAME_SEPARATOR) {
            Some((n, _)) => n.to_owned(),
            None => unique,
        };
        let (grid_type, half) = match stored_type.strip_suffix(HALF_SUFFIX) {
            Some(t) => (t.to_owned(), true),
            None => (stored_type, false),
        };
        grids.push(Descriptor {
            name,
            grid_type,
            half,
            instance_parent,
            grid_pos,
            block_pos,
            end_pos,
        });
        input.seek(end_pos, "next grid")?;
    }
    Ok(grids)
}
