//! The fixed suite: which scenes, sizes and repetitions each mode runs. Changing any of it changes what
//! the numbers mean, so it bumps [`SUITE_VERSION`].

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use gigavox::pool::PoolBudget;
use gigavox::producer::Producer;
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::render::transfer::TransferFunction;
use gigavox_store::source::{self, RawOptions, StoredType};
use gigavox_store::{ConvertOptions, NoProgress, StoreProducer};
use glam::Vec3;

use crate::BenchError;

/// Version of the suite's definition (scenes, sizes, runs, settings). Results of different versions are
/// not comparable.
pub const SUITE_VERSION: u32 = 1;

/// Pools every gigavox case gets: large enough that no case of the suite is limited by them (each
/// converges), so cold and warm times measure streaming and rendering, not thrashing.
pub const POOLS: PoolBudget = PoolBudget {
    node_pool_bytes: 32 << 20,
    brick_pool_bytes: 512 << 20,
};

/// The pools of every gigavox case ([`POOLS`]) laid out for `info`'s tree.
pub fn layout(info: &gigavox::volume::VolumeInfo) -> anyhow::Result<gigavox::pool::PoolLayout> {
    Ok(gigavox::pool::PoolLayout::new(
        &info.tree,
        POOLS,
        gigavox::pool::CPU_MAX_TEXTURE_EDGE,
    )?)
}

/// The orbit step of warm frames: one turn in 120 frames, `gigavox render --path orbit`'s default.
pub const ORBIT_FRACTION: f32 = 1.0 / 120.0;

/// Nearly face-on, as `gigavox render sponge` shows it (the through-holes show the background).
const SPONGE_VIEW: Vec3 = Vec3::new(0.42, 0.33, 1.0);
/// The three-quarter view `gigavox render` uses for other volumes.
const THREE_QUARTER: Vec3 = Vec3::new(0.55, 0.45, 0.7);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Full,
    Quick,
    /// The tests' plumbing check: tiny volumes and images, seconds in all.
    Tiny,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Full => "full",
            Mode::Quick => "quick",
            Mode::Tiny => "tiny",
        }
    }

    pub fn sizes(self) -> Vec<(u32, u32)> {
        match self {
            Mode::Full => vec![(512, 512), (1920, 1080)],
            Mode::Quick => vec![(256, 256), (480, 270)],
            Mode::Tiny => vec![(48, 40)],
        }
    }

    /// Runs per case (the issue asks for at least 5 in the real suite).
    pub fn runs(self) -> usize {
        match self {
            Mode::Full => 5,
            Mode::Quick => 3,
            Mode::Tiny => 2,
        }
    }

    /// The size the peers and the shading-off cases run at: the goal is stated at 512×512.
    pub fn peer_size(self) -> (u32, u32) {
        self.sizes()[0]
    }

    /// Frames of the fractal dive (`--gpu-only`), at least 2.
    pub fn dive_frames(self) -> u32 {
        match self {
            Mode::Full => 120,
            Mode::Quick => 40,
            Mode::Tiny => 4,
        }
    }
}

/// How far the fractal dive zooms: `gigavox render --path zoom`'s default.
pub const DIVE_ZOOM: f32 = gigavox::render::camera::DEFAULT_DIVE_ZOOM;

/// How a producer is made, so each cold run can start from a fresh one (a store reopened: its chunk
/// cache starts empty).
#[derive(Debug, Clone)]
pub enum Source {
    Sponge {
        brick: u32,
        depth: u32,
    },
    Noise {
        seed: u64,
        n: u32,
        brick: u32,
        depth: u32,
    },
    Store {
        path: PathBuf,
    },
}

impl Source {
    pub fn producer(&self) -> anyhow::Result<Arc<dyn Producer>> {
        Ok(match self {
            Source::Sponge { brick, depth } => Arc::new(MengerSponge::new(*brick, *depth)?),
            Source::Noise {
                seed,
                n,
                brick,
                depth,
            } => Arc::new(NoiseCloud::new(*seed, *n, *brick, *depth)?),
            Source::Store { path } => Arc::new(StoreProducer::open(&path.display().to_string())?),
        })
    }
}

/// One scene of the suite.
#[derive(Debug, Clone)]
pub struct SceneSpec {
    pub name: &'static str,
    /// What gigavox renders, in words (resolution included).
    pub label: String,
    pub source: Source,
    /// The volume the dense baseline and the peers render.
    pub dense_source: Source,
    pub dense_label: String,
    /// `false` when the dense volume is a coarser version of gigavox's (the sponge: 19683³ cannot be held).
    pub dense_is_same_volume: bool,
    /// Transfer-function preset, and the window in the data's units (`None`: the whole value range).
    pub tf_preset: &'static str,
    pub window: Option<[f64; 2]>,
    pub view_direction: Vec3,
}

impl SceneSpec {
    pub fn transfer_function(&self, scene_size: f32) -> anyhow::Result<TransferFunction> {
        Ok(TransferFunction::preset(self.tf_preset, scene_size)?)
    }
}

/// The procedural scenes of `mode`.
pub fn procedural(mode: Mode) -> Vec<SceneSpec> {
    // Sponge: 27·3⁶ = 19683³ virtual voxels; its dense baseline at 27·3³ = 729³, the largest power of 3
    // whose grid (0.8 GB of u16) and the peers' copies fit this machine's memory.
    let (sponge, sponge_dense) = match mode {
        Mode::Full => ((27, 7), (27, 4)),
        Mode::Quick => ((27, 7), (27, 3)),
        Mode::Tiny => ((9, 3), (9, 3)),
    };
    let noise = match mode {
        Mode::Full => (2, 16, 6),
        Mode::Quick => (2, 16, 5),
        Mode::Tiny => (2, 8, 4),
    };
    let res = |m: u32, n: u32, depth: u32| m as u64 * (n as u64).pow(depth - 1);
    let sponge_res = res(sponge.0, 3, sponge.1);
    let sponge_dense_res = res(sponge_dense.0, 3, sponge_dense.1);
    let noise_res = res(noise.1, noise.0, noise.2);
    let noise_source = Source::Noise {
        seed: 1,
        n: noise.0,
        brick: noise.1,
        depth: noise.2,
    };
    vec![
        SceneSpec {
            name: "sponge",
            label: format!("Menger sponge, {sponge_res}³ virtual"),
            source: Source::Sponge {
                brick: sponge.0,
                depth: sponge.1,
            },
            dense_source: Source::Sponge {
                brick: sponge_dense.0,
                depth: sponge_dense.1,
            },
            dense_label: format!("Menger sponge, {sponge_dense_res}³ dense"),
            dense_is_same_volume: sponge == sponge_dense,
            tf_preset: "sponge",
            window: None,
            view_direction: SPONGE_VIEW,
        },
        SceneSpec {
            name: "noise",
            label: format!("noise cloud, {noise_res}³"),
            source: noise_source.clone(),
            dense_source: noise_source,
            dense_label: format!("noise cloud, {noise_res}³ dense"),
            dense_is_same_volume: true,
            tf_preset: "cloud",
            window: None,
            view_direction: THREE_QUARTER,
        },
    ]
}

/// The CT bunny, converted to a store under `cache_dir` unless it is already there.
pub fn bunny(data_dir: &Path, cache_dir: &Path) -> anyhow::Result<SceneSpec> {
    let raw = data_dir.join("bunny_512x512x361_int16le.raw.zst");
    let store = cache_dir.join("bunny.zarr");
    if !store.join("zarr.json").is_file() {
        std::fs::create_dir_all(cache_dir)
            .with_context(|| format!("cannot create {}", cache_dir.display()))?;
        let options = RawOptions {
            dims: Some([512, 512, 361]),
            dtype: StoredType::parse("int16"),
            spacing: Some([0.337891, 0.337891, 0.5]),
            ..Default::default()
        };
        let reader = source::open(&raw, &options)?;
        // `gigavox convert`'s defaults: N=2, M=32, shards of 4³ chunks, zstd 3.
        let convert = ConvertOptions {
            n: 2,
            brick_size: 32,
            shard: 4,
            zstd_level: 3,
            force: true,
            ..Default::default()
        };
        gigavox_store::convert(reader, &store, &convert, &NoProgress)
            .with_context(|| format!("cannot convert {} to a store", raw.display()))?;
    }
    let source = Source::Store { path: store };
    Ok(SceneSpec {
        name: "bunny",
        label: "CT bunny 512×512×361 (store)".into(),
        source: source.clone(),
        dense_source: source,
        dense_label: "CT bunny 512×512×361 dense".into(),
        dense_is_same_volume: true,
        // CT numbers: air ≈ 0..100, bunny ≳ 1000, −2000 outside the reconstruction circle (clamped to 0).
        tf_preset: "bone",
        window: Some([0.0, 4095.0]),
        view_direction: THREE_QUARTER,
    })
}

/// A store given by the user (`--store`, a folder or URL): the bone preset over its value range, from
/// the three-quarter view.
pub fn store(location: &str) -> SceneSpec {
    let source = Source::Store {
        path: PathBuf::from(location),
    };
    SceneSpec {
        name: "store",
        label: format!("store {location}"),
        source: source.clone(),
        dense_source: source,
        dense_label: format!("store {location}"),
        dense_is_same_volume: true,
        tf_preset: "bone",
        window: None,
        view_direction: THREE_QUARTER,
    }
}

/// The bunny's folder: `--data`, else `../shared/data/bunny` beside the workspace (or the working folder).
pub fn bunny_dir(explicit: Option<&Path>) -> anyhow::Result<Option<PathBuf>> {
    if let Some(dir) = explicit {
        if !dir.join("bunny_512x512x361_int16le.raw.zst").is_file() {
            return Err(BenchError::Input(format!(
                "--data {}: no bunny_512x512x361_int16le.raw.zst there",
                dir.display()
            ))
            .into());
        }
        return Ok(Some(dir.to_path_buf()));
    }
    let candidates = [
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bunny"),
        PathBuf::from("../shared/data/bunny"),
    ];
    Ok(candidates
        .into_iter()
        .find(|d| d.join("bunny_512x512x361_int16le.raw.zst").is_file()))
}
