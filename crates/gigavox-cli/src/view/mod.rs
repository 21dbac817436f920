//! `gigavox view`: the interactive viewer. The same sources and options as `render`, in a window: the
//! session runs on a render thread ([`worker`]) with a per-frame budget and asynchronous producers, so
//! frames never wait and neither does the window (see [`gigavox_viewer::refine`] for the resolution and convergence
//! rule); the HUD shows the cache live; a panel edits the
//! transfer function; scripts, `--exit-when-converged`, `--screenshot` and `--record` run it unattended.
//!
//! The volume image is rendered at `--size` (the full resolution; the screenshot's size) and drawn scaled
//! to fit the window.

mod app;
mod command_line;
mod script;
mod worker;

use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::Arc;

use clap::Args;
use gigavox::backend::{Backend, CpuBackend};
use gigavox::cache::{CacheConfig, FrameBudget, ProductionMode};
use gigavox::producer::Producer;
use gigavox::session::Session;
use gigavox_gpu::GpuBackend;
use gigavox_viewer::{histogram, tf_editor};

use crate::error::user;
use crate::render::RenderArgs;
use crate::setup;

#[derive(Debug, Args)]
pub struct ViewArgs {
    #[command(flatten)]
    pub render: RenderArgs,

    /// Play timed camera moves and key presses: a JSON list such as
    /// [{"at_frame": 0, "orbit": [30, 0]}, {"at_frame": 10, "zoom": 1.2}, {"at_frame": 12, "pan": [0.1, 0]},
    /// {"at_frame": 20, "key": "S"}] (orbit: yaw, pitch in degrees; pan: fractions of the view height;
    /// zoom: factor, > 1 closer; keys R, S, C, H); frames count the frames rendered.
    #[arg(long, value_name = "FILE.json")]
    pub script: Option<PathBuf>,
    /// Close the window once the script has played and the view has converged (full resolution, every
    /// sub-pixel sample of --spp complete).
    #[arg(long)]
    pub exit_when_converged: bool,
    /// Write the volume view (full resolution, the best image so far) to this PNG on exit. The S key
    /// writes to -o/--output.
    #[arg(long, value_name = "FILE.png")]
    pub screenshot: Option<PathBuf>,
    /// Write per-frame statistics (the columns of `render --path`'s frames.csv) to this file on exit.
    #[arg(long, value_name = "FILE.csv")]
    pub record: Option<PathBuf>,
    /// On exit, write the final view as JSON: camera (eye, target, up, fov or ortho), window, transfer
    /// function and the `gigavox render` command that renders it (how `gigavox.view()` in Python gets
    /// the camera back).
    #[arg(long, value_name = "FILE.json")]
    pub camera_out: Option<PathBuf>,
    /// Frame rate to hold while the camera moves, by lowering the resolution (down to 1/8 per axis).
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub target_fps: f32,
    /// Close the window after this many rendered frames.
    #[arg(long)]
    pub max_frames: Option<u32>,
}

pub fn run(a: ViewArgs) -> anyhow::Result<()> {
    let r = &a.render;
    if r.path.is_some() || r.progressive.is_some() || r.depth.is_some() || r.stats.is_some() {
        return Err(user(
            "--path, --progressive, --depth and --stats are `gigavox render` options; `view` takes \
             --script, --screenshot and --record"
                .into(),
        ));
    }
    if !(a.target_fps > 0.0 && a.target_fps.is_finite()) {
        return Err(user(format!(
            "--target-fps must be positive and finite (got {})",
            a.target_fps
        )));
    }
    if a.max_frames == Some(0) {
        return Err(user("--max-frames must be at least 1".into()));
    }
    setup::start_render_threads(r.threads)?;
    setup::validate_numbers(r)?;
    let script = match &a.script {
        Some(path) => script::load(path)?,
        None => script::Script::default(),
    };
    let scene = setup::load_scene(r)?;
    let info = scene.producer.info().clone();
    let view = setup::build_view(r, &info, &scene)?;
    let tf = setup::resolve_tf(r.tf.as_deref(), &info, &scene)?;
    let tf_spec = Some(
        r.tf.clone()
            .unwrap_or_else(|| scene.look.default_tf.to_string()),
    );
    let editor = tf_editor::TfEditor::new(
        tf,
        tf_spec,
        r.window.unwrap_or(scene.look.default_window),
        info.value_range,
        info.world_extent().max_element(),
        histogram::ValueSample::of(&*scene.producer),
    );
    let (gpu, layout) = setup::open_backend(r, &info)?;
    check_display()?;
    let setup = app::Setup {
        view,
        tf: editor,
        script,
        exit_when_converged: a.exit_when_converged,
        screenshot: a.screenshot.clone(),
        record: a.record.clone(),
        camera_out: a.camera_out.clone(),
        snapshot: r.output.clone(),
        target_fps: a.target_fps,
        max_frames: a.max_frames,
        print_camera_on_exit: a.script.is_some() || a.exit_when_converged || a.max_frames.is_some(),
        args: command_line::own_view_args(),
    };
    let config = CacheConfig {
        budget: FrameBudget {
            max_bricks: r.budget_bricks.max(1),
            max_tiles: r.budget_tiles.max(1),
            max_time: None,
        },
        mode: ProductionMode::Async {
            workers: r.producer_threads.max(1),
        },
    };
    match gpu {
        Some(device) => {
            let backend =
                GpuBackend::new(info.clone(), layout, &device).map_err(|e| user(e.to_string()))?;
            open(scene.producer, backend, config, setup, &info.name)
        }
        None => open(
            scene.producer,
            CpuBackend::new(info.clone(), layout),
            config,
            setup,
            &info.name,
        ),
    }
}

/// The window needs a display server; say so in one line instead of letting the toolkit fail.
fn check_display() -> anyhow::Result<()> {
    let set = |name: &str| std::env::var_os(name).is_some_and(|v| !v.is_empty());
    if set("DISPLAY") || set("WAYLAND_DISPLAY") {
        Ok(())
    } else {
        Err(user(
            "no display: neither DISPLAY nor WAYLAND_DISPLAY is set, so `gigavox view` cannot open a \
             window; use `gigavox render` for images without one"
                .into(),
        ))
    }
}

fn open<B: Backend + Send + 'static>(
    producer: Arc<dyn Producer>,
    backend: B,
    config: CacheConfig,
    setup: app::Setup,
    name: &str,
) -> anyhow::Result<()> {
    let session = Session::new(producer, backend, config)?;
    eprintln!(
        "gigavox: viewing {name} on {}; H for help",
        session.backend().description()
    );
    let (w, h) = (setup.view.width as f32, setup.view.height as f32);
    let outcome = Rc::new(RefCell::new(app::Outcome::default()));
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title(format!("gigavox view — {name}"))
            .with_inner_size([
                (w + 340.0).clamp(640.0, 1600.0),
                (h + 40.0).clamp(700.0, 1000.0),
            ]),
        ..Default::default()
    };
    let app_outcome = outcome.clone();
    eframe::run_native(
        "gigavox view",
        options,
        Box::new(move |cc| {
            let app = app::ViewerApp::new(session, setup, app_outcome, cc.egui_ctx.clone())
                .map_err(|e| e.to_string())?;
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open a window: {e}"))?;
    let error = outcome.borrow_mut().error.take();
    match error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
