//! # gigavox-bench
//!
//! `gigavox bench`: a fixed, versioned benchmark suite (see `suite`). The CLI's `bench` command is
//! [`BenchArgs`] and [`run`]; the web viewer's benchmark stays with the CLI (`cargo bench -p gigavox-cli
//! --bench web_page`) because it drives the `gigavox` binary it builds.
//!
//! For every scene and image size it times, in the same process and run:
//! - gigavox *cold*: a converged still from a fresh session (and a fresh producer: a store is reopened, so
//!   its chunk cache is empty; the OS page cache is not dropped), `runs` times;
//! - gigavox *warm*: single interactive frames along an orbit (one turn in 120 frames) with the pools
//!   already populated by the cold run, one pass each as a session renders them;
//! - the *dense* baseline: `render_dense` over the full-resolution grid (built once, not timed);
//! - the *peers* (VTK, `vdb_render`), when installed, on the same grid, camera, size and transfer function.
//!
//! It writes `bench.json` (every number), `bench.md` (the table), images and montages into `--out`, and
//! BENCHMARKS.md with a chart when asked. Nothing is asserted about speed: the suite reports.

mod grid;
mod measure;
mod peers;
mod quality;
mod report;
mod suite;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use gigavox::backend::{Backend, CpuBackend};
use gigavox::cache::{CacheConfig, CacheStats};
use gigavox::pool::PoolLayout;
use gigavox::producer::Producer;
use gigavox::render::camera::Camera;
use gigavox::render::dense::render_dense;
use gigavox::render::transfer::{TfTables, Window};
use gigavox::render::{Image, RenderSettings, RenderStats, Shading, View};
use gigavox::session::{Convergence, FrameReport, Session};
use gigavox::volume::VolumeInfo;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};

use gigavox_viewer::files as output;
use grid::DenseGrid;
use measure::{Machine, Timing};
use suite::{Mode, SceneSpec};

/// What the suite refuses: one line on what the user gave (a flag, a file), for the CLI to print and
/// exit 2 with.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("{0}")]
    Input(String),
}

/// Most passes a still may take; every case of the suite converges well within it.
const MAX_PASSES: u32 = 100_000;

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Folder for bench.json, bench.md, the images and montages (created if absent).
    #[arg(long, default_value = "bench-results")]
    pub out: PathBuf,
    /// A one-minute smoke version: smaller images and volumes, 3 runs per case.
    #[arg(long)]
    pub quick: bool,
    /// Test-only: tiny volumes and images, 2 runs (checks the plumbing in seconds).
    #[arg(long, hide = true)]
    pub tiny: bool,
    /// Folder holding the CT bunny (default: ../shared/data/bunny); the bunny is skipped with a note when
    /// it is absent.
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Where the bunny's store is converted to once and reused (default: OUT/cache).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    /// Folder of the peer scripts (default: the peers folder of the gigavox-bench crate, crates/gigavox-bench/peers).
    #[arg(long, value_name = "DIR")]
    pub peers_dir: Option<PathBuf>,
    /// Do not run the peers (VTK, vdb_render) even where installed.
    #[arg(long)]
    pub no_peers: bool,
    /// Do not time the GPU backend even where an adapter exists (it runs at the peers' image size, with
    /// shading; on lavapipe it shares the CPU's cores).
    #[arg(long)]
    pub no_gpu: bool,
    /// Only the GPU backend's cases, at every image size of the suite, and the fractal dive into the
    /// sponge (no CPU, dense or peer cases): the suite for a machine with a real GPU (`bench/gpu.sh`).
    /// Fails without a GPU adapter.
    #[arg(long, conflicts_with = "no_gpu")]
    pub gpu_only: bool,
    /// Also time this store (a folder or URL) as the scene "store", cold and warm: `bench/gpu.sh` gives it
    /// a 2048³ one. Only with --gpu-only (a dense baseline of it would not fit in memory).
    #[arg(long, value_name = "STORE", requires = "gpu_only")]
    pub store: Option<String>,
    /// Only these scenes (comma-separated: sponge, noise, bunny).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Option<Vec<String>>,
    /// Also write the suite's report as Markdown (and its chart PNG beside it) from the results, for
    /// BENCHMARKS.md's suite section; a file that `gigavox bench` did not write is refused.
    #[arg(long, value_name = "PATH")]
    pub write_benchmarks: Option<PathBuf>,
    /// Do not run anything: regenerate --write-benchmarks from this existing bench.json.
    #[arg(long, value_name = "BENCH.json", requires = "write_benchmarks")]
    pub from: Option<PathBuf>,
}

/// Everything a run measured: `bench.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchFile {
    pub suite: String,
    pub suite_version: u32,
    pub mode: String,
    pub command: String,
    pub date: String,
    pub machine: Machine,
    pub runs_per_case: usize,
    pub cases: Vec<Case>,
    pub peers: Vec<peers::PeerResult>,
    pub agreement: Agreement,
    /// Skipped parts and caveats, in words.
    pub notes: Vec<String>,
}

/// One measured configuration.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Case {
    pub scene: String,
    /// The volume this case rendered, in words.
    pub volume: String,
    pub width: u32,
    pub height: u32,
    /// `cpu`, `gpu` or `dense`.
    pub backend: String,
    /// `cold` (first converged still), `warm` (orbit stills, pools populated), `dive` (interactive
    /// frames of the fractal dive from a fresh session) or `none` (dense).
    pub cache: String,
    /// `phong` or `none`.
    pub shading: String,
    pub runs: usize,
    pub ms_per_frame: Timing,
    pub rays_per_s: f64,
    pub samples_per_s: f64,
    /// Median passes to converge (1 for dense).
    pub passes: f64,
    /// Median bricks produced per run and per second of the run.
    pub bricks_produced: f64,
    pub bricks_produced_per_s: f64,
    /// Median bytes read through system calls per run (store files) and written to the pools.
    pub bytes_read: f64,
    pub bytes_uploaded: f64,
    /// VmHWM over the case (reset before it where the kernel allows).
    pub peak_memory_bytes: u64,
    /// How the still ended (`converged` unless the pools were too small or passes ran out).
    pub convergence: String,
    /// Dense baseline's median ms for the same scene, size and shading, and gigavox's speed-up over it.
    pub dense_ms: Option<f64>,
    pub speedup_vs_dense: Option<f64>,
    /// For cold stills and the dense baseline at the peers' size: mean |difference| (8-bit RGB over
    /// black) from the same view rendered with 4×4 samples per pixel by the same renderer
    /// ([`quality`]; the GPU's reference is the CPU's, the same algorithm).
    #[serde(default)]
    pub error_vs_reference: Option<f64>,
}

/// The oracle check: dense and gigavox images of one small case with the level of detail forced finest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Agreement {
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub lod_bias: f32,
    /// Fraction of 8-bit channels within `tolerance` of the dense image.
    pub within_fraction: f64,
    pub tolerance: u8,
    pub worst_difference: u8,
    /// `within_fraction ≥ 0.995`.
    pub passed: bool,
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    if let Some(from) = &args.from {
        let text = std::fs::read_to_string(from)
            .map_err(|e| BenchError::Input(format!("cannot read {}: {e}", from.display())))?;
        let file: BenchFile = serde_json::from_str(&text).map_err(|e| {
            BenchError::Input(format!("{} is not a bench.json: {e}", from.display()))
        })?;
        let path = args
            .write_benchmarks
            .as_deref()
            .context("--from requires --write-benchmarks")?;
        report::write_benchmarks(&file, path)?;
        eprintln!("gigavox: wrote {}", path.display());
        return Ok(());
    }
    let mode = match (args.tiny, args.quick) {
        (true, _) => Mode::Tiny,
        (false, true) => Mode::Quick,
        (false, false) => Mode::Full,
    };
    let wanted = |name: &str| {
        args.scenes
            .as_ref()
            .is_none_or(|s| s.iter().any(|w| w == name))
    };
    if let Some(list) = &args.scenes
        && let Some(bad) = list
            .iter()
            .find(|s| !["sponge", "noise", "bunny"].contains(&s.as_str()))
    {
        return Err(BenchError::Input(format!(
            "--scenes: unknown scene {bad:?} (use sponge, noise, bunny)"
        ))
        .into());
    }
    std::fs::create_dir_all(args.out.join("images"))
        .map_err(|e| BenchError::Input(format!("cannot create {}: {e}", args.out.display())))?;
    let started = Instant::now();
    let mut notes = Vec::new();

    let mut scenes: Vec<SceneSpec> = suite::procedural(mode)
        .into_iter()
        .filter(|s| wanted(s.name))
        .collect();
    if wanted("bunny") {
        match (mode, suite::bunny_dir(args.data.as_deref())?) {
            (Mode::Tiny, _) => notes.push("bunny: skipped in --tiny (a 94 M-voxel volume)".into()),
            (_, None) => notes
                .push("bunny: skipped, ../shared/data/bunny not found (give --data DIR)".into()),
            (_, Some(dir)) => {
                let cache = args
                    .cache_dir
                    .clone()
                    .unwrap_or_else(|| args.out.join("cache"));
                eprintln!("gigavox bench: bunny store in {}", cache.display());
                scenes.push(suite::bunny(&dir, &cache)?);
            }
        }
    }
    if let Some(store) = &args.store {
        scenes.push(suite::store(store));
    }
    let peers_dir = args.peers_dir.clone().unwrap_or_else(peers::default_dir);
    let peer_list = if args.gpu_only {
        notes.push("GPU cases only (--gpu-only): no CPU, dense or peer cases".into());
        Vec::new()
    } else if args.no_peers {
        notes.push("peers: not run (--no-peers)".into());
        Vec::new()
    } else {
        peers::available(&peers_dir, &mut notes)
    };

    let sizes = mode.sizes();
    // Per scene and size: 2 for the gigavox cases, 1 for the dense baseline (not with --gpu-only); then
    // the peers; and the agreement check.
    let per_size = if args.gpu_only { 2 } else { 3 };
    let steps =
        scenes.len() as u64 * (sizes.len() as u64 * per_size + 1 + peer_list.len() as u64) + 1;
    let bar = ProgressBar::with_draw_target(Some(steps), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:30}] {pos}/{len} {elapsed_precise} {msg}")
            .expect("static template is valid")
            .progress_chars("=> "),
    );

    bar.set_message("agreement check");
    let agreement = agreement_check()?;
    bar.inc(1);

    let runs = mode.runs();
    let gpu = if args.no_gpu {
        notes.push("GPU backend: not run (--no-gpu)".into());
        None
    } else {
        match gigavox_gpu::GpuDevice::new(gigavox_gpu::AdapterPreference::Any) {
            Ok(device) => Some(device),
            Err(e) if args.gpu_only => {
                return Err(BenchError::Input(format!("--gpu-only: no GPU adapter ({e})")).into());
            }
            Err(e) => {
                notes.push(format!("GPU backend: not run ({e})"));
                None
            }
        }
    };
    let mut cases = Vec::new();
    let mut peer_results = Vec::new();
    // The view the peers render: the GPU backend and the equal-quality column are measured there too.
    let beside_peers = |view: &View, shading: Shading| {
        (view.width, view.height) == mode.peer_size() && shading == Shading::Phong
    };
    for scene in &scenes {
        let producer = scene.source.producer()?;
        let info = producer.info().clone();
        drop(producer);
        let views: Vec<(View, Shading)> = sizes
            .iter()
            .flat_map(|&size| {
                let mut shadings = vec![Shading::Phong];
                if size == mode.peer_size() && !args.gpu_only {
                    shadings.push(Shading::None);
                }
                shadings.into_iter().map(move |s| (size, s))
            })
            .map(|(size, shading)| Ok((scene_view(scene, &info, size, shading)?, shading)))
            .collect::<anyhow::Result<_>>()?;

        for (view, shading) in &views {
            bar.set_message(format!(
                "{} {}x{} cpu {} cold+warm",
                scene.name,
                view.width,
                view.height,
                shading_name(*shading)
            ));
            // The reference of the peers' view: gigavox's still of it with 4×4 samples per pixel.
            let at_peer_size = beside_peers(view, *shading);
            let reference = if at_peer_size && !args.gpu_only {
                bar.set_message(format!(
                    "{} {}x{} cpu reference (4×4 samples per pixel)",
                    scene.name, view.width, view.height
                ));
                Some(reference_still(scene, &info, view)?)
            } else {
                None
            };
            if !args.gpu_only {
                let (cold, warm, image) =
                    gigavox_cases(scene, &info, view, runs, |info, layout| {
                        Ok(CpuBackend::new(info, layout))
                    })?;
                output::write_png(&image_path(&args.out, scene, view, "cpu", *shading), &image)?;
                let mut cold = cold.with("cpu");
                cold.error_vs_reference = reference.as_ref().and_then(|r| image_error(&image, r));
                cases.push(cold);
                cases.push(warm.with("cpu"));
            }
            if let Some(device) = gpu.as_ref().filter(|_| args.gpu_only || at_peer_size) {
                bar.set_message(format!(
                    "{} {}x{} gpu cold+warm",
                    scene.name, view.width, view.height
                ));
                let (cold, warm, image) =
                    gigavox_cases(scene, &info, view, runs, |info, layout| {
                        Ok(gigavox_gpu::GpuBackend::new(info, layout, device)?)
                    })?;
                output::write_png(&image_path(&args.out, scene, view, "gpu", *shading), &image)?;
                let mut cold = cold.with("gpu");
                cold.error_vs_reference = reference.as_ref().and_then(|r| image_error(&image, r));
                cases.push(cold);
                cases.push(warm.with("gpu"));
                if args.gpu_only && scene.name == "sponge" {
                    bar.set_message(format!(
                        "{} {}x{} gpu dive",
                        scene.name, view.width, view.height
                    ));
                    let dive = dive_case(scene, &info, view, mode, |info, layout| {
                        Ok(gigavox_gpu::GpuBackend::new(info, layout, device)?)
                    })?;
                    cases.push(dive.with("gpu"));
                }
            }
            if *shading == Shading::Phong {
                bar.inc(2);
            }
        }

        if args.gpu_only {
            continue;
        }
        bar.set_message(format!("{}: building the dense grid", scene.name));
        let dense_producer = scene.dense_source.producer()?;
        let dense_info = dense_producer.info().clone();
        let grid = DenseGrid::of(&*dense_producer)?;
        drop(dense_producer);
        for (view, shading) in &views {
            bar.set_message(format!(
                "{} {}x{} dense {}",
                scene.name,
                view.width,
                view.height,
                shading_name(*shading)
            ));
            let dense_view = View {
                window: scene_window(scene, &dense_info)?,
                ..view.clone()
            };
            let (mut case, image) = dense_case(scene, &grid, &dense_view, runs);
            output::write_png(
                &image_path(&args.out, scene, view, "dense", *shading),
                &image,
            )?;
            if beside_peers(view, *shading) {
                bar.set_message(format!(
                    "{} {}x{} dense reference (4×4 samples per pixel)",
                    scene.name, view.width, view.height
                ));
                let (reference, _) = render_dense(&grid, &supersampled(&dense_view));
                case.error_vs_reference = image_error(&image, &reference);
            }
            for c in cases.iter_mut().filter(|c| {
                c.scene == scene.name
                    && (c.width, c.height) == (view.width, view.height)
                    && c.shading == shading_name(*shading)
            }) {
                c.dense_ms = Some(case.ms_per_frame.median_ms);
                c.speedup_vs_dense = Some(case.ms_per_frame.median_ms / c.ms_per_frame.median_ms);
            }
            cases.push(case);
            if *shading == Shading::Phong {
                bar.inc(1);
            }
        }

        if !peer_list.is_empty() {
            let size = mode.peer_size();
            let view = &views
                .iter()
                .find(|(v, s)| (v.width, v.height) == size && *s == Shading::Phong)
                .context("the peer size is one of the suite's sizes")?
                .0;
            let dir = args.out.join("peers").join(scene.name);
            let spec = peers::Spec::new(scene, &grid, &dense_info, view, &dir, runs)?;
            grid.write_raw(&dir.join("volume.raw"))?;
            for peer in &peer_list {
                bar.set_message(format!(
                    "{} {}x{} {}",
                    scene.name, size.0, size.1, peer.name
                ));
                let mut result = peers::run(peer, &spec, &dir);
                result.compare_with(&cases);
                peer_results.push(result);
                bar.inc(1);
            }
            // The raw copy is large (0.2–0.8 GB) and can be rebuilt; the images stay.
            let _ = std::fs::remove_file(dir.join("volume.raw"));
            report::montage(&args.out, scene, view, &peer_results)?;
        }
        drop(grid);
    }
    bar.finish_and_clear();

    if !scenes.iter().all(|s| s.dense_is_same_volume) {
        notes.push(
            "sponge: gigavox renders the 19683³ virtual sponge; the dense baseline and the peers render \
             the 729³ sponge (27·3³: a dense 19683³ grid would need 15 TB), so its ratio compares \
             different volumes of the same look"
                .into(),
        );
    }
    notes.push(format!(
        "gigavox cold = fresh session and producer per run; warm = single interactive frames along an orbit \
         ({} of a turn apart) with the pools populated; dense = render_dense over the full-resolution \
         grid (building the grid is not timed); whole suite took {:.0} s",
        fraction_text(suite::ORBIT_FRACTION),
        started.elapsed().as_secs_f64()
    ));
    let file = BenchFile {
        suite: "gigavox-bench".into(),
        suite_version: suite::SUITE_VERSION,
        mode: mode.name().into(),
        command: command_line(),
        date: measure::utc_now(),
        machine: Machine::describe(gpu.as_ref().map(|d| d.description())),
        runs_per_case: runs,
        cases,
        peers: peer_results,
        agreement,
        notes,
    };
    output::write_json(&args.out.join("bench.json"), &file)?;
    let table = report::markdown(&file);
    output::write_atomically(&args.out.join("bench.md"), |tmp| {
        std::fs::write(tmp, &table).context("cannot write bench.md")
    })?;
    println!("{table}");
    if let Some(path) = &args.write_benchmarks {
        report::write_benchmarks(&file, path)?;
    }
    eprintln!(
        "gigavox bench: wrote {} in {:.0} s",
        args.out.join("bench.json").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn fraction_text(f: f32) -> String {
    format!("1/{:.0}", 1.0 / f)
}

fn command_line() -> String {
    let args: Vec<String> = std::env::args().skip(1).collect();
    format!("gigavox {}", args.join(" "))
}

pub fn shading_name(s: Shading) -> &'static str {
    match s {
        Shading::None => "none",
        Shading::Phong => "phong",
        Shading::Scatter => "scatter",
    }
}

fn image_path(out: &Path, scene: &SceneSpec, view: &View, who: &str, shading: Shading) -> PathBuf {
    out.join("images").join(format!(
        "{}_{}x{}_{who}_{}.png",
        scene.name,
        view.width,
        view.height,
        shading_name(shading)
    ))
}

fn scene_window(scene: &SceneSpec, info: &VolumeInfo) -> anyhow::Result<Window> {
    Ok(match scene.window {
        Some([lo, hi]) => Window::new(info.value_range, lo, hi)?,
        None => Window::IDENTITY,
    })
}

/// The suite's view of `scene`: the default framing from the scene's direction, the scene's transfer
/// function, the renderer's default settings (step ½ voxel, lod bias 1, termination 0.99).
pub fn scene_view(
    scene: &SceneSpec,
    info: &VolumeInfo,
    (width, height): (u32, u32),
    shading: Shading,
) -> anyhow::Result<View> {
    let extent = info.world_extent();
    let tf = scene.transfer_function(extent.max_element())?;
    Ok(View {
        camera: Camera::framing_from(extent, scene.view_direction),
        width,
        height,
        tf: Arc::new(TfTables::new(&tf)),
        window: scene_window(scene, info)?,
        settings: RenderSettings {
            shading,
            ..Default::default()
        },
    })
}

/// A case without its backend name yet.
struct Measured(Case);

impl Measured {
    fn with(mut self, backend: &str) -> Case {
        self.0.backend = backend.into();
        self.0
    }
}

/// Per-run counters, summarised by median into a [`Case`].
#[derive(Default)]
struct RunCounters {
    ms: Vec<f64>,
    rays: Vec<f64>,
    samples: Vec<f64>,
    passes: Vec<f64>,
    bricks: Vec<f64>,
    bytes_read: Vec<f64>,
    bytes_uploaded: Vec<f64>,
    convergence: Vec<Convergence>,
}

impl RunCounters {
    fn push(&mut self, seconds: f64, render: &RenderStats, passes: u32, cache: &CacheStats) {
        self.ms.push(seconds * 1e3);
        self.rays.push(render.rays as f64);
        self.samples.push(render.samples as f64);
        self.passes.push(passes as f64);
        self.bricks.push(cache.bricks_produced as f64);
        self.bytes_uploaded.push(cache.bytes_uploaded as f64);
    }

    /// Times one interactive frame of `session` at `view` and records it (one pass, its bytes read).
    fn push_frame<B: Backend>(
        &mut self,
        session: &mut Session<B>,
        view: &View,
    ) -> anyhow::Result<FrameReport> {
        let read0 = measure::bytes_read();
        let start = Instant::now();
        let frame = session.frame(view)?;
        self.push(
            start.elapsed().as_secs_f64(),
            &frame.render,
            1,
            &frame.cache,
        );
        self.bytes_read
            .push(measure::bytes_read().saturating_sub(read0) as f64);
        Ok(frame)
    }

    fn case(self, scene: &SceneSpec, volume: &str, view: &View, cache: &str) -> Case {
        let med = |v: &[f64]| {
            let mut s = v.to_vec();
            s.sort_by(f64::total_cmp);
            measure::median(&s)
        };
        let seconds: f64 = self.ms.iter().sum::<f64>() / 1e3;
        let per_s = |v: &[f64]| v.iter().sum::<f64>() / seconds.max(1e-9);
        let convergence = if self.convergence.is_empty() {
            "converged".to_string()
        } else if self
            .convergence
            .iter()
            .all(|c| *c == Convergence::Converged)
        {
            "converged".into()
        } else {
            format!("{:?}", self.convergence)
        };
        Case {
            scene: scene.name.into(),
            volume: volume.into(),
            width: view.width,
            height: view.height,
            backend: String::new(),
            cache: cache.into(),
            shading: shading_name(view.settings.shading).into(),
            runs: self.ms.len(),
            rays_per_s: per_s(&self.rays),
            samples_per_s: per_s(&self.samples),
            passes: med(&self.passes),
            bricks_produced: med(&self.bricks),
            bricks_produced_per_s: per_s(&self.bricks),
            bytes_read: med(&self.bytes_read),
            bytes_uploaded: med(&self.bytes_uploaded),
            peak_memory_bytes: measure::peak_memory(),
            convergence,
            ms_per_frame: Timing::of(self.ms),
            dense_ms: None,
            speedup_vs_dense: None,
            error_vs_reference: None,
        }
    }
}

/// Cold and warm cases of one scene and view on the backend `make` builds; returns the cold image.
fn gigavox_cases<B: Backend>(
    scene: &SceneSpec,
    info: &VolumeInfo,
    view: &View,
    runs: usize,
    make: impl Fn(VolumeInfo, PoolLayout) -> anyhow::Result<B>,
) -> anyhow::Result<(Measured, Measured, Image)> {
    let layout = suite::layout(info)?;
    measure::reset_peak_memory();
    let mut cold = RunCounters::default();
    let mut last = None;
    for _ in 0..runs {
        let read0 = measure::bytes_read();
        let start = Instant::now();
        let producer: Arc<dyn Producer> = scene.source.producer()?;
        let mut session = Session::new(
            producer,
            make(info.clone(), layout)?,
            CacheConfig::default(),
        )?;
        let mut rays = RenderStats::default();
        let still = session.render_still(view, MAX_PASSES, |r| rays.merge(&r.render))?;
        let seconds = start.elapsed().as_secs_f64();
        cold.push(seconds, &rays, still.passes, &still.cache);
        cold.bytes_read
            .push(measure::bytes_read().saturating_sub(read0) as f64);
        cold.convergence.push(still.convergence);
        last = Some((session, still.image));
    }
    let (mut session, image) = last.context("at least one run")?;
    let cold = cold.case(scene, &scene.label, view, "cold");

    measure::reset_peak_memory();
    let mut warm = RunCounters::default();
    for k in 1..=runs {
        let mut v = view.clone();
        v.camera = gigavox::render::camera::orbit(&view.camera, k as f32 * suite::ORBIT_FRACTION);
        // One frame per orbit step, as an interactive session renders it: the pools are warm, and what
        // the small camera move asks for is produced for the next frame.
        let frame = warm.push_frame(&mut session, &v)?;
        warm.convergence.push(if frame.decision.actionable == 0 {
            Convergence::Converged
        } else {
            Convergence::PassLimit
        });
    }
    let warm = warm.case(scene, &scene.label, view, "warm");
    Ok((Measured(cold), Measured(warm), image))
}

/// The fractal dive: a fresh session's interactive frames along `gigavox render --path zoom`'s path into
/// the scene (`camera::dive` by [`suite::DIVE_ZOOM`] over the mode's dive frames), one frame each as
/// the viewer renders them, never waiting for production; ms per frame over all of them.
fn dive_case<B: Backend>(
    scene: &SceneSpec,
    info: &VolumeInfo,
    view: &View,
    mode: Mode,
    make: impl Fn(VolumeInfo, PoolLayout) -> anyhow::Result<B>,
) -> anyhow::Result<Measured> {
    let layout = suite::layout(info)?;
    measure::reset_peak_memory();
    let producer: Arc<dyn Producer> = scene.source.producer()?;
    let mut session = Session::new(
        producer,
        make(info.clone(), layout)?,
        CacheConfig::default(),
    )?;
    let frames = mode.dive_frames();
    let mut counters = RunCounters::default();
    for i in 0..frames {
        let mut v = view.clone();
        v.camera = gigavox::render::camera::dive(
            &view.camera,
            suite::DIVE_ZOOM,
            i as f32 / (frames - 1) as f32,
        );
        counters.push_frame(&mut session, &v)?;
    }
    Ok(Measured(counters.case(
        scene,
        &format!("{}, dive ×{}", scene.label, suite::DIVE_ZOOM),
        view,
        "dive",
    )))
}

/// `view` with [`quality::SUPERSAMPLE`]² times the pixels: its reference.
fn supersampled(view: &View) -> View {
    View {
        width: view.width * quality::SUPERSAMPLE,
        height: view.height * quality::SUPERSAMPLE,
        ..view.clone()
    }
}

/// gigavox's converged CPU still of `view` with 4×4 samples per pixel ([`supersampled`]).
fn reference_still(scene: &SceneSpec, info: &VolumeInfo, view: &View) -> anyhow::Result<Image> {
    let layout = suite::layout(info)?;
    let producer: Arc<dyn Producer> = scene.source.producer()?;
    let mut session = Session::new(
        producer,
        CpuBackend::new(info.clone(), layout),
        CacheConfig::default(),
    )?;
    Ok(session
        .render_still(&supersampled(view), MAX_PASSES, |_| {})?
        .image)
}

/// [`quality::error_vs_reference`] of two rendered images.
fn image_error(image: &Image, reference: &Image) -> Option<f64> {
    quality::error_vs_reference(
        &image.to_rgba8(),
        image.width,
        image.height,
        &reference.to_rgba8(),
    )
}

/// The dense baseline: `runs` renders of the same view over the prebuilt grid.
fn dense_case(scene: &SceneSpec, grid: &DenseGrid, view: &View, runs: usize) -> (Case, Image) {
    measure::reset_peak_memory();
    let mut counters = RunCounters::default();
    let mut image = None;
    for _ in 0..runs {
        let start = Instant::now();
        let (img, stats) = render_dense(grid, view);
        counters.push(
            start.elapsed().as_secs_f64(),
            &stats,
            1,
            &CacheStats::default(),
        );
        counters.bytes_read.push(0.0);
        image = Some(img);
    }
    let case = Measured(counters.case(scene, &scene.dense_label, view, "none")).with("dense");
    let image = image.unwrap_or_else(|| Image {
        width: view.width,
        height: view.height,
        rgba: Vec::new(),
        depth: Vec::new(),
    });
    (case, image)
}

/// The oracle tolerance on a small noise cloud (64³, N=2, M=8) at 64×56 with Phong shading and the level
/// of detail forced to the finest level: both renderers then take the same samples.
fn agreement_check() -> anyhow::Result<Agreement> {
    let scene = SceneSpec {
        name: "noise",
        label: "noise cloud, 64³".into(),
        source: suite::Source::Noise {
            seed: 7,
            n: 2,
            brick: 8,
            depth: 4,
        },
        dense_source: suite::Source::Noise {
            seed: 7,
            n: 2,
            brick: 8,
            depth: 4,
        },
        dense_label: "noise cloud, 64³ dense".into(),
        dense_is_same_volume: true,
        tf_preset: "cloud",
        window: None,
        view_direction: glam::Vec3::new(0.55, 0.45, 0.7),
    };
    let producer = scene.source.producer()?;
    let info = producer.info().clone();
    let mut view = scene_view(&scene, &info, (64, 56), Shading::Phong)?;
    let lod_bias = 1e-4;
    view.settings.lod_bias = lod_bias;
    let layout = suite::layout(&info)?;
    let grid = DenseGrid::of(&*producer)?;
    let mut session = Session::new(
        producer,
        CpuBackend::new(info.clone(), layout),
        CacheConfig::default(),
    )?;
    let still = session.render_still(&view, MAX_PASSES, |_| {})?;
    let (dense, _) = render_dense(&grid, &view);
    let tolerance = 1;
    let (within_fraction, worst_difference) = still.image.compare_rgba8(&dense, tolerance);
    Ok(Agreement {
        scene: scene.label,
        width: view.width,
        height: view.height,
        lod_bias,
        within_fraction,
        tolerance,
        worst_difference,
        passed: within_fraction >= 0.995 && still.convergence == Convergence::Converged,
    })
}
