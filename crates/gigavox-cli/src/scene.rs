//! What to render: a built-in procedural scene by name, a store, an OpenVDB file, or a raw volume file.

use gigavox::options::Look;
use std::path::Path;
use std::sync::Arc;

use anyhow::Context;
use gigavox::mip::DType;
use gigavox::producer::Producer;
use gigavox::producer::dense::{DEFAULT_BRICK_SIZE, DenseData, DenseProducer, DenseVolume};
use gigavox::producer::instance::InstanceProducer;

use crate::error::user;

/// Built-in scenes, each in the unit cube (the library's table, shared with the Python package).
pub use gigavox::producer::scenes::SCENES;
use gigavox::producer::scenes::{self as scenes, SceneOptions, THREE_QUARTER};

/// Tree options for procedural scenes and raw volumes.
#[derive(Debug, Clone, Copy)]
pub struct TreeOptions {
    pub n: Option<u32>,
    pub brick: Option<u32>,
    pub levels: Option<u32>,
    pub seed: u64,
}

/// How to read a raw file.
#[derive(Debug, Clone)]
pub struct RawOptions {
    pub dims: Option<[u64; 3]>,
    pub dtype: Option<String>,
    pub spacing: [f64; 3],
    pub big_endian: bool,
    /// The `fractal` scene's brick (raw 81³ u8 or u16 little-endian; see `gigavox::producer::fractal`).
    pub brick_file: Option<std::path::PathBuf>,
    /// The grid of an OpenVDB file (default: `density`, else the first scalar grid).
    pub grid: Option<String>,
}

/// A producer with the look that suits it: the library's, which the Python package opens too.
pub use gigavox::producer::scenes::Scene;

pub fn load(source: &str, raw: &RawOptions, tree: TreeOptions) -> anyhow::Result<Scene> {
    let options = SceneOptions {
        n: tree.n,
        brick: tree.brick,
        levels: tree.levels,
        seed: tree.seed,
    };
    if raw.grid.is_some() && !gigavox_store::source::is_vdb(Path::new(source)) {
        return Err(user(format!(
            "--grid chooses a grid of an OpenVDB (.vdb) file; {source:?} is not one"
        )));
    }
    let procedural = match (&raw.brick_file, source) {
        (Some(path), "fractal") => {
            let bytes = std::fs::read(path)
                .map_err(|e| user(format!("cannot read {}: {e}", path.display())))?;
            Some(
                scenes::fractal_from_brick(&bytes, options)
                    .map_err(|e| user(format!("--brick-file {}: {e}", path.display())))?,
            )
        }
        (Some(_), _) => return Err(user("--brick-file is for the fractal scene".into())),
        (None, _) => scenes::procedural(source, options).map_err(user)?,
    };
    if let Some(scene) = procedural {
        return Ok(scene);
    }
    gigavox_store::producer::location::check_scheme(source)?;
    let scene = match source {
        store if is_store(store) => load_store(store)?,
        path if gigavox_store::source::is_vdb(Path::new(path)) => {
            load_vdb(Path::new(path), raw, tree)?
        }
        path => load_raw(Path::new(path), raw, tree)?,
    };
    Ok(scene)
}

/// `scene` repeated on a `grid` (`--instance`): bricks equal in every copy are produced once.
pub fn instanced(scene: Scene, grid: [u32; 3]) -> anyhow::Result<Scene> {
    let producer = InstanceProducer::new(scene.producer, grid)
        .map_err(|e| user(format!("--instance: {e}")))?;
    Ok(Scene {
        producer: Arc::new(producer),
        ..scene
    })
}

/// Whether `name` is one of the built-in [`SCENES`].
pub fn is_scene(name: &str) -> bool {
    SCENES.iter().any(|(n, _)| *n == name)
}

/// The built-in scene `name` with its own N and M and the fewest levels whose finest level has at least
/// `resolution` voxels per axis (or exactly `tree.levels`): what `convert` samples.
pub fn load_covering(name: &str, tree: TreeOptions, resolution: u64) -> anyhow::Result<Scene> {
    let raw = RawOptions {
        dims: None,
        dtype: None,
        spacing: [1.0; 3],
        big_endian: false,
        brick_file: None,
        grid: None,
    };
    if tree.levels.is_some() {
        return load(name, &raw, tree);
    }
    // Some scenes refuse very shallow trees (the noise needs room for its octaves): try deeper ones.
    let mut last = None;
    for levels in 1..=16 {
        match load(
            name,
            &raw,
            TreeOptions {
                levels: Some(levels),
                ..tree
            },
        ) {
            Ok(scene) if scene.producer.info().tree.virtual_resolution() >= resolution => {
                return Ok(scene);
            }
            Ok(_) => {}
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| {
        user(format!(
            "no tree of the {name} scene reaches {resolution} voxels per axis"
        ))
    }))
}

/// A URL, or a folder holding an OME-Zarr root (`zarr.json`).
fn is_store(source: &str) -> bool {
    source.starts_with("http://")
        || source.starts_with("https://")
        || Path::new(source).join("zarr.json").is_file()
}

fn load_store(location: &str) -> anyhow::Result<Scene> {
    let store = gigavox_store::StoreProducer::open(location)?;
    let look = Look::of_store(store.data_range(), store.info().value_range);
    Ok(Scene {
        producer: Arc::new(store),
        look,
    })
}

/// An OpenVDB grid, read whole into a dense producer with `convert`'s tree defaults, so the file and its
/// store render the same image (level sets as the depth inside their surface).
fn load_vdb(path: &Path, raw: &RawOptions, tree: TreeOptions) -> anyhow::Result<Scene> {
    let options = gigavox_store::source::RawOptions {
        spacing: (raw.spacing != [1.0; 3]).then_some(raw.spacing),
        ..Default::default()
    };
    let reader = gigavox_store::source::open_grid(path, &options, raw.grid.as_deref())?;
    let scene = gigavox_store::source::dense::scene(
        reader,
        tree.n.unwrap_or(2),
        tree.brick.unwrap_or(DEFAULT_BRICK_SIZE),
        path.display().to_string(),
    )?;
    Ok(scene)
}

fn load_raw(path: &Path, raw: &RawOptions, tree: TreeOptions) -> anyhow::Result<Scene> {
    if !path.exists() {
        let names: Vec<&str> = SCENES.iter().map(|(n, _)| *n).collect();
        return Err(user(format!(
            "{:?} is neither a built-in scene ({}) nor an existing file",
            path.display().to_string(),
            names.join(", ")
        )));
    }
    let dims = raw.dims.ok_or_else(|| {
        user(format!(
            "{}: a raw volume needs --dims X,Y,Z",
            path.display()
        ))
    })?;
    let dtype_name = raw.dtype.as_deref().ok_or_else(|| {
        user(format!(
            "{}: a raw volume needs --dtype u8|u16|i16|f32",
            path.display()
        ))
    })?;
    let dtype = DType::parse(dtype_name).ok_or_else(|| {
        user(format!(
            "unknown --dtype {dtype_name:?} (use u8, u16, i16 or f32)"
        ))
    })?;
    let expected = dims.iter().product::<u64>() * dtype.size_bytes() as u64;
    let actual = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len();
    if actual != expected {
        return Err(user(format!(
            "{}: file has {actual} bytes but --dims {}x{}x{} of {dtype} need {expected}",
            path.display(),
            dims[0],
            dims[1],
            dims[2]
        )));
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let data = decode(&bytes, dtype, raw.big_endian);
    let (lo, hi) = data_range(&data);
    let volume = DenseVolume::new(data, dims, raw.spacing).map_err(|e| user(e.to_string()))?;
    // convert's defaults, so a raw file and its store are the same tree and render the same image.
    let producer = DenseProducer::new(
        volume,
        tree.n.unwrap_or(2),
        tree.brick.unwrap_or(DEFAULT_BRICK_SIZE),
    )
    .map_err(|e| user(e.to_string()))?
    .named(path.display().to_string());
    let default_window = if hi > lo { [lo, hi] } else { [lo, lo + 1.0] };
    Ok(Scene {
        producer: Arc::new(producer),
        look: Look {
            default_tf: "grayscale",
            default_window,
            view_direction: THREE_QUARTER,
        },
    })
}

fn decode(bytes: &[u8], dtype: DType, big_endian: bool) -> DenseData {
    macro_rules! words {
        ($t:ty, $n:expr) => {
            bytes
                .chunks_exact($n)
                .map(|c| {
                    let a: [u8; $n] = c.try_into().expect("chunks_exact yields exact chunks");
                    if big_endian {
                        <$t>::from_be_bytes(a)
                    } else {
                        <$t>::from_le_bytes(a)
                    }
                })
                .collect()
        };
    }
    match dtype {
        DType::U8 => DenseData::U8(bytes.to_vec()),
        DType::U16 => DenseData::U16(words!(u16, 2)),
        DType::I16 => DenseData::I16(words!(i16, 2)),
        DType::F32 => DenseData::F32(words!(f32, 4)),
    }
}

fn data_range(data: &DenseData) -> (f64, f64) {
    fn range<T: Copy + Into<f64>>(v: &[T]) -> (f64, f64) {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
                let x: f64 = x.into();
                if x.is_finite() {
                    (lo.min(x), hi.max(x))
                } else {
                    (lo, hi)
                }
            })
    }
    let (lo, hi) = match data {
        DenseData::U8(v) => range(v),
        DenseData::U16(v) => range(v),
        DenseData::I16(v) => range(v),
        DenseData::F32(v) => range(v),
    };
    if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
}
