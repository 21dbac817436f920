//! `gigavox.convert`: any supported volume file or folder → a gigavox OME-Zarr store, through
//! `gigavox_store::convert` exactly as `gigavox convert` does, with progress reported to a Python
//! callable on the calling thread and Ctrl-C honoured between slabs.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use gigavox::mip::DType;
use gigavox_store::source::{self, Endian, Header, RawOptions, SlabReader, StoredType};
use gigavox_store::{ConvertOptions, Progress, Samples};
use numpy::PyUntypedArrayMethods;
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

/// A store error in the caller's terms: `convert()`'s keyword arguments instead of the CLI's flags,
/// shapes in array order (z, y, x) instead of the store's (x, y, z).
fn in_python_terms(e: &gigavox_store::Error) -> Failure {
    use gigavox_store::Error as E;
    match e {
        E::RawLayoutMissing {
            path,
            needs_dims,
            needs_dtype,
        } => {
            let missing = match (needs_dims, needs_dtype) {
                (true, true) => "shape=(z, y, x) and dtype=",
                (true, false) => "shape=(z, y, x)",
                _ => "dtype=",
            };
            Failure::argument(format!(
                "{}: a raw file needs {missing} (e.g. shape=(361, 512, 512), dtype=\"i16\")",
                path.display()
            ))
        }
        E::SizeMismatch {
            path,
            have,
            expected,
            dims: [x, y, z],
            dtype,
            ended,
        } => Failure::file(format!(
            "{}: {} {have} bytes of samples but shape (z, y, x) = ({z}, {y}, {x}) of {} needs {expected}",
            path.display(),
            if *ended { "ends after" } else { "holds" },
            dtype.to_lowercase()
        )),
        E::OutputExists(path) => Failure::file(format!(
            "{} already exists (pass force=True to replace it)",
            path.display()
        )),
        e => Failure::store(e),
    }
}

#[pyfunction]
#[pyo3(signature = (input, output, dims, dtype, endian, spacing, n, brick, compression, shard, threads, force, progress, grid=None, unit=None, window=None))]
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
    grid: Option<String>,
    unit: Option<String>,
    window: Option<(f64, f64)>,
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
    let options = with_display(
        convert_options(n, brick, compression, shard, threads, force)?,
        unit.as_deref(),
        window,
    )?;
    let raw = RawOptions {
        // The store's axes are (x, y, z); Python gives shapes as (z, y, x).
        dims: dims.map(|(z, y, x)| [x, y, z]),
        dtype,
        endian,
        spacing: spacing.map(|(z, y, x)| [x, y, z]),
    };
    run_convert(
        py,
        move || source::open_grid(&input, &raw, grid.as_deref()).map_err(|e| in_python_terms(&e)),
        output,
        options,
        progress,
    )
}

/// `gigavox.convert` of an in-memory or lazy array (numpy, dask, zarr-python): `read(z0, z1)` returns
/// planes `[z0, z1)` as a C-contiguous `(z1 − z0, Y, X)` numpy array of `dtype`.
#[pyfunction]
#[pyo3(signature = (read, shape, dtype, output, spacing, n, brick, compression, shard, threads, force, progress, unit=None, window=None))]
#[allow(clippy::too_many_arguments)]
pub fn convert_array<'py>(
    py: Python<'py>,
    read: Py<PyAny>,
    shape: (usize, usize, usize),
    dtype: &str,
    output: PathBuf,
    spacing: Option<(f64, f64, f64)>,
    n: u32,
    brick: u32,
    compression: i32,
    shard: u32,
    threads: Option<usize>,
    force: bool,
    progress: Option<Bound<'py, PyAny>>,
    unit: Option<String>,
    window: Option<(f64, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let Some(dtype) = DType::parse(dtype) else {
        return argument(format!("unsupported dtype {dtype:?} (u8, u16, i16, f32)"));
    };
    let options = with_display(
        convert_options(n, brick, compression, shard, threads, force)?,
        unit.as_deref(),
        window,
    )?;
    let (z, y, x) = shape;
    let header = Header {
        dims: [x, y, z],
        dtype,
        spacing: spacing.map_or([1.0; 3], |(z, y, x)| [x, y, z]),
        unit: None,
        origin: [0.0; 3],
    };
    header
        .validate(std::path::Path::new("array"))
        .map_err(|e| Failure::argument(e.to_string()))?;
    let reader = ArrayReader {
        read,
        header,
        next_z: 0,
    };
    run_convert(
        py,
        move || Ok(Box::new(reader) as Box<dyn SlabReader>),
        output,
        options,
        progress,
    )
}

/// The store's options from `convert()`'s keywords, shared by both sources.
fn convert_options(
    n: u32,
    brick: u32,
    compression: i32,
    shard: u32,
    threads: Option<usize>,
    force: bool,
) -> PyResult<ConvertOptions> {
    if threads == Some(0) {
        return argument("threads must be at least 1");
    }
    Ok(ConvertOptions {
        n,
        brick_size: brick,
        shard,
        zstd_level: compression,
        threads,
        force,
        ..ConvertOptions::default()
    })
}

/// `options` with the store's display metadata: the axes' `unit` (an OME-Zarr unit name or symbol, as
/// `gigavox convert --unit` takes) and the `omero` window (`--window`).
fn with_display(
    options: ConvertOptions,
    unit: Option<&str>,
    window: Option<(f64, f64)>,
) -> PyResult<ConvertOptions> {
    let unit = match unit {
        None => None,
        Some(u) => Some(gigavox_store::layout::space_unit(u).ok_or_else(|| {
            Failure::argument(format!(
                "unknown unit {u:?}: use an OME-Zarr unit of length (millimeter, micrometer, \
                 nanometer, …) or mm, um, nm"
            ))
        })?),
    };
    let window = window.map(|(lo, hi)| [lo, hi]);
    if let Some(w) = window {
        gigavox_store::writer::display::check_window(w)
            .map_err(|e| Failure::argument(e.to_string()))?;
    }
    Ok(ConvertOptions {
        unit: unit.map(str::to_owned),
        window,
        ..options
    })
}

/// The planes of a Python array-like, read through its `read(z0, z1)` in z order.
struct ArrayReader {
    read: Py<PyAny>,
    header: Header,
    next_z: usize,
}

impl ArrayReader {
    fn planes<T: numpy::Element + Copy>(
        &self,
        py: Python<'_>,
        z0: usize,
        z1: usize,
    ) -> PyResult<Vec<T>> {
        let out = self.read.call1(py, (z0, z1))?;
        let array = out
            .extract::<numpy::PyReadonlyArray3<'_, T>>(py)
            .map_err(|_| {
                PyErr::from(Failure::argument(format!(
                    "the array's planes {z0}..{z1} are not a 3-D {} array",
                    self.header.dtype
                )))
            })?;
        let [x, y, _] = self.header.dims;
        let want = [z1 - z0, y, x];
        if array.shape() != want {
            return Err(Failure::argument(format!(
                "the array's planes {z0}..{z1} have shape {:?}, expected {want:?}",
                array.shape()
            ))
            .into());
        }
        Ok(array
            .as_slice()
            .map_err(|_| PyErr::from(Failure::argument("read returned a non-contiguous array")))?
            .to_vec())
    }
}

impl SlabReader for ArrayReader {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_planes(&mut self, planes: usize) -> gigavox_store::Result<Samples> {
        let (z0, z1) = (self.next_z, self.next_z + planes);
        let samples = Python::attach(|py| -> PyResult<Samples> {
            Ok(match self.header.dtype {
                DType::U8 => Samples::U8(self.planes(py, z0, z1)?),
                DType::U16 => Samples::U16(self.planes(py, z0, z1)?),
                DType::I16 => Samples::I16(self.planes(py, z0, z1)?),
                DType::F32 => Samples::F32(self.planes(py, z0, z1)?),
            })
        })
        .map_err(|e| gigavox_store::Error::BadOptions(e.to_string()))?;
        self.next_z = z1;
        Ok(samples)
    }
}

/// Converts what `reader` makes into a store at `output` on a worker thread (progress to the Python
/// callable on this thread, Ctrl-C between slabs), returning the summary as a dict.
fn run_convert<'py>(
    py: Python<'py>,
    reader: impl FnOnce() -> Result<Box<dyn SlabReader>, Failure> + Send,
    output: PathBuf,
    options: ConvertOptions,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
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
            let reader = Box::new(Stoppable {
                inner: reader()?,
                stop: reader_stop,
            });
            gigavox_store::convert(reader, &out, &options, counters_ref)
                .map_err(|e| in_python_terms(&e))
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
