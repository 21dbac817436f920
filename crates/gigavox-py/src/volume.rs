//! `gigavox.Volume`: a producer with the look that suits it (default transfer function, window and view
//! direction), built from a numpy array, a lazy array-like, a store or a built-in scene.
//!
//! The procedural scenes and their looks are the library's (`gigavox::producer::scenes`), which
//! `gigavox render` uses too; `tests/test_cli_parity.py` renders both ways and compares bit for bit.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use gigavox::mip::{DType, Sample};
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume, SharedData, SharedSlice};
use numpy::{PyArrayMethods, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{Failure, argument};
use crate::interrupt;
use crate::lazy::{ArrayProducer, LevelSpec};

use gigavox::options::Look;
pub use gigavox::producer::scenes::SCENES;
use gigavox::producer::scenes::{self as scenes, SceneOptions, THREE_QUARTER};

/// A volume ready to render.
#[pyclass(module = "gigavox._gigavox", frozen)]
#[derive(Debug, Clone)]
pub struct Volume {
    pub producer: Arc<dyn Producer>,
    /// How the volume is shown unless a render says otherwise (`gigavox::options`, as the CLI's).
    pub look: Look,
    /// The lazy producer, when this volume reads a Python array-like (its read errors are re-raised).
    pub lazy: Option<Arc<ArrayProducer>>,
    /// What a store's metadata says about showing it (nothing for other volumes).
    pub display: Display,
}

/// A store's display metadata: its axes' unit and its `omero` window.
#[derive(Debug, Clone, Default)]
pub struct Display {
    pub unit: Option<String>,
    pub window: Option<[f64; 2]>,
}

#[pymethods]
impl Volume {
    /// Voxels per axis in array order (z, y, x).
    #[getter]
    fn shape(&self) -> (u64, u64, u64) {
        let d = self.producer.info().dims;
        (d[2], d[1], d[0])
    }

    /// Voxel size per axis in array order (z, y, x), world units.
    #[getter]
    fn spacing(&self) -> (f64, f64, f64) {
        let s = self.producer.info().spacing;
        (s[2], s[1], s[0])
    }

    /// World-space size (x, y, z): the volume occupies [0, x] × [0, y] × [0, z].
    #[getter]
    fn extent(&self) -> (f32, f32, f32) {
        self.producer.info().world_extent().into()
    }

    #[getter]
    fn name(&self) -> String {
        self.producer.info().name.clone()
    }

    /// The data values that normalised 0 and 1 stand for.
    #[getter]
    fn value_range(&self) -> (f64, f64) {
        let r = self.producer.info().value_range;
        (r[0], r[1])
    }

    /// The window used when `render` is given none (data units).
    #[getter]
    fn default_window(&self) -> (f64, f64) {
        (self.look.default_window[0], self.look.default_window[1])
    }

    /// The unit of the spacing ("millimeter", …) when the store names one.
    #[getter]
    fn unit(&self) -> Option<String> {
        self.display.unit.clone()
    }

    /// The store's display window (its `omero` channel's start and end) when it has one, else the
    /// default window: the contrast a viewer opens the volume with.
    #[getter]
    fn contrast_limits(&self) -> (f64, f64) {
        let [lo, hi] = self.display.window.unwrap_or(self.look.default_window);
        (lo, hi)
    }

    /// Each level's shape (z, y, x), finest first (as OME-Zarr orders a multiscale image).
    #[getter]
    fn level_shapes(&self) -> Vec<(u64, u64, u64)> {
        let info = self.producer.info();
        (0..info.tree.depth)
            .rev()
            .map(|level| {
                let d = gigavox::producer::grid::level_dims(info, level);
                (d[2], d[1], d[0])
            })
            .collect()
    }

    /// The voxels of level `level` (0 the finest) in `[z0, z1) × [y0, y1) × [x0, x1)` (clamped to the
    /// level), as a float32 array (z, y, x) in data units: the voxels the rays sample, read through the
    /// volume's producer (`gigavox::producer::region`).
    #[pyo3(signature = (level, z, y, x))]
    fn read_level<'py>(
        &self,
        py: Python<'py>,
        level: u32,
        z: (u64, u64),
        y: (u64, u64),
        x: (u64, u64),
    ) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
        use gigavox::producer::region::{Region, read_region};
        let info = self.producer.info().clone();
        let Some(tree_level) = info.tree.depth.checked_sub(level + 1) else {
            return argument(format!(
                "level {level} out of range: the volume has {} levels",
                info.tree.depth
            ));
        };
        let region = Region {
            lo: [x.0, y.0, z.0],
            hi: [x.1, y.1, z.1],
        };
        let producer = self.producer.clone();
        let read = interrupt::run(
            py,
            &AtomicBool::new(false),
            move || read_region(producer.as_ref(), tree_level, region),
            |_| Ok(()),
        )?;
        if let Some(lazy) = &self.lazy
            && let Some(e) = lazy.take_error()
        {
            return Err(e);
        }
        let (region, voxels) = read.map_err(|e| Failure::file(e.to_string()))?;
        let [lo, hi] = info.value_range;
        let scale = (hi - lo) / 65535.0;
        let values: Vec<f32> = voxels
            .iter()
            .map(|&v| (lo + v as f64 * scale) as f32)
            .collect();
        let [rx, ry, rz] = region.dims();
        numpy::PyArray1::from_vec(py, values)
            .reshape([rz, ry, rx])
            .map_err(|e| Failure::internal(e.to_string()).into())
    }

    /// The transfer function preset used when `render` is given none.
    #[getter]
    fn default_tf(&self) -> String {
        self.look.default_tf.to_string()
    }

    /// The direction (world x, y, z, from the centre towards the eye) the default camera looks from.
    #[getter]
    fn view_direction(&self) -> (f32, f32, f32) {
        self.look.view_direction.into()
    }

    /// The tree: `{"n": N, "brick": M, "levels": D}`.
    #[getter]
    fn tree<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = self.producer.info().tree;
        let d = PyDict::new(py);
        d.set_item("n", t.n)?;
        d.set_item("brick", t.brick_size)?;
        d.set_item("levels", t.depth)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let i = self.producer.info();
        format!(
            "<gigavox.Volume {:?}: shape (z, y, x) = ({}, {}, {}), tree {}>",
            i.name, i.dims[2], i.dims[1], i.dims[0], i.tree
        )
    }
}

fn spacing_xyz(spacing: (f64, f64, f64)) -> [f64; 3] {
    [spacing.2, spacing.1, spacing.0]
}

/// The data's finite min and max, as the CLI's default window of a raw file.
fn finite_range<T: Sample>(v: &[T]) -> (f64, f64) {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            let x = x.to_f64();
            if x.is_finite() {
                (lo.min(x), hi.max(x))
            } else {
                (lo, hi)
            }
        });
    if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
}

/// A read-only, C-contiguous numpy array's voxels, read in place by the producer.
struct BorrowedArray<T> {
    /// Keeps the array (and so its buffer) alive.
    _owner: Py<PyAny>,
    ptr: *const T,
    len: usize,
}

// SAFETY: the buffer is only read, through `as_ref`. It stays valid and unchanged while `_owner` holds
// the array: the array is read-only (numpy refuses writes through it, and `resize` while another
// reference exists), which `from_numpy` documents as the condition for reading in place.
#[allow(unsafe_code)]
unsafe impl<T: Sync> Send for BorrowedArray<T> {}
// SAFETY: as for `Send`: shared reads only.
#[allow(unsafe_code)]
unsafe impl<T: Sync> Sync for BorrowedArray<T> {}

impl<T> AsRef<[T]> for BorrowedArray<T> {
    fn as_ref(&self) -> &[T] {
        // SAFETY: `ptr` and `len` describe the live array's contiguous buffer (see `Send`).
        #[allow(unsafe_code)]
        unsafe {
            std::slice::from_raw_parts(self.ptr, self.len)
        }
    }
}

/// An array's voxels: borrowed where the array allows it (read-only and C-contiguous), else copied.
enum Voxels<T> {
    Copied(Vec<T>),
    Borrowed(SharedSlice<T>),
}

/// An array's voxels, its dims (x, y, z) and its finite value range.
type ArrayVoxels<T> = (Voxels<T>, [u64; 3], (f64, f64));

fn array_voxels<T: Sample + numpy::Element + Sync>(
    array: &Bound<'_, PyAny>,
) -> PyResult<Option<ArrayVoxels<T>>> {
    let Ok(a) = array.extract::<PyReadonlyArray3<'_, T>>() else {
        return Ok(None);
    };
    let shape = a.shape();
    let dims = [shape[2] as u64, shape[1] as u64, shape[0] as u64];
    let slice = a.as_slice().map_err(|_| {
        Failure::argument("the array is not C-contiguous (use numpy.ascontiguousarray)")
    })?;
    let range = finite_range(slice);
    let writeable: bool = array.getattr("flags")?.getattr("writeable")?.extract()?;
    let voxels = if writeable {
        Voxels::Copied(slice.to_vec())
    } else {
        Voxels::Borrowed(Arc::new(BorrowedArray {
            _owner: array.clone().unbind(),
            ptr: slice.as_ptr(),
            len: slice.len(),
        }))
    };
    Ok(Some((voxels, dims, range)))
}

/// A dense in-memory volume from a C-contiguous 3-D numpy array of u8, u16, i16 or f32 (z, y, x): the
/// producer `gigavox render` builds for a raw file of the same bytes.
#[pyfunction]
#[pyo3(signature = (array, spacing, n, brick, name))]
pub fn from_numpy(
    py: Python<'_>,
    array: &Bound<'_, PyAny>,
    spacing: (f64, f64, f64),
    n: u32,
    brick: u32,
    name: String,
) -> PyResult<Volume> {
    macro_rules! typed {
        ($t:ty, $owned:ident, $shared:ident) => {
            array_voxels::<$t>(array)?.map(|(v, d, r)| {
                let data = match v {
                    Voxels::Copied(v) => Ok(DenseData::$owned(v)),
                    Voxels::Borrowed(v) => Err(SharedData::$shared(v)),
                };
                (data, d, r)
            })
        };
    }
    let found = match typed!(u8, U8, U8) {
        Some(f) => Some(f),
        None => match typed!(u16, U16, U16) {
            Some(f) => Some(f),
            None => match typed!(i16, I16, I16) {
                Some(f) => Some(f),
                None => typed!(f32, F32, F32),
            },
        },
    };
    let Some((data, dims, (lo, hi))) = found else {
        return argument("expected a 3-D numpy array (z, y, x) of uint8, uint16, int16 or float32");
    };
    let spacing = spacing_xyz(spacing);
    let producer = interrupt::run(
        py,
        &AtomicBool::new(false),
        move || -> Result<DenseProducer, Failure> {
            let produced = match data {
                Ok(owned) => DenseVolume::new(owned, dims, spacing)
                    .and_then(|volume| DenseProducer::new(volume, n, brick)),
                Err(shared) => DenseProducer::from_shared(shared, dims, spacing, n, brick),
            };
            produced
                .map(|p| p.named(name))
                .map_err(|e| Failure::argument(e.to_string()))
        },
        |_| Ok(()),
    )??;
    // The CLI's default window of a raw file: the data's finite range.
    let default_window = if hi > lo { [lo, hi] } else { [lo, lo + 1.0] };
    Ok(Volume {
        producer: Arc::new(producer),
        look: Look {
            default_tf: "grayscale",
            default_window,
            view_direction: THREE_QUARTER,
        },
        lazy: None,
        display: Display::default(),
    })
}

/// A lazy volume over Python array-likes: `read(level, z0, z1, y0, y1, x0, x1)` returns a C-contiguous
/// numpy array of `dtype` for that box of pyramid level `level` (0 = finest), whose shapes (z, y, x) are
/// `levels`, read in aligned blocks of `blocks` (z, y, x) voxels per level, keeping at most
/// `cache_bytes` of them.
#[pyfunction]
#[pyo3(signature = (read, levels, blocks, cache_bytes, dtype, spacing, n, brick, value_range, name))]
#[allow(clippy::too_many_arguments)]
pub fn from_array(
    read: Py<PyAny>,
    levels: Vec<(u64, u64, u64)>,
    blocks: Vec<(u64, u64, u64)>,
    cache_bytes: u64,
    dtype: &str,
    spacing: (f64, f64, f64),
    n: u32,
    brick: u32,
    value_range: Option<(f64, f64)>,
    name: String,
) -> PyResult<Volume> {
    let dtype = DType::parse(dtype).ok_or_else(|| {
        Failure::argument(format!(
            "unsupported dtype {dtype:?} (use uint8, uint16, int16 or float32)"
        ))
    })?;
    if blocks.len() != levels.len() || blocks.iter().any(|&(z, y, x)| z == 0 || y == 0 || x == 0) {
        return argument("from_array needs one positive block shape per level");
    }
    let levels: Vec<LevelSpec> = levels
        .into_iter()
        .zip(blocks)
        .map(|((z, y, x), (bz, by, bx))| LevelSpec {
            dims: [x, y, z],
            block: [bx, by, bz],
        })
        .collect();
    let producer = ArrayProducer::new(
        read,
        levels,
        dtype,
        spacing_xyz(spacing),
        n,
        brick,
        value_range.map(|(lo, hi)| [lo, hi]),
        name,
        cache_bytes,
    )?;
    let default_window = producer.info().value_range;
    let producer = Arc::new(producer);
    Ok(Volume {
        producer: producer.clone(),
        look: Look {
            default_tf: "grayscale",
            default_window,
            view_direction: THREE_QUARTER,
        },
        lazy: Some(producer),
        display: Display::default(),
    })
}

/// An OME-Zarr store made by `gigavox convert` (or another writer): a folder or an http(s):// URL.
#[pyfunction]
pub fn open_store(py: Python<'_>, location: String) -> PyResult<Volume> {
    let store = interrupt::run(
        py,
        &AtomicBool::new(false),
        move || {
            gigavox_store::producer::location::check_scheme(&location)
                .map_err(|e| Failure::store(&e))?;
            if !location.starts_with("http://")
                && !location.starts_with("https://")
                && !std::path::Path::new(&location).join("zarr.json").is_file()
            {
                return Err(Failure::file(format!(
                    "{location:?} is not an OME-Zarr store (no zarr.json) nor an http(s):// URL"
                )));
            }
            gigavox_store::StoreProducer::open(&location).map_err(|e| Failure::store(&e))
        },
        |_| Ok(()),
    )??;
    let look = Look::of_store(store.data_range(), store.info().value_range);
    let display = Display {
        unit: store.unit().map(str::to_owned),
        window: store.window(),
    };
    Ok(Volume {
        producer: Arc::new(store),
        look,
        lazy: None,
        display,
    })
}

/// A grid of an OpenVDB file (`grid`: its name; default `density`, else the first scalar grid), read
/// whole into a dense producer with `convert`'s tree, as `gigavox render FILE.vdb` shows it (the
/// library's one definition, `gigavox_store::source::dense::scene`).
#[pyfunction]
#[pyo3(signature = (path, grid, n, brick))]
pub fn open_vdb(
    py: Python<'_>,
    path: std::path::PathBuf,
    grid: Option<String>,
    n: u32,
    brick: u32,
) -> PyResult<Volume> {
    let scene = interrupt::run(
        py,
        &AtomicBool::new(false),
        move || {
            let options = gigavox_store::source::RawOptions::default();
            let reader = gigavox_store::source::open_grid(&path, &options, grid.as_deref())
                .map_err(|e| Failure::store(&e))?;
            gigavox_store::source::dense::scene(reader, n, brick, path.display().to_string())
                .map_err(|e| Failure::store(&e))
        },
        |_| Ok(()),
    )??;
    Ok(Volume {
        producer: scene.producer,
        look: scene.look,
        lazy: None,
        display: Display::default(),
    })
}

/// A built-in procedural scene with `gigavox render`'s defaults (one definition in the library).
#[pyfunction]
#[pyo3(signature = (name, levels=None, n=None, brick=None, seed=1))]
pub fn scene(
    name: &str,
    levels: Option<u32>,
    n: Option<u32>,
    brick: Option<u32>,
    seed: u64,
) -> PyResult<Volume> {
    let options = SceneOptions {
        n,
        brick,
        levels,
        seed,
    };
    match scenes::procedural(name, options).map_err(Failure::argument)? {
        Some(scenes::Scene { producer, look }) => Ok(Volume {
            producer,
            look,
            lazy: None,
            display: Display::default(),
        }),
        None => {
            let names: Vec<&str> = SCENES.iter().map(|(n, _)| *n).collect();
            argument(format!(
                "{name:?} is not a built-in scene ({})",
                names.join(", ")
            ))
        }
    }
}
