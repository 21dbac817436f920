//! `gigavox render`: a still image that converges to full detail, or a camera path rendered frame by
//! frame with a per-frame budget (an interactive session in miniature).

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::{Args, ValueEnum};
use gigavox::backend::{Backend, CpuBackend};
use gigavox::cache::{CacheConfig, FrameBudget, ProductionMode};
use gigavox::producer::Producer;
use gigavox::render::View;
use gigavox::session::{Convergence, FrameReport, Session};
use gigavox::volume::VolumeInfo;
use gigavox_gpu::GpuBackend;
use glam::Vec3;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::args;
use crate::error::user;
use crate::output::{self, StatsFile};
use crate::setup::{build_view, load_scene, open_backend, start_render_threads, validate_numbers};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ShadingArg {
    /// Pure emission–absorption: the transfer function's colour glows, nothing is lit.
    None,
    /// A headlight on the bricks' precomputed normals: surfaces (CT bone, isosurfaces).
    Phong,
    /// Single scattering of a directional light with a phase function and cone-traced soft shadows:
    /// clouds, smoke, fog (the transfer function's colour is the albedo).
    Scatter,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PathArg {
    /// Circle the target at the camera's distance and height, one turn over --frames.
    Orbit,
    /// Dive towards --target: the eye's distance to it shrinks exponentially, by --zoom over --frames
    /// (frame i at distance d₀·zoom^(−i/(frames−1))), direction and up unchanged.
    Zoom,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    /// A hardware GPU if there is one, else the CPU.
    Auto,
    /// Any GPU adapter, software ones (lavapipe) included; an error if there is none.
    Gpu,
    /// The multithreaded CPU ray caster.
    Cpu,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EndianArg {
    Little,
    Big,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// What to render: a built-in scene (sponge, noise, sphere, torus), an OME-Zarr store made by
    /// `gigavox convert` (a folder, or an http:// URL: bricks stream as rays ask for them), an OpenVDB
    /// file (.vdb, read whole into memory; see --grid), or a raw volume file (with --dims and --dtype).
    #[arg(default_value = "sponge")]
    pub source: String,

    /// Output PNG (RGBA8, straight alpha). Written under a temporary name and renamed when complete.
    #[arg(short, long, default_value = "gigavox.png")]
    pub output: PathBuf,

    /// Image size.
    #[arg(long, value_parser = args::size, default_value = "512x512")]
    pub size: (u32, u32),

    /// Camera position in world units (default: a three-quarter view framing the whole volume).
    #[arg(long, value_parser = args::vec3, allow_hyphen_values = true)]
    pub eye: Option<Vec3>,
    /// Point the camera looks at (default: the volume's centre).
    #[arg(long, value_parser = args::vec3, allow_hyphen_values = true)]
    pub target: Option<Vec3>,
    /// Up direction.
    #[arg(long, value_parser = args::vec3, default_value = "0,1,0", allow_hyphen_values = true)]
    pub up: Vec3,
    /// Vertical field of view in degrees (perspective).
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    pub fov: f32,
    /// Orthographic projection with this frame width in world units (instead of perspective).
    #[arg(long, value_name = "WIDTH", allow_negative_numbers = true)]
    pub ortho: Option<f32>,

    /// Transfer function: a JSON file {"points": [[value, r, g, b, extinction], ...]} (extinction per
    /// world unit) or a preset: grayscale, sponge, cloud, bone, fire, slab (preset extinctions scale with
    /// the volume's size). Default: the scene's own.
    #[arg(long, value_name = "FILE|PRESET")]
    pub tf: Option<String>,
    /// Window lo,hi in the data's own units mapped onto the transfer function's [0,1] (default: the data's
    /// min/max, or [0,1] for procedural scenes).
    #[arg(long, value_parser = args::pair, value_name = "LO,HI", allow_hyphen_values = true)]
    pub window: Option<[f64; 2]>,
    /// Shading: none (pure emission-absorption), phong (headlight; normals precomputed per brick and
    /// filtered across levels like the values) or scatter (participating media: the transfer function's
    /// colour is the albedo, lit by --light through --phase with shadows cone-traced through the tree).
    #[arg(long, value_enum, default_value = "phong")]
    pub shading: ShadingArg,
    /// The light of --shading scatter: a direction towards it in world space, X,Y,Z, optionally followed
    /// by its colour R,G,B (radiance; 1,1,1 lights an isotropic medium with its albedo). Default: from
    /// over the viewer's right shoulder, white.
    #[arg(long, value_parser = args::light, value_name = "X,Y,Z[,R,G,B]", allow_hyphen_values = true)]
    pub light: Option<gigavox::options::LightSpec>,
    /// The Henyey–Greenstein phase function's asymmetry g in (-1, 1) for --shading scatter: 0 scatters
    /// evenly, > 0 forward (clouds glow against the light), < 0 backward.
    #[arg(long, default_value_t = gigavox::render::light::DEFAULT_PHASE_G, allow_negative_numbers = true)]
    pub phase: f32,
    /// The unshadowed sky light of --shading scatter, as a fraction of the albedo.
    #[arg(long, default_value_t = gigavox::render::light::DEFAULT_AMBIENT, allow_negative_numbers = true)]
    pub ambient: f32,
    /// How strongly the transfer function's colour also emits light of its own under --shading scatter
    /// (fire, glowing gas); 0: it only scatters.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub emission: f32,
    /// The light's angular size in degrees for --shading scatter's shadows, traced as cones through the
    /// tree that read coarser levels as they widen: 0 gives hard shadows (the costliest), wider is
    /// softer and cheaper; "off" turns shadows off.
    #[arg(long, value_parser = args::shadow_cone, value_name = "DEGREES|off",
          default_value = "4")]
    pub shadow_cone: args::ShadowCone,
    /// Level-of-detail bias: scales the pixel's cone, whose width sets the level sampled (voxels of
    /// about √N × bias × cone, blended continuously between levels); smaller is sharper and slower (0.001
    /// forces the finest level).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub lod_bias: f32,
    /// Rays per pixel of a still: after the data has converged, the still is refined with this many
    /// jittered sub-pixel rays per pixel (a fixed low-discrepancy pattern; the image stays
    /// deterministic) and averaged. 1 is a plain one-ray-per-pixel image. Camera paths use 1.
    #[arg(long, default_value_t = gigavox::render::subpixel::DEFAULT_STILL_SPP)]
    pub spp: u32,
    /// Step length in voxels of the level being sampled.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub step: f32,
    /// Perlin-noise detail below the data's finest level (GigaVoxels' noise amplification):
    /// AMPLITUDE[,SCALE[,OCTAVES]]. Rays whose pixels are finer than the finest voxels go on into up to
    /// OCTAVES (default 3) virtual levels, each adding an octave of noise (amplitude halving, period SCALE
    /// finest voxels (default 1) divided by N per octave) where the transfer function is in transition —
    /// air and solid stay as they are. Distant views are unchanged; stills still converge exactly.
    #[arg(long, value_parser = args::amplify, value_name = "A[,SCALE[,OCTAVES]]")]
    pub amplify: Option<gigavox::render::amplify::Amplify>,
    /// Depth of field: the radius of a thin lens in world units (0, the default, is the pinhole camera).
    /// Out-of-focus regions are blurred the GigaVoxels way: a pixel's cone widens by the circle of
    /// confusion 2·A·|t − focus|/focus at distance t, so rays read the coarser mip levels it covers, at no
    /// extra cost. Stills with --spp > 1 also spread their rays over the lens, so the converged image is a
    /// thin-lens image.
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        value_name = "A"
    )]
    pub aperture: f32,
    /// Focus distance along the view direction in world units, with --aperture (default: the distance
    /// from the eye to the target).
    #[arg(long, allow_negative_numbers = true, value_name = "D")]
    pub focus: Option<f32>,
    /// Background colour r,g,b,a in [0,1] (default transparent black).
    #[arg(long, value_parser = args::rgba, value_name = "R,G,B,A")]
    pub background: Option<[f32; 4]>,
    /// Rays stop once this opaque.
    #[arg(long, default_value_t = 0.99, allow_negative_numbers = true)]
    pub termination: f32,

    /// Also write a depth image (16-bit grayscale PNG: distance of the first point reaching
    /// --depth-opacity, scaled between the volume's nearest and farthest points; white = nothing).
    #[arg(long, value_name = "FILE")]
    pub depth: Option<PathBuf>,
    /// Opacity at which the depth image records a ray's distance.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub depth_opacity: f32,
    /// Write statistics (time, rays, samples, nodes visited per level, bricks produced, cache counters)
    /// as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub stats: Option<PathBuf>,

    /// Raw volume dims X,Y,Z (x fastest).
    #[arg(long, value_parser = args::dims, value_name = "X,Y,Z")]
    pub dims: Option<[u64; 3]>,
    /// Raw volume element type: u8, u16, i16 or f32.
    #[arg(long)]
    pub dtype: Option<String>,
    /// Raw volume voxel spacing in world units (e.g. mm).
    #[arg(long, value_parser = args::spacing, default_value = "1,1,1", value_name = "SX,SY,SZ")]
    pub spacing: [f64; 3],
    /// Raw volume byte order.
    #[arg(long, value_enum, default_value = "little")]
    pub endian: EndianArg,
    /// OpenVDB files: the grid to render (default: `density`, else the first scalar grid; `gigavox
    /// info FILE.vdb` lists them). Fog volumes render as density; level sets as a solid (the depth
    /// inside the surface, zero outside).
    #[arg(long, value_name = "NAME")]
    pub grid: Option<String>,

    /// Tree branching factor N (2: octree, 3: 27-tree). Default: 3 for the sponge, else 2.
    #[arg(long)]
    pub n: Option<u32>,
    /// Brick edge M in voxels (without border). Default: 27 for the sponge, 16 for the other scenes, 32
    /// for raw volumes (as `gigavox convert`, so a raw file and its store are the same tree). A store
    /// keeps the tree it was converted with.
    #[arg(long)]
    pub brick: Option<u32>,
    /// Tree depth of procedural scenes (virtual resolution M·N^(levels−1)); the fractal takes 1 to 21
    /// (81·3^20 voxels per axis).
    #[arg(long)]
    pub levels: Option<u32>,
    /// The fractal scene's 81³ brick: raw, x fastest, u8 (531441 bytes) or u16 little-endian (1062882
    /// bytes), normalised by the type's range. Default: the level-4 Menger sponge.
    #[arg(long, value_name = "FILE")]
    pub brick_file: Option<PathBuf>,
    /// Repeat the source A·B·C times on a grid (each copy padded to its tree's cube; see README).
    /// Bricks equal in every copy are produced once and shared.
    #[arg(long, value_parser = args::grid, value_name = "AxBxC")]
    pub instance: Option<[u32; 3]>,
    /// Zoom factor of --path zoom over its frames (> 1 dives in).
    #[arg(long, default_value_t = gigavox::render::camera::DEFAULT_DIVE_ZOOM)]
    pub zoom: f32,
    /// Seed of the noise scene.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,

    /// Node pool capacity (fixed; independent of the data size).
    #[arg(long, value_parser = args::bytes, default_value = "16MiB")]
    pub node_pool: u64,
    /// Brick pool capacity (fixed; independent of the data size).
    #[arg(long, value_parser = args::bytes, default_value = "256MiB")]
    pub brick_pool: u64,
    /// Most passes a still image may take to converge. Each pass continues only the rays that stopped
    /// where data was missing, so small pools take many cheap passes.
    #[arg(long, default_value_t = 100_000)]
    pub max_passes: u32,
    /// Write every pass of a still image into this folder (pass_000.png, …).
    #[arg(long, value_name = "DIR")]
    pub progressive: Option<PathBuf>,

    /// Render a camera path instead of a still: frames into --out-dir plus frames.csv.
    #[arg(long, value_enum)]
    pub path: Option<PathArg>,
    /// Frames of the camera path.
    #[arg(long, default_value_t = 120)]
    pub frames: u32,
    /// Folder for the camera path's frames and frames.csv.
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// Bricks produced per frame on a camera path (the per-frame budget).
    #[arg(long, default_value_t = 256)]
    pub budget_bricks: usize,
    /// Node tiles produced per frame on a camera path.
    #[arg(long, default_value_t = 256)]
    pub budget_tiles: usize,
    /// Producer threads on a camera path (production is asynchronous there: frames never wait).
    #[arg(long, default_value_t = 2)]
    pub producer_threads: usize,
    /// Simulate a slow disk or network: every brick takes this many milliseconds longer to produce (to
    /// watch the rays stream in `view` or on a camera path; frames never wait for it).
    #[arg(long, value_name = "MS", default_value_t = 0)]
    pub producer_latency: u64,

    /// Where rays are cast: auto (a hardware GPU if present, else the CPU), gpu (any adapter, lavapipe
    /// included) or cpu. The chosen device is printed.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendArg,

    /// Rendering threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(a: RenderArgs) -> anyhow::Result<()> {
    start_render_threads(a.threads)?;
    validate_numbers(&a)?;
    check_outputs(&a)?;
    let scene = load_scene(&a)?;
    let info = scene.producer.info().clone();
    let view = build_view(&a, &info, &scene)?;
    let (gpu, layout) = open_backend(&a, &info)?;
    if a.path.is_none() {
        layout
            .check_still_minimum(&info.tree)
            .map_err(|e| user(e.to_string()))?;
    }
    match gpu {
        Some(device) => {
            let backend =
                GpuBackend::new(info.clone(), layout, &device).map_err(|e| user(e.to_string()))?;
            drive(&a, scene.producer, backend, &view, &info)
        }
        None => drive(
            &a,
            scene.producer,
            CpuBackend::new(info.clone(), layout),
            &view,
            &info,
        ),
    }
}

/// Renders what `a` asks for with `backend`.
fn drive<B: Backend>(
    a: &RenderArgs,
    producer: Arc<dyn Producer>,
    backend: B,
    view: &View,
    info: &VolumeInfo,
) -> anyhow::Result<()> {
    let layout = *backend.layout();
    eprintln!(
        "gigavox: {} — {} voxels, {}; {} backend; pools {} tiles, {} bricks",
        info.name,
        info.dims.map(|d| d.to_string()).join("×"),
        info.tree,
        backend.description(),
        layout.tiles,
        layout.slots()
    );
    match a.path {
        None => still(a, producer, backend, view, info),
        Some(path) => camera_path(a, path, producer, backend, view),
    }
}

/// Every output the command will write can be written: checked before any work, so a typo in a path is a
/// one-line user error instead of a failure after the whole render.
fn check_outputs(a: &RenderArgs) -> anyhow::Result<()> {
    if a.path.is_none() {
        output::check_file_writable("-o", &a.output).map_err(user)?;
    }
    for (flag, file) in [("--depth", &a.depth), ("--stats", &a.stats)] {
        if let Some(file) = file {
            output::check_file_writable(flag, file).map_err(user)?;
        }
    }
    for (flag, dir) in [("--out-dir", &a.out_dir), ("--progressive", &a.progressive)] {
        if let Some(dir) = dir {
            output::check_dir_writable(flag, dir).map_err(user)?;
        }
    }
    Ok(())
}

fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {msg} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})",
        )
        .expect("static template is valid")
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

fn still<B: Backend>(
    a: &RenderArgs,
    producer: Arc<dyn Producer>,
    backend: B,
    view: &View,
    info: &VolumeInfo,
) -> anyhow::Result<()> {
    let config = CacheConfig {
        budget: FrameBudget::UNLIMITED,
        mode: ProductionMode::Deterministic,
    };
    let mut session = Session::new(producer, backend, config)?;
    if let Some(dir) = &a.progressive {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let read_before = output::bytes_read_so_far();
    // Resumed rays finish pixel by pixel: the bar counts finished rays (all sub-pixel positions). A
    // backend whose rays cannot resume re-renders every pixel per pass: its bar counts passes.
    let resumes = session.backend().resumes_rays();
    let rays_total = u64::from(view.width) * u64::from(view.height) * u64::from(view.settings.spp);
    let bar = if resumes {
        progress_bar(rays_total, "converging")
    } else {
        progress_bar(a.max_passes as u64, "converging")
    };
    let mut pass_error = None;
    let mut bricks_per_pass = Vec::new();
    let result = session.render_still(view, a.max_passes, |report: &FrameReport| {
        if resumes {
            bar.inc(
                report
                    .render
                    .rays
                    .saturating_sub(report.render.rays_stopped),
            );
        } else {
            bar.inc(1);
        }
        bar.set_message(format!(
            "pass {}: {} rays waiting for {} requests",
            report.frame, report.render.rays_stopped, report.decision.actionable
        ));
        bricks_per_pass.push(report.cache.bricks_produced);
        if let Some(dir) = &a.progressive {
            let path = dir.join(format!("pass_{:03}.png", report.frame));
            if let Err(e) = output::write_png(&path, &report.image) {
                pass_error.get_or_insert(e);
            }
        }
    })?;
    bar.finish_and_clear();
    if let Some(e) = pass_error {
        return Err(e);
    }
    output::write_png(&a.output, &result.image)?;
    let depth_range = match &a.depth {
        Some(path) => Some(output::write_depth(path, &result.image, view, info)?),
        None => None,
    };
    let stats = {
        let mut stats = StatsFile::of_still(info, view, &result, &session, bricks_per_pass);
        stats.output = Some(a.output.display().to_string());
        stats.depth_range = depth_range;
        stats.bytes_read = read_before
            .zip(output::bytes_read_so_far())
            .map(|(a, b)| b.saturating_sub(a));
        stats.peak_rss_bytes = gigavox_store::writer::peak_rss_bytes();
        stats
    };
    let verdict = match result.convergence {
        Convergence::Converged => "converged".to_string(),
        Convergence::PoolTooSmall => "stopped: the brick or node pool is smaller than this view's working set (coarser data shown)".to_string(),
        Convergence::PassLimit => format!("stopped at --max-passes {} with requests left", a.max_passes),
    };
    eprintln!(
        "gigavox: wrote {} ({}x{}) in {:.2} s, {} passes, {} spp, {verdict}; rendering {:.1} ms, {:.2} Mrays/s, {:.1} Msamples/s; {} bricks produced ({} again after eviction)",
        a.output.display(),
        view.width,
        view.height,
        result.seconds,
        result.passes,
        result.spp,
        stats.rendered.seconds * 1e3,
        stats.rays_per_second / 1e6,
        stats.samples_per_second / 1e6,
        result.cache.bricks_produced,
        result.cache.bricks_reproduced
    );
    if let Some(path) = &a.stats {
        output::write_json(path, &stats)?;
    }
    Ok(())
}

fn camera_path<B: Backend>(
    a: &RenderArgs,
    path: PathArg,
    producer: Arc<dyn Producer>,
    backend: B,
    view: &View,
) -> anyhow::Result<()> {
    let dir = a
        .out_dir
        .as_ref()
        .expect("validated: --path needs --out-dir");
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let config = CacheConfig {
        budget: FrameBudget {
            max_bricks: a.budget_bricks.max(1),
            max_tiles: a.budget_tiles.max(1),
            max_time: None,
        },
        mode: ProductionMode::Async {
            workers: a.producer_threads.max(1),
        },
    };
    let mut session = Session::new(producer, backend, config)?;
    let bar = progress_bar(
        a.frames as u64,
        match path {
            PathArg::Orbit => "orbit",
            PathArg::Zoom => "zoom",
        },
    );
    let mut rows = Vec::with_capacity(a.frames as usize);
    let start = std::time::Instant::now();
    for i in 0..a.frames {
        let mut v = view.clone();
        v.camera = match path {
            PathArg::Orbit => {
                gigavox::render::camera::orbit(&view.camera, i as f32 / a.frames as f32)
            }
            PathArg::Zoom => gigavox::render::camera::dive(
                &view.camera,
                a.zoom,
                i as f32 / (a.frames.max(2) - 1) as f32,
            ),
        };
        let report = session.frame(&v)?;
        output::write_png(&dir.join(format!("frame_{i:04}.png")), &report.image)?;
        rows.push(output::FrameRow::from_report(
            i,
            &report,
            start.elapsed().as_secs_f64(),
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    output::write_frames_csv(&dir.join("frames.csv"), &rows)?;
    let times: Vec<f64> = rows.iter().map(|r| r.seconds).collect();
    eprintln!(
        "gigavox: wrote {} frames and frames.csv to {}; median frame {:.1} ms",
        a.frames,
        dir.display(),
        output::median(&times) * 1e3
    );
    // Wait for producers to finish so nothing is left running behind the process.
    session.cache_mut().wait_for_pending();
    Ok(())
}
