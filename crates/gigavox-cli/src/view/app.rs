//! The eframe application: input → camera, orders to the render worker (which owns the session), the
//! image texture, panels. The window's frame loop never waits for the worker except to write a
//! screenshot that has no full-resolution image yet, and on exit.

use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;

use eframe::egui;
use gigavox::backend::Backend;
use gigavox::pool::PoolLayout;
use gigavox::render::View;
use gigavox::render::camera::Camera;
use gigavox::render::light::Lighting;
use gigavox::session::Session;

use super::command_line;
use super::script::{Action, Key, Script};
use super::worker::{CacheState, RenderWorker, Rendered, Reply};
use crate::output::{self, FrameRow};
use gigavox_viewer::controller::{Arrival, Controller};
use gigavox_viewer::hud::{Hud, HudState};
use gigavox_viewer::lighting::LightPanel;
use gigavox_viewer::navigation;
use gigavox_viewer::pointer::{self, PrimaryDrag};
use gigavox_viewer::tf_editor::TfEditor;
use gigavox_viewer::volume_image::VolumeImage;

/// What the run leaves behind, read after the window closes.
#[derive(Debug, Default)]
pub struct Outcome {
    pub error: Option<anyhow::Error>,
}

/// The view the user ended with, as `--camera-out` writes it.
#[derive(Debug, serde::Serialize)]
struct FinalView {
    camera: Camera,
    window: [f64; 2],
    /// The transfer function's preset or file; `None` when it was edited and not saved.
    tf: Option<String>,
    render_command: String,
}

/// Everything the viewer was started with besides the session.
#[derive(Debug)]
pub struct Setup {
    pub view: View,
    pub tf: TfEditor,
    pub script: Script,
    pub exit_when_converged: bool,
    pub screenshot: Option<PathBuf>,
    pub record: Option<PathBuf>,
    /// Where the final view is written as JSON on exit ([`FinalView`]).
    pub camera_out: Option<PathBuf>,
    /// Where the S key writes.
    pub snapshot: PathBuf,
    pub target_fps: f32,
    pub max_frames: Option<u32>,
    /// Print the final camera as a `gigavox render` command on exit (unattended runs).
    pub print_camera_on_exit: bool,
    pub args: Vec<String>,
}

pub struct ViewerApp {
    worker: RenderWorker,
    layout: PoolLayout,
    /// The cache after the latest frame.
    cache: CacheState,
    /// Counts the changes of the view (camera, transfer function); a frame ordered under an older count
    /// arrives stale.
    setup: Setup,
    backend: String,
    /// The view from here on: its camera, what to render next, what arrived; `base()` is `setup.view`,
    /// where it started.
    controller: Controller,
    hud: Hud,
    /// The light's controls (shown under `--shading scatter`).
    light_panel: LightPanel,
    image: VolumeImage,
    rows: Vec<FrameRow>,
    frame: u32,
    last_pass_nr: Option<u64>,
    show_help: bool,
    exiting: bool,
    finished: bool,
    outcome: Rc<RefCell<Outcome>>,
    last_size: (u32, u32),
    /// Fly mode (F): WASD/QE move, left drag looks around.
    flying: bool,
    /// Diagonal of the volume's world box, for the fly speed's bounds.
    diagonal: f32,
    /// A frame arrived since the texture was last updated.
    fresh_image: bool,
}

const HELP: &str = "left drag: orbit · right/middle drag: pan · wheel: zoom towards the cursor\n\
F: fly mode — W/S forward/back, A/D left/right, E/Q up/down, left drag looks around; the speed is the\n\
distance to the nearest data in view per second (F again: back to orbiting)\n\
--shading scatter: Shift+left drag moves the light about the target (the camera stays); the panel sets\n\
its phase, ambient, emission and shadow cone\n\
R: reset camera · C: print the camera as a `gigavox render` command\n\
S: screenshot (full resolution; in fly mode S moves back, the panel's button still works)\n\
H or ?: this help · Esc: quit";

impl ViewerApp {
    pub fn new<B: Backend + Send + 'static>(
        session: Session<B>,
        setup: Setup,
        outcome: Rc<RefCell<Outcome>>,
        ctx: egui::Context,
    ) -> anyhow::Result<Self> {
        let backend = session.backend().description();
        let session_diagonal = session.cache().volume().world_extent().length();
        let layout = *session.cache().layout();
        let controller = Controller::new(setup.view.clone(), setup.target_fps);
        let light_panel = LightPanel::new(*controller.lighting());
        Ok(Self {
            worker: RenderWorker::spawn(session, ctx)?,
            layout,
            cache: CacheState::default(),
            backend,
            controller,
            hud: Hud::default(),
            light_panel,
            image: VolumeImage::default(),
            rows: Vec::new(),
            frame: 0,
            last_pass_nr: None,
            show_help: false,
            exiting: false,
            finished: false,
            outcome,
            last_size: (setup.view.width, setup.view.height),
            flying: false,
            diagonal: session_diagonal,
            fresh_image: false,
            setup,
        })
    }

    fn fail(&self, e: anyhow::Error) {
        self.outcome.borrow_mut().error.get_or_insert(e);
    }

    fn render_command(&self) -> String {
        let settings = &self.controller.base().settings;
        command_line::render_command(
            &self.setup.args,
            self.controller.camera(),
            self.setup.tf.window(),
            self.setup.tf.spec(),
            self.controller
                .scatters()
                .then_some(self.controller.lighting()),
            (settings.aperture, settings.focus),
        )
    }

    fn move_camera(&mut self, camera: Camera) {
        if self.controller.move_camera(camera) {
            self.worker.set_generation(self.controller.generation());
        }
    }

    fn set_lighting(&mut self, lighting: Lighting) {
        if self.controller.set_lighting(lighting) {
            self.worker.set_generation(self.controller.generation());
        }
    }

    /// The view changed otherwise: the refiner starts over, and frames ordered before arrive stale.
    fn invalidate(&mut self) {
        self.controller.invalidate();
        self.worker.set_generation(self.controller.generation());
    }

    fn press(&mut self, key: Key) {
        match key {
            Key::Reset => self.move_camera(self.controller.base().camera),
            Key::CopyCamera => println!("{}", self.render_command()),
            Key::Help => self.show_help = !self.show_help,
            Key::Fly => self.flying = !self.flying,
            Key::Screenshot => {
                let path = self.setup.snapshot.clone();
                match self.write_screenshot(&path) {
                    Ok(()) => eprintln!("gigavox: wrote {}", path.display()),
                    Err(e) => eprintln!("gigavox: error: {e:#}"),
                }
            }
        }
    }

    fn apply(&mut self, action: Action) {
        match action {
            Action::Orbit([yaw, pitch]) => {
                self.move_camera(navigation::orbit(self.controller.camera(), yaw, pitch))
            }
            Action::Pan([dx, dy]) => {
                self.move_camera(navigation::pan(self.controller.camera(), dx, dy))
            }
            Action::Zoom(f) => self.move_camera(navigation::zoom(self.controller.camera(), f)),
            Action::Fly(by) => self.move_camera(navigation::fly(self.controller.camera(), by)),
            Action::Look([yaw, pitch]) => {
                self.move_camera(navigation::look(self.controller.camera(), yaw, pitch))
            }
            Action::Key(k) => self.press(k),
        }
    }

    /// The right panel: the transfer-function editor, the light's controls (`--shading scatter`), the
    /// camera and screenshot buttons, the HUD.
    fn side_panel(&mut self, ui: &mut egui::Ui, ctx: &egui::Context, tf_changed: &mut bool) {
        *tf_changed |= self.setup.tf.ui(ui);
        ui.separator();
        if self.controller.scatters() {
            let mut lighting = *self.controller.lighting();
            if self.light_panel.ui(ui, &mut lighting) {
                self.set_lighting(lighting);
            }
            ui.separator();
        }
        // The lens is part of the view like the transfer function: a change invalidates it.
        *tf_changed |= gigavox_viewer::lens::ui(ui, &mut self.controller);
        ui.separator();
        if ui.button("Copy camera as `gigavox render`").clicked() {
            let line = self.render_command();
            println!("{line}");
            ctx.copy_text(line);
        }
        if ui.button("Screenshot").clicked() {
            self.press(Key::Screenshot);
        }
        ui.separator();
        let state = HudState {
            backend: &self.backend,
            scale: self.last_size.0 as f32 / self.controller.base().width as f32,
            moving_scale: self.controller.refiner().scale(),
            width: self.last_size.0,
            height: self.last_size.1,
            layout: &self.layout,
            cache: &self.cache,
            status: &self.status(),
        };
        self.hud.ui(ui, &state);
    }

    /// Where the volume image is drawn in `area`: the full resolution's aspect, fitted and centred.
    fn image_rect(&self, area: egui::Rect) -> egui::Rect {
        let full = self.controller.base();
        pointer::fit_image(area, full.width, full.height)
    }

    /// Writes the converged view (after the order at work, which may converge it); if it has not
    /// converged, renders the view as it is now.
    fn write_screenshot(&mut self, path: &std::path::Path) -> anyhow::Result<()> {
        while let Some(done) = self.worker.wait() {
            self.take(done);
        }
        if let Some(image) = self.controller.refiner().converged_image() {
            return output::write_png(path, image);
        }
        let image = self
            .worker
            .render_now(self.controller.full_view(&self.setup.tf))?;
        output::write_png(path, &image)
    }

    /// Takes everything the worker has sent (several messages may share one wake-up of the window).
    fn collect(&mut self) {
        while let Some(done) = self.worker.poll() {
            self.take(done);
        }
    }

    fn take(&mut self, done: anyhow::Result<Reply>) {
        match done {
            Ok(Reply::Frame(r)) => {
                let (pass, generation, seconds) = (r.pass, r.generation, r.render_seconds);
                let image = self.record(*r);
                self.fresh_image |= self.controller.absorb(Arrival::Frame {
                    pass,
                    generation,
                    image,
                    seconds,
                });
            }
            Ok(Reply::StillPass(r)) => {
                let generation = r.generation;
                let image = self.record(*r);
                self.fresh_image |= self
                    .controller
                    .absorb(Arrival::StillPass { generation, image });
            }
            Ok(Reply::Still(image, cache)) => {
                self.cache = cache;
                self.fresh_image |= self.controller.absorb(Arrival::Still(image.map(|i| *i)));
            }
            Err(e) => {
                self.fail(e);
                self.exiting = true;
            }
        }
    }

    /// Books a frame or still pass (row, HUD, cache); returns its image.
    fn record(&mut self, r: Rendered) -> gigavox::render::Image {
        self.hud.record(r.row.seconds, &r.frame_cache);
        match r.cache {
            Some(cache) => self.cache = cache,
            None => {
                self.cache.slots_in_use = r.row.slots_in_use;
                self.cache.tiles_in_use = r.row.tiles_in_use;
            }
        }
        self.rows.push(r.row);
        self.frame += 1;
        self.last_size = (r.pass.width, r.pass.height);
        r.image
    }

    /// Orders what the refiner asks for, if anything, when the worker is free.
    fn order(&mut self) {
        if self.worker.busy() {
            return;
        }
        let Some((view, pass)) = self.controller.order(&self.setup.tf) else {
            return;
        };
        if let Err(e) = self
            .worker
            .submit(view, pass, self.controller.generation(), self.frame)
        {
            self.fail(e);
            self.exiting = true;
        }
    }

    fn keys(&mut self, ctx: &egui::Context) {
        let (reset, help, copy, shot, quit, fly) = ctx.input(|i| {
            (
                i.key_pressed(egui::Key::R),
                i.key_pressed(egui::Key::H) || i.key_pressed(egui::Key::Questionmark),
                i.key_pressed(egui::Key::C),
                i.key_pressed(egui::Key::S),
                i.key_pressed(egui::Key::Escape),
                i.key_pressed(egui::Key::F),
            )
        });
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        if fly {
            self.press(Key::Fly);
        }
        if self.flying {
            self.fly_keys(ctx);
        }
        // In fly mode S moves back.
        let shot = shot && !self.flying;
        if reset {
            self.press(Key::Reset);
        }
        if help {
            self.press(Key::Help);
        }
        if copy {
            self.press(Key::CopyCamera);
        }
        if shot {
            self.press(Key::Screenshot);
        }
        if quit {
            self.exiting = true;
        }
    }

    /// Fly mode: the held movement keys move the camera by the fly speed times the frame's duration.
    fn fly_keys(&mut self, ctx: &egui::Context) {
        let (axes, dt) = ctx.input(|i| {
            let axis = |plus: egui::Key, minus: egui::Key| {
                f32::from(u8::from(i.key_down(plus))) - f32::from(u8::from(i.key_down(minus)))
            };
            (
                [
                    axis(egui::Key::W, egui::Key::S),
                    axis(egui::Key::D, egui::Key::A),
                    axis(egui::Key::E, egui::Key::Q),
                ],
                // A stalled frame must not throw the camera far away.
                i.stable_dt.clamp(0.0, 0.1),
            )
        });
        if axes == [0.0; 3] {
            return;
        }
        let nearest = self.controller.refiner().shown().and_then(|image| {
            image
                .depth
                .iter()
                .copied()
                .filter(|d| d.is_finite())
                .reduce(f32::min)
        });
        let step = navigation::fly_speed(nearest, self.diagonal) * dt;
        let camera = navigation::fly(self.controller.camera(), axes.map(|a| a * step));
        self.move_camera(camera);
        // Held keys send no events: keep the frames coming while flying.
        ctx.request_repaint();
    }

    fn status(&self) -> String {
        let mode = if self.flying { "fly mode · " } else { "" };
        format!("{mode}{}", self.controller.status())
    }

    /// Writes what the options ask for on exit; called once.
    fn finish(&mut self) {
        if self.finished {
            return;
        }
        self.finished = true;
        if let Some(path) = self.setup.screenshot.clone()
            && let Err(e) = self.write_screenshot(&path)
        {
            self.fail(e);
        }
        if let Some(path) = &self.setup.record
            && let Err(e) = output::write_frames_csv(path, &self.rows)
        {
            self.fail(e);
        }
        if let Some(path) = self.setup.camera_out.clone() {
            let view = FinalView {
                camera: *self.controller.camera(),
                window: self.setup.tf.window(),
                tf: self.setup.tf.spec().map(str::to_string),
                render_command: self.render_command(),
            };
            if let Err(e) = output::write_json(&path, &view) {
                self.fail(e);
            }
        }
        if self.setup.print_camera_on_exit {
            // Unattended runs report the final camera (the tests compare it with the analytic one).
            println!("{}", self.render_command());
        }
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        // egui may run several passes per frame; the frame loop runs once per frame.
        let pass_nr = ctx.cumulative_frame_nr();
        let new_frame = self.last_pass_nr != Some(pass_nr);
        self.last_pass_nr = Some(pass_nr);
        if new_frame {
            self.collect();
        }

        let mut tf_changed = false;
        egui::Panel::right("tf").default_size(300.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui, &ctx, &mut tf_changed));
        });
        if tf_changed {
            self.invalidate();
        }

        egui::CentralPanel::default().show(ui, |ui| {
            let area = ui.available_rect_before_wrap();
            let response = ui.interact(area, ui.scope_id().with("volume"), egui::Sense::drag());
            if new_frame {
                let image = self.image_rect(area);
                let primary = PrimaryDrag::of(&ctx, self.flying, self.controller.scatters());
                if primary == PrimaryDrag::Light
                    && let Some(direction) = pointer::moved_light(
                        &response,
                        self.controller.camera(),
                        self.controller.lighting().direction,
                    )
                {
                    let lighting = Lighting {
                        direction,
                        ..*self.controller.lighting()
                    };
                    self.set_lighting(lighting);
                }
                let camera = pointer::moved_camera(
                    &ctx,
                    &response,
                    self.controller.camera(),
                    (area, image),
                    primary,
                );
                self.move_camera(camera);
                self.keys(&ctx);
                // Scripted steps are due by rendered frames, and play between them.
                if !self.worker.busy() {
                    for action in self.setup.script.due(self.frame) {
                        self.apply(action);
                    }
                }
                self.order();
                if self.fresh_image
                    && let Some(image) = self.controller.refiner().shown()
                {
                    self.fresh_image = false;
                    self.image.set(&ctx, image);
                }
            }
            self.image.paint(ui, self.image_rect(area));
        });

        if self.show_help {
            egui::Window::new("Keys").show(&ctx, |ui| ui.label(HELP));
        }

        let script_done = self.setup.script.finished();
        if self.setup.exit_when_converged && script_done && self.controller.refiner().converged() {
            self.exiting = true;
        }
        if self.setup.max_frames.is_some_and(|m| self.frame >= m) {
            self.exiting = true;
        }
        if self.exiting {
            self.finish();
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        } else if self.worker.busy() {
            // The worker wakes the window when its frame is done.
        } else if let Some(wait) = self.controller.refiner().settle_wait() {
            ctx.request_repaint_after(wait);
        } else if !self.controller.refiner().converged() || !script_done {
            ctx.request_repaint();
        } else if self.cache.pending > 0 {
            // Converged while productions (prefetch) finish: look again soon, without spinning.
            ctx.request_repaint_after(std::time::Duration::from_millis(20));
        }
    }

    fn on_exit(&mut self) {
        self.finish();
    }
}
