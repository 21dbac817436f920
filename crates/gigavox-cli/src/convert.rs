//! `gigavox convert`: any supported volume → a gigavox OME-Zarr store.

use std::io::IsTerminal;
use std::path::PathBuf;

use gigavox::mip::DType;
use gigavox_store::source::procedural::ProducerReader;
use gigavox_store::source::{self, Endian, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, Progress};
use indicatif::{ProgressBar, ProgressStyle};

use crate::error::user;
use crate::scene::{self, TreeOptions};

/// Parses `A,B,C` (or `AxBxC`) into three values.
fn triple<T: std::str::FromStr>(s: &str) -> Result<[T; 3], String> {
    let parts: Vec<&str> = s.split([',', 'x']).map(str::trim).collect();
    let values: Vec<T> = parts
        .iter()
        .map(|p| p.parse::<T>().map_err(|_| format!("{p:?} is not a number")))
        .collect::<Result<_, _>>()?;
    values
        .try_into()
        .map_err(|_| format!("expected three values like 512,512,361, got {s:?}"))
}

fn parse_dims(s: &str) -> Result<[usize; 3], String> {
    triple(s)
}

fn parse_spacing(s: &str) -> Result<[f64; 3], String> {
    triple(s)
}

fn parse_dtype(s: &str) -> Result<StoredType, String> {
    StoredType::parse(s).ok_or_else(|| format!("unknown sample type {s:?} (u8, u16, i16, f32, …)"))
}

fn parse_endian(s: &str) -> Result<Endian, String> {
    Endian::parse(s).ok_or_else(|| format!("endian must be little or big, got {s:?}"))
}

#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// Input volume: raw (.raw, .raw.gz, .raw.zst), .nrrd/.nhdr, .nii/.nii.gz, .npy, .tif (multipage),
    /// .vdb (OpenVDB: one float or double grid, see --grid), or a folder (DICOM series, TIFF slices, OME-Zarr). Or a built-in procedural scene — sponge,
    /// noise, sphere, torus (as `render` shows them) — streamed out of its producer: give --dims (and
    /// optionally --dtype, default u16, and --seed). The store's voxels are the scene's finest-level
    /// voxels, the scene's tree (its own N and M) being the shallowest whose finest level has at least
    /// max(--dims) voxels per axis — 16·2^k for noise, sphere and torus, 27·3^k for the sponge — cropped
    /// to --dims from the origin (so --dims 256,256,256 is the whole noise cube; unit-cube spacing
    /// unless --spacing). u16 and i16 keep the scene's voxels exactly.
    pub input: PathBuf,
    /// Output store folder (conventionally NAME.zarr).
    pub output: PathBuf,
    /// Raw input and procedural scenes: voxels per axis, X,Y,Z (x fastest in the file).
    #[arg(long, value_parser = parse_dims)]
    pub dims: Option<[usize; 3]>,
    /// Raw input: sample type (u8, u16, i16, f32; i8 is widened to i16). Procedural scenes: u8, u16
    /// (default), i16 or f32.
    #[arg(long, value_parser = parse_dtype)]
    pub dtype: Option<StoredType>,
    /// Raw input only: byte order of multi-byte samples.
    #[arg(long, value_parser = parse_endian, default_value = "little")]
    pub endian: Endian,
    /// Voxel size per axis, SX,SY,SZ (overrides the file's own spacing; raw default 1,1,1).
    #[arg(long, value_parser = parse_spacing)]
    pub spacing: Option<[f64; 3]>,
    /// Tree branching factor N: each level is reduced by N per axis (2 = octree).
    #[arg(long, default_value_t = 2)]
    pub n: u32,
    /// Brick edge M in voxels, also the chunk edge. 32 keeps the 1-voxel border overhead at 20%,
    /// makes 64 KiB (u16) chunks that suit HTTP range reads, and is the renderer's default for raw
    /// volumes, so a raw file and its store render the same image.
    #[arg(long, default_value_t = gigavox::producer::dense::DEFAULT_BRICK_SIZE)]
    pub brick: u32,
    /// zstd compression level of every chunk (1 fastest … 22 smallest).
    #[arg(long, default_value_t = 3)]
    pub compression: i32,
    /// Chunks per shard edge: each shard file holds SHARD³ chunks. Memory is about
    /// BRICK·SHARD planes of the input.
    #[arg(long, default_value_t = 4)]
    pub shard: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Replace the output if it exists.
    #[arg(long)]
    pub force: bool,
    /// OpenVDB input: the grid to convert (default: `density`, else the first scalar grid; `gigavox
    /// info FILE.vdb` lists them). Its active bounding box is the volume, inactive voxels and tiles
    /// keep their stored values (the background), level sets become the depth inside the surface.
    #[arg(long, value_name = "NAME")]
    pub grid: Option<String>,
    /// Seed of the noise scene (as `render --seed`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The unit of the spacing, written on the store's axes so viewers show real sizes (napari, OME
    /// tools): an OME-Zarr unit name (millimeter, micrometer, nanometer, …) or its symbol (mm, um, nm).
    /// Overrides the input's own (NIfTI, NRRD and DICOM headers give one; raw files do not).
    #[arg(long, value_parser = parse_unit)]
    pub unit: Option<&'static str>,
    /// The display window LO,HI in data units, written as the store's `omero` channel window (the
    /// contrast limits napari and other OME-Zarr viewers open it with). Default: the data's 0.5th and
    /// 99.5th percentiles.
    #[arg(long, value_parser = gigavox::options::parse::pair, allow_hyphen_values = true)]
    pub window: Option<[f64; 2]>,
}

fn parse_unit(s: &str) -> Result<&'static str, String> {
    gigavox_store::layout::space_unit(s).ok_or_else(|| {
        format!(
            "unknown unit {s:?}: use an OME-Zarr unit of length ({}) or mm, um, nm",
            gigavox_store::layout::SPACE_UNITS.join(", ")
        )
    })
}

/// A progress bar with ETA on a terminal; nothing otherwise.
struct Bar(ProgressBar);

impl Progress for Bar {
    fn start(&self, total: u64) {
        self.0.set_length(total);
    }
    fn advance(&self, planes: u64) {
        self.0.inc(planes);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// The reader of a built-in scene: its finest level, streamed out of the producer.
fn procedural(name: &str, args: &ConvertArgs) -> anyhow::Result<Box<dyn source::SlabReader>> {
    let dims = args.dims.ok_or_else(|| {
        user(format!(
            "convert {name}: a procedural scene needs --dims X,Y,Z (e.g. 256,256,256)"
        ))
    })?;
    let dtype = match args.dtype.unwrap_or(StoredType::U16) {
        StoredType::U8 => DType::U8,
        StoredType::U16 => DType::U16,
        StoredType::I16 => DType::I16,
        StoredType::F32 => DType::F32,
        other => {
            return Err(user(format!(
                "convert {name}: --dtype {other:?} is not one of u8, u16, i16, f32"
            )));
        }
    };
    let resolution = dims.iter().copied().max().unwrap_or(1) as u64;
    let tree = TreeOptions {
        n: None,
        brick: None,
        levels: None,
        seed: args.seed,
    };
    let scene = scene::load_covering(name, tree, resolution)?;
    let reader = ProducerReader::new(scene.producer, dims, dtype, args.spacing)?;
    Ok(Box::new(reader))
}

pub fn run(args: ConvertArgs) -> anyhow::Result<()> {
    let raw = RawOptions {
        dims: args.dims,
        dtype: args.dtype,
        endian: args.endian,
        spacing: args.spacing,
    };
    let reader = match args.input.to_str() {
        Some(name) if scene::is_scene(name) => procedural(name, &args)?,
        _ => source::open_grid(&args.input, &raw, args.grid.as_deref())?,
    };
    let options = ConvertOptions {
        n: args.n,
        brick_size: args.brick,
        shard: args.shard,
        zstd_level: args.compression,
        threads: args.threads,
        force: args.force,
        name: None,
        unit: args.unit.map(str::to_owned),
        window: args.window,
    };
    let bar = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(0);
        if let Ok(style) = ProgressStyle::with_template(
            "{bar:40} {pos}/{len} slices, {elapsed} elapsed, ETA {eta}",
        ) {
            bar.set_style(style);
        }
        bar
    } else {
        ProgressBar::hidden()
    };
    let s = gigavox_store::convert(reader, &args.output, &options, &Bar(bar))?;
    let a = &s.attrs;
    println!(
        "wrote {}: {}x{}x{} {} spacing {:?}, {} levels ({}), data range [{}, {}]",
        s.output.display(),
        a.dims[0],
        a.dims[1],
        a.dims[2],
        a.dtype,
        a.spacing,
        a.levels,
        s.tree,
        a.data_range[0],
        a.data_range[1]
    );
    println!(
        "{:.1} MB on disk in {:.1} s, peak memory {}",
        s.bytes_on_disk as f64 / 1e6,
        s.seconds,
        s.peak_rss_bytes
            .map(|b| format!("{:.0} MB", b as f64 / 1e6))
            .unwrap_or_else(|| "unknown".into())
    );
    Ok(())
}
