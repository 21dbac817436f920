//! `convert`: any readable volume → a gigavox OME-Zarr store (layout in [`crate::layout`]).
//!
//! Streaming scheme: the input is read M planes at a time and fed through a cascade of per-level buffers ([`level::LevelWriter`]): every N planes of level k reduce (with
//! `gigavox::mip::reduce`, the shared box filter) to one plane of level k+1, and each level writes a
//! shard-thick slab as soon as it has it plus one plane beyond (the statistics' border). Memory is
//! bounded by the slice size, not the slice count: about `M·S + 2` planes of level 0 in its buffer, the
//! (N² times smaller) coarser buffers, the reader's M-plane slab, and the shards being encoded. Shards of a slab are encoded in parallel on
//! the rayon pool (`threads`).

pub mod display;
pub mod level;
pub mod partial;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use gigavox::mip;
use gigavox::tree::TreeShape;
use zarrs::filesystem::FilesystemStore;
use zarrs::group::GroupBuilder;

use crate::error::{Error, Result};
use crate::layout::{self, GigavoxAttrs};
use crate::samples::StoreSample;
use crate::source::SlabReader;
use level::{Chunking, LevelWriter};
use partial::PartialDir;

/// What to write. Defaults: N=2, M=[`DEFAULT_BRICK_SIZE`](gigavox::producer::dense::DEFAULT_BRICK_SIZE)
/// (32, the renderer's for raw volumes), S=4, zstd level 3, all cores.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertOptions {
    /// Tree branching factor N (2, 3 or 4).
    pub n: u32,
    /// Brick edge M (4..=128): the chunk edge of every level.
    pub brick_size: u32,
    /// Chunks per shard edge.
    pub shard: u32,
    /// zstd level of every chunk.
    pub zstd_level: i32,
    /// Worker threads; `None` uses every core.
    pub threads: Option<usize>,
    /// Replace an existing output.
    pub force: bool,
    /// The multiscale image's name; the output's file stem when `None`.
    pub name: Option<String>,
    /// The unit of the spacing (an OME-Zarr axis unit: "millimeter", "micrometer", …); overrides the
    /// input's own (NIfTI, NRRD and DICOM headers name one; raw files do not).
    pub unit: Option<String>,
    /// The display window (data units) written as the `omero` channel's window; `None` takes robust
    /// percentiles of the data ([`display::DisplayWindow`]).
    pub window: Option<[f64; 2]>,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        Self {
            n: 2,
            brick_size: gigavox::producer::dense::DEFAULT_BRICK_SIZE,
            shard: 4,
            zstd_level: 3,
            threads: None,
            force: false,
            name: None,
            unit: None,
            window: None,
        }
    }
}

/// Receives progress in level-0 planes; the CLI draws a bar, libraries pass [`NoProgress`].
pub trait Progress: Sync {
    fn start(&self, total_planes: u64);
    fn advance(&self, planes: u64);
    fn finish(&self);
}

#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _: u64) {}
    fn advance(&self, _: u64) {}
    fn finish(&self) {}
}

/// What a conversion did.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertSummary {
    pub output: PathBuf,
    pub tree: TreeShape,
    pub attrs: GigavoxAttrs,
    pub bytes_on_disk: u64,
    pub seconds: f64,
    /// Peak resident memory of this process (VmHWM), where the OS reports it.
    pub peak_rss_bytes: Option<u64>,
}

/// Converts everything `reader` yields into a store at `output`. The store is built in a partial folder
/// beside `output` and renamed onto it at the very end; on error the partial folder is removed and
/// `output` is untouched.
pub fn convert(
    mut reader: Box<dyn SlabReader>,
    output: &Path,
    options: &ConvertOptions,
    progress: &dyn Progress,
) -> Result<ConvertSummary> {
    let started = Instant::now();
    let header = reader.header().clone();
    let max_dim = *header.dims.iter().max().unwrap_or(&1) as u64;
    let tree = TreeShape::covering(options.n, options.brick_size, max_dim)
        .map_err(|e| Error::BadOptions(e.to_string()))?;
    if options.shard == 0 {
        return Err(Error::BadOptions("--shard must be at least 1".into()));
    }
    if let Some(location) = output.to_str() {
        crate::producer::location::check_scheme(location)?;
    }
    if output.exists() && !options.force {
        return Err(Error::OutputExists(output.to_owned()));
    }
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = options.threads {
            b = b.num_threads(t);
        }
        b.build()
            .map_err(|e| Error::BadOptions(format!("cannot start threads: {e}")))?
    };
    let partial = PartialDir::create(output)?;
    let store = Arc::new(
        FilesystemStore::new(partial.path())
            .map_err(|e| Error::write(partial.path().display().to_string(), e))?,
    );
    let chunking = Chunking {
        brick: options.brick_size as usize,
        shard: options.shard as usize,
        zstd_level: options.zstd_level,
    };
    progress.start(header.dims[2] as u64);
    if let Some(window) = options.window {
        display::check_window(window)?;
    }
    let (data_range, percentiles) = pool.install(|| {
        crate::with_dtype!(header.dtype, T => write_levels::<T>(
            reader.as_mut(), &store, tree, chunking, progress
        ))
    })?;
    progress.finish();

    let attrs = GigavoxAttrs {
        format_version: layout::FORMAT_VERSION,
        n: tree.n,
        brick_size: tree.brick_size,
        shard: options.shard,
        dtype: header.dtype,
        dims: header.dims.map(|d| d as u64),
        spacing: header.spacing,
        origin: header.origin,
        levels: tree.depth,
        value_range: layout::value_range(header.dtype, data_range),
        data_range,
        all_chunks_written: true,
    };
    let name = options.name.clone().unwrap_or_else(|| {
        output
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    let unit = options.unit.as_deref().or(header.unit.as_deref());
    let omero = display::omero_attrs(&name, data_range, options.window.unwrap_or(percentiles));
    write_groups(&store, &attrs, &name, unit, omero)?;
    let bytes_on_disk = dir_size(partial.path());
    partial.commit(output)?;
    Ok(ConvertSummary {
        output: output.to_owned(),
        tree,
        attrs,
        bytes_on_disk,
        seconds: started.elapsed().as_secs_f64(),
        peak_rss_bytes: peak_rss_bytes(),
    })
}

/// Streams the volume through the level cascade; returns the data's (min, max) and its robust display
/// window.
fn write_levels<T: StoreSample>(
    reader: &mut dyn SlabReader,
    store: &Arc<FilesystemStore>,
    tree: TreeShape,
    chunking: Chunking,
    progress: &dyn Progress,
) -> Result<([f64; 2], [f64; 2])> {
    let header = reader.header().clone();
    let n = tree.n as usize;
    let mut levels = Vec::with_capacity(tree.depth as usize);
    let mut dims = header.dims;
    for k in 0..tree.depth as usize {
        let feeds_next = k + 1 < tree.depth as usize;
        levels.push(LevelWriter::<T>::create(
            store, k, dims, n, chunking, feeds_next,
        )?);
        dims = mip::reduced_dims(dims, n);
    }
    let slab = chunking.brick;
    let dz = header.dims[2];
    let mut window = display::DisplayWindow::new(header.dims.iter().map(|&d| d as u64).product());
    let mut z = 0;
    while z < dz {
        let planes = slab.min(dz - z);
        let samples = reader.read_planes(planes)?;
        let got = samples.dtype();
        let mut data = T::unwrap(samples).ok_or_else(|| {
            Error::write(
                "reader",
                format!("reader yielded {got} samples, header says {}", T::DTYPE),
            )
        })?;
        window.observe(&data);
        z += planes;
        let last = z == dz;
        for level in levels.iter_mut() {
            data = if last {
                level.finish(data)?
            } else {
                level.push(data)?
            };
            if data.is_empty() && !last {
                break;
            }
        }
        progress.advance(planes as u64);
    }
    for level in &levels {
        level.store_stats(store)?;
    }
    let stats = levels[0].stats();
    let (lo, hi) = stats
        .chunks_exact(2)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            (lo.min(s[0].to_f64()), hi.max(s[1].to_f64()))
        });
    Ok(([lo, hi], window.percentiles()))
}

fn write_groups(
    store: &Arc<FilesystemStore>,
    attrs: &GigavoxAttrs,
    name: &str,
    unit: Option<&str>,
    omero: serde_json::Value,
) -> Result<()> {
    let mut ome = layout::ome_attrs(
        name,
        attrs.spacing,
        attrs.origin,
        attrs.n,
        attrs.levels as usize,
        unit,
    );
    ome["omero"] = omero;
    let mut root = serde_json::Map::new();
    root.insert("ome".into(), ome);
    root.insert(
        "gigavox".into(),
        serde_json::to_value(attrs).map_err(|e| Error::write("/", e))?,
    );
    GroupBuilder::new()
        .attributes(root)
        .build(store.clone(), "/")
        .map_err(|e| Error::write("/", e))?
        .store_metadata()
        .map_err(|e| Error::write("/", e))
}

/// Total size of the files under `path`.
pub fn dir_size(path: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(path) else {
        return std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    };
    entries
        .flatten()
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => dir_size(&e.path()),
            _ => e.metadata().map(|m| m.len()).unwrap_or(0),
        })
        .sum()
}

/// Peak resident set size (VmHWM of /proc/self/status), Linux only.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
