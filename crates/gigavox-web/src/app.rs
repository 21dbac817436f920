//! The web viewer's eframe app: the native viewer's panels and rules (TF editor, HUD, navigation, the
//! refiner: moving frames at a scale that holds the frame rate, then the converged still) over a
//! [`Driver`] that renders on the UI loop without waiting. Drag orbits, right drag pans, the wheel
//! zooms towards the cursor, R resets the camera, Shift+drag moves `shading=scatter`'s light; the panel
//! sets the light's phase, ambient, emission and shadow cone and copies the view as a link or as a
//! `gigavox render` command.

use eframe::egui;
use gigavox::backend::Backend;
use gigavox::cache::{CacheConfig, CacheStats, FrameBudget, ProductionMode};
use gigavox::options::{self, Look};
use gigavox::pool::PoolLayout;
use gigavox::producer::Producer;
use gigavox::producer::scenes::{self, SceneOptions};
use gigavox::session::Session;
use gigavox_gpu::pools::{self, RequestedPools};
use gigavox_gpu::{GpuBackend, GpuDevice};
use gigavox_viewer::controller::{Arrival, Controller};
use gigavox_viewer::histogram::ValueSample;
use gigavox_viewer::hud::{Hud, HudState};
use gigavox_viewer::lighting::LightPanel;
use gigavox_viewer::pointer::{self, PrimaryDrag};
use gigavox_viewer::tf_editor::TfEditor;
use gigavox_viewer::url_state::UrlState;
use gigavox_viewer::volume_image::VolumeImage;

use crate::driver::{Driver, Reply};
use crate::page;

/// What the page shows: a producer, how it is shown by default, and the store's reader when it is one
/// (for what its reads have brought).
#[derive(Debug)]
pub struct Source {
    pub producer: std::sync::Arc<dyn Producer>,
    pub look: Look,
    pub store: Option<gigavox_store::remote::RemoteStore>,
}

impl Source {
    /// The built-in scene `name`.
    pub fn scene(name: &str) -> Result<Self, String> {
        let scene = scenes::procedural(name, SceneOptions::default())?.ok_or_else(|| {
            format!(
                "source {name:?}: neither a store's URL nor a built-in scene ({})",
                scenes::SCENES
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
        Ok(Self {
            producer: scene.producer,
            look: scene.look,
            store: None,
        })
    }

    /// A store opened with `store`.
    pub fn store(store: gigavox_store::remote::RemoteStore) -> Self {
        let look = Look::of_store(Some(store.data_range()), store.info().value_range);
        Self {
            producer: std::sync::Arc::new(store.clone()),
            look,
            store: Some(store),
        }
    }
}

/// Whether the URL's `source` names a store: an absolute URL or a path on the page's server (a store
/// `gigavox serve` serves is at `/NAME`).
pub fn is_store(source: &str) -> bool {
    source.starts_with("http://") || source.starts_with("https://") || source.starts_with('/')
}

/// The web's brick pool default (the CLI's is [`gigavox::pool::DEFAULT_BRICK_POOL_BYTES`], 256 MiB): a
/// browser tab shares the GPU's memory with the page and every other tab. The node pool follows it
/// ([`pools::node_pool_for`]), and both shrink to the adapter's limits ([`pools::fit_layout`]).
pub const DEFAULT_BRICK_POOL: u64 = 64 << 20;
/// Frame rate held while the camera moves (`gigavox view --target-fps`'s default).
const TARGET_FPS: f32 = 20.0;
/// The per-frame production budget (`gigavox view`'s default count): bricks are produced on the UI
/// thread, so the time bound is what keeps a frame short.
const BUDGET_BRICKS: usize = 256;
const BUDGET_TIME: std::time::Duration = std::time::Duration::from_millis(12);

pub struct WebApp {
    driver: Driver,
    state: UrlState,
    layout: PoolLayout,
    backend: String,
    controller: Controller,
    tf: TfEditor,
    hud: Hud,
    /// The light's controls (shown under `--shading scatter`).
    light_panel: LightPanel,
    image: VolumeImage,
    last_size: (u32, u32),
    fresh_image: bool,
    failed: Option<String>,
    /// Frames and still passes that have come back.
    hud_frames: u64,
    /// The store's reader, when the source is a store.
    store: Option<gigavox_store::remote::RemoteStore>,
}

impl std::fmt::Debug for WebApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebApp")
            .field("source", &self.state.source)
            .finish_non_exhaustive()
    }
}

impl WebApp {
    /// The viewer of `source` (what `state` names) on `gpu`; errors are one line for the page to show.
    pub fn new(gpu: &GpuDevice, state: UrlState, source: Source) -> Result<Self, String> {
        let info = source.producer.info().clone();
        let look = source.look;
        let view = options::build_view(&state.view, &info, &look)?;
        let tf = options::resolve_tf(state.view.tf.as_deref(), &info, &look)?;
        let editor = TfEditor::new(
            tf,
            Some(
                state
                    .view
                    .tf
                    .clone()
                    .unwrap_or_else(|| look.default_tf.into()),
            ),
            state.view.window.unwrap_or(look.default_window),
            info.value_range,
            info.world_extent().max_element(),
            ValueSample::of(&*source.producer),
        );
        // Pools the URL does not size are fitted to the adapter; those it sizes are kept or refused.
        let requested = RequestedPools {
            node_pool_bytes: state.node_pool,
            brick_pool_bytes: state.brick_pool,
        };
        let layout = pools::fit_layout(
            &info.tree,
            requested,
            DEFAULT_BRICK_POOL,
            &gpu.device().limits(),
        )
        .map_err(|e| format!("pools: {e}"))?;
        let backend =
            GpuBackend::new(info.clone(), layout, gpu).map_err(|e| format!("GPU backend: {e}"))?;
        let config = CacheConfig {
            budget: FrameBudget {
                max_bricks: BUDGET_BRICKS,
                max_tiles: BUDGET_BRICKS,
                max_time: Some(BUDGET_TIME),
            },
            // One thread: productions finish within the frame that dispatched them.
            mode: ProductionMode::Deterministic,
        };
        let session = Session::new(source.producer, backend, config).map_err(|e| e.to_string())?;
        let backend = session.backend().description();
        let mut state = state;
        if view.settings.shading == gigavox::render::Shading::Scatter {
            // The light stays where it was for the first camera while the camera moves: links and
            // commands name it from now on.
            state.view.set_lighting(&view.settings.lighting);
        }
        let light_panel = LightPanel::new(view.settings.lighting);
        Ok(Self {
            driver: Driver::new(session),
            last_size: (view.width, view.height),
            controller: Controller::new(view, TARGET_FPS),
            layout,
            backend,
            tf: editor,
            hud: Hud::default(),
            light_panel,
            image: VolumeImage::default(),
            fresh_image: false,
            failed: None,
            hud_frames: 0,
            state,
            store: source.store,
        })
    }

    fn fail(&mut self, message: String) {
        page::fail(message.clone());
        self.failed.get_or_insert(message);
    }

    /// Takes what the driver has brought back; true when something arrived.
    fn collect(&mut self) -> bool {
        match self.driver.poll(self.controller.generation()) {
            Ok(None) => false,
            Ok(Some(reply)) => {
                self.take(reply);
                true
            }
            Err(e) => {
                self.fail(format!("{e:#} (after {} frames)", self.hud_frames));
                false
            }
        }
    }

    /// What the HUD and the page API keep of a frame or still pass that came back.
    fn record(&mut self, image: &gigavox::render::Image, seconds: f64, cache: &CacheStats) {
        self.hud.record(seconds, cache);
        page::frame(seconds);
        self.last_size = (image.width, image.height);
    }

    fn take(&mut self, reply: Reply) {
        self.hud_frames += 1;
        let arrival = match reply {
            Reply::Frame {
                pass,
                generation,
                image,
                seconds,
                frame_cache,
            } => {
                self.record(&image, seconds, &frame_cache);
                Arrival::Frame {
                    pass,
                    generation,
                    image,
                    seconds,
                }
            }
            Reply::StillPass {
                generation,
                image,
                seconds,
                frame_cache,
            } => {
                self.record(&image, seconds, &frame_cache);
                Arrival::StillPass { generation, image }
            }
            Reply::Still(image) => Arrival::Still(image),
        };
        self.fresh_image |= self.controller.absorb(arrival);
    }

    fn order(&mut self) {
        if self.driver.busy() || self.failed.is_some() {
            return;
        }
        let Some((view, pass)) = self.controller.order(&self.tf) else {
            return;
        };
        if let Err(e) = self.driver.submit(view, pass, self.controller.generation()) {
            self.fail(format!("{e:#}"));
        }
    }

    /// The light changed: the controller renders it, links and commands carry it.
    fn set_lighting(&mut self, lighting: gigavox::render::light::Lighting) {
        if self.controller.set_lighting(lighting) {
            self.state.view.set_lighting(&lighting);
        }
    }

    fn side_panel(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) -> bool {
        let mut changed = self.tf.ui(ui);
        ui.separator();
        // The lens is part of the view like the transfer function; the link and the command carry it.
        if gigavox_viewer::lens::ui(ui, &mut self.controller) {
            let settings = &self.controller.base().settings;
            self.state.view.aperture = settings.aperture;
            self.state.view.focus = settings.focus;
            changed = true;
        }
        ui.separator();
        if self.controller.scatters() {
            let mut lighting = *self.controller.lighting();
            if self.light_panel.ui(ui, &mut lighting) {
                self.set_lighting(lighting);
            }
            ui.separator();
        }
        let (tf, window) = (self.tf.spec().map(str::to_owned), self.tf.window());
        if ui.button("Copy link to this view").clicked() {
            ctx.copy_text(
                self.state
                    .query(self.controller.camera(), tf.as_deref(), window),
            );
        }
        if ui.button("Copy as `gigavox render`").clicked() {
            ctx.copy_text(self.state.render_command(
                self.controller.camera(),
                tf.as_deref(),
                window,
            ));
        }
        ui.separator();
        let status = self.controller.status();
        let state = HudState {
            backend: &self.backend,
            scale: self.last_size.0 as f32 / self.controller.base().width as f32,
            moving_scale: self.controller.refiner().scale(),
            width: self.last_size.0,
            height: self.last_size.1,
            layout: &self.layout,
            cache: &self.driver.cache,
            status: &status,
        };
        self.hud.ui(ui, &state);
        if let Some(store) = &self.store {
            let f = store.fetch_stats();
            ui.label(format!(
                "store: {} reads, {:.1} MiB fetched, {} chunks decoded{}",
                f.requests,
                f.bytes as f64 / (1 << 20) as f64,
                f.chunks,
                if f.failures > 0 {
                    format!(", {} reads failed", f.failures)
                } else {
                    String::new()
                }
            ));
        }
        changed
    }

    fn image_rect(&self, area: egui::Rect) -> egui::Rect {
        let full = self.controller.base();
        pointer::fit_image(area, full.width, full.height)
    }

    fn navigate(&mut self, ctx: &egui::Context, response: &egui::Response, area: egui::Rect) {
        let image = self.image_rect(area);
        let primary = PrimaryDrag::of(ctx, false, self.controller.scatters());
        if primary == PrimaryDrag::Light
            && let Some(direction) = pointer::moved_light(
                response,
                self.controller.camera(),
                self.controller.lighting().direction,
            )
        {
            let lighting = gigavox::render::light::Lighting {
                direction,
                ..*self.controller.lighting()
            };
            self.set_lighting(lighting);
        }
        let camera = pointer::moved_camera(
            ctx,
            response,
            self.controller.camera(),
            (area, image),
            primary,
        );
        self.controller.move_camera(camera);
        if !ctx.egui_wants_keyboard_input() && ctx.input(|i| i.key_pressed(egui::Key::R)) {
            self.controller.reset_camera();
        }
    }

    fn show_image(&mut self, ctx: &egui::Context, ui: &egui::Ui, area: egui::Rect) {
        if self.fresh_image
            && let Some(image) = self.controller.refiner().shown()
        {
            self.fresh_image = false;
            self.image.set(ctx, image);
        }
        self.image.paint(ui, self.image_rect(area));
    }
}

impl eframe::App for WebApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        let arrived = self.collect();
        let mut tf_changed = false;
        egui::Panel::right("tf").default_size(300.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| tf_changed = self.side_panel(ui, &ctx));
        });
        if tf_changed {
            self.controller.invalidate();
        }
        egui::CentralPanel::default().show(ui, |ui| {
            if let Some(message) = &self.failed {
                ui.colored_label(egui::Color32::LIGHT_RED, format!("gigavox: {message}"));
            }
            let area = ui.available_rect_before_wrap();
            let response = ui.interact(area, ui.scope_id().with("volume"), egui::Sense::drag());
            self.navigate(&ctx, &response, area);
            self.order();
            self.show_image(&ctx, ui, area);
        });
        // The page API's image changes only when a frame arrives (a copy of the view's pixels).
        page::publish(
            self.controller.refiner().converged(),
            self.controller.refiner().shown().filter(|_| arrived),
        );
        if let Some(store) = &self.store {
            let f = store.fetch_stats();
            page::fetched(f.requests, f.bytes, f.failures);
        }
        if self.failed.is_some() {
            return;
        }
        if self.driver.busy() {
            // The GPU's mappings complete between turns: look again on the next animation frame.
            ctx.request_repaint();
        } else if let Some(wait) = self.controller.refiner().settle_wait() {
            ctx.request_repaint_after(wait);
        } else if !self.controller.refiner().converged() {
            ctx.request_repaint();
        }
    }
}
