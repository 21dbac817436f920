//! `gigavox.convert`: any supported volume file or folder → a gigavox OME-Zarr store, through
//! `gigavox_store::convert` exactly as `gigavox convert` does, with progress reported to a Python
//! callable on the calling thread and Ctrl-C honoured between slabs.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use gigavox_store::source::{self, Endian, Header, RawOptions, SlabReader, StoredType};
use gigavox_store::{ConvertOptions, Progress, Samples};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{Failure, argument};
use crate::interrupt;

/// Counters the writer's threads bump and the Python thread reads.
#[derive(Debug, Default)]
struct Counters {
    total: AtomicU64,
    done: AtomicU64,
}

impl Progress for Counters {
    fn start(&self, total: u64) {
        self.total.store(total, Ordering::Relaxed);
    }
    fn advance(&self, planes: u64) {
        self.done.fetch_add(planes, Ordering::Relaxed);
    }
    fn finish(&self) {}
}

/// A reader that fails once `stop` is set, which ends the conversion (the writer removes its partial
/// output).
struct Stoppable {
    inner: Box<dyn SlabReader>,
    stop: Arc<AtomicBool>,
}

impl SlabReader for Stoppable {
    fn header(&self) -> &Header {
        self.inner.header()
    }
    fn read_planes(&mut self, planes: usize) -> gigavox_store::Result<Samples> {
        if self.stop.load(Ordering::SeqCst) {
            return Err(gigavox_store::Error::BadOptions("interrupted".into()));
        }
        self.inner.read_planes(planes)
    }
}

#[pyfunction]
#[pyo3(signature = (input, output, dims, dtype, endian, spacing, n, brick, compression, shard, threads, force, progress))]
#[allow(clippy::too_many_arguments)]
pub fn convert<'py>(
    py: Python<'py>,
    input: PathBuf,
    output: PathBuf,
    dims: Option<(usize, usize, usize)>,
    dtype: Option<String>,
    endian: &str,
    spacing: Option<(f64, f64, f64)>,
    n: u32,
    brick: u32,
    compression: i32,
    shard: u32,
    threads: Option<usize>,
    force: bool,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let dtype = match dtype.as_deref() {
        None => None,
        Some(s) => Some(StoredType::parse(s).ok_or_else(|| {
            Failure::argument(format!("unknown dtype {s:?} (u8, u16, i16, f32, …)"))
        })?),
    };
    let endian = Endian::parse(endian).ok_or_else(|| {
        Failure::argument(format!(
            "endian must be \"little\" or \"big\", got {endian:?}"
        ))
    })?;
    if threads == Some(0) {
        return argument("threads must be at least 1");
    }
    let raw = RawOptions {
        // The store's axes are (x, y, z); Python gives shapes as (z, y, x).
        dims: dims.map(|(z, y, x)| [x, y, z]),
        dtype,
        endian,
        spacing: spacing.map(|(z, y, x)| [x, y, z]),
    };
    let options = ConvertOptions {
        n,
        brick_size: brick,
        shard,
        zstd_level: compression,
        threads,
        force,
        name: None,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let counters = Counters::default();
    let reader_stop = stop.clone();
    let out = output.clone();
    let counters_ref = &counters;
    let mut last = (u64::MAX, u64::MAX);
    let summary = interrupt::run(
        py,
        &stop,
        move || -> Result<gigavox_store::ConvertSummary, Failure> {
            let reader = source::open(&input, &raw).map_err(|e| Failure::store(&e))?;
            let reader = Box::new(Stoppable {
                inner: reader,
                stop: reader_stop,
            });
            gigavox_store::convert(reader, &out, &options, counters_ref)
                .map_err(|e| Failure::store(&e))
        },
        |py| {
            let now = (
                counters.done.load(Ordering::Relaxed),
                counters.total.load(Ordering::Relaxed),
            );
            if let Some(cb) = &progress
                && now != last
                && now.1 > 0
            {
                last = now;
                cb.call1((now.0, now.1))?;
            }
            let _ = py;
            Ok(())
        },
    )??;
    let d = PyDict::new(py);
    let a = &summary.attrs;
    d.set_item("output", summary.output.display().to_string())?;
    d.set_item("shape", (a.dims[2], a.dims[1], a.dims[0]))?;
    d.set_item("dtype", a.dtype.to_string())?;
    d.set_item("spacing", (a.spacing[2], a.spacing[1], a.spacing[0]))?;
    d.set_item("levels", a.levels)?;
    d.set_item("n", summary.tree.n)?;
    d.set_item("brick", summary.tree.brick_size)?;
    d.set_item("data_range", (a.data_range[0], a.data_range[1]))?;
    d.set_item("bytes_on_disk", summary.bytes_on_disk)?;
    d.set_item("seconds", summary.seconds)?;
    d.set_item("peak_rss_bytes", summary.peak_rss_bytes)?;
    let _ = output;
    Ok(d)
}
