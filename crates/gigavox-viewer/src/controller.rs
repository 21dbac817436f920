//! The viewer's controller, shared by the native and the web app: the view being looked at (the view
//! the viewer started with, the camera now, the transfer-function editor's tables), the [`Refiner`]
//! that decides what to render next, and what becomes of each image that comes back. GUI-free and
//! thread-free: the native app orders through its render worker, the web app through its driver, and
//! both hand back what arrives as an [`Arrival`].

use gigavox::render::camera::Camera;
use gigavox::render::light::Lighting;
use gigavox::render::{Image, Shading, View};

use crate::refine::{Pass, Phase, Refiner};
use crate::tf_editor::TfEditor;

/// An image that came back from the renderer.
#[derive(Debug)]
pub enum Arrival {
    /// An interactive frame ordered for `pass` under `generation`; `seconds` is its rays' time.
    Frame {
        pass: Pass,
        generation: u64,
        image: Image,
        seconds: f64,
    },
    /// A pass of the still ordered under `generation`.
    StillPass { generation: u64, image: Image },
    /// The end of a still: its converged image, or `None` if it gave up (the view changed).
    Still(Option<Image>),
}

#[derive(Debug)]
pub struct Controller {
    /// The view the viewer was started with: full size, settings, the stills' `spp`.
    base: View,
    camera: Camera,
    initial: Camera,
    /// The light of `--shading scatter` now: the base view's at first (fixed in the world while the
    /// camera moves), then as the panel and Shift+drag set it.
    lighting: Lighting,
    refiner: Refiner,
}

impl Controller {
    /// A controller for `view` that holds `target_fps` while the camera moves.
    pub fn new(view: View, target_fps: f32) -> Self {
        let refiner = Refiner::new((view.width, view.height), target_fps);
        Self {
            camera: view.camera,
            initial: view.camera,
            lighting: view.settings.lighting,
            base: view,
            refiner,
        }
    }

    /// The view the viewer was started with (its camera is the initial one).
    pub fn base(&self) -> &View {
        &self.base
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn refiner(&self) -> &Refiner {
        &self.refiner
    }

    /// The count of view changes: what an order is tagged with, so that what comes back for an older
    /// view is known to be stale.
    pub fn generation(&self) -> u64 {
        self.refiner.generation()
    }

    /// Moves the camera; true if it changed (the view is then invalidated).
    pub fn move_camera(&mut self, camera: Camera) -> bool {
        if camera == self.camera {
            return false;
        }
        self.camera = camera;
        self.invalidate();
        true
    }

    /// Whether the view is lit by a light the viewer can move (`--shading scatter`).
    pub fn scatters(&self) -> bool {
        self.base.settings.shading == Shading::Scatter
    }

    pub fn lighting(&self) -> &Lighting {
        &self.lighting
    }

    /// Changes the light; true if it changed (the view is then invalidated, as a camera move is).
    pub fn set_lighting(&mut self, lighting: Lighting) -> bool {
        if lighting == self.lighting {
            return false;
        }
        self.lighting = lighting;
        self.invalidate();
        true
    }

    /// Back to the camera the viewer started with; true if that changed the camera.
    pub fn reset_camera(&mut self) -> bool {
        self.move_camera(self.initial)
    }

    /// Sets the lens (`RenderSettings::aperture`, `focus`); true if that changed the view (it is then
    /// invalidated). Values the options would refuse are ignored.
    pub fn set_lens(&mut self, aperture: f32, focus: Option<f32>) -> bool {
        let valid = aperture >= 0.0
            && aperture.is_finite()
            && focus.is_none_or(|f| f > 0.0 && f.is_finite());
        let settings = &mut self.base.settings;
        if !valid || (settings.aperture, settings.focus) == (aperture, focus) {
            return false;
        }
        settings.aperture = aperture;
        settings.focus = focus;
        self.invalidate();
        true
    }

    /// The view changed otherwise (the transfer function): the refiner starts over.
    pub fn invalidate(&mut self) {
        self.refiner.invalidate();
    }

    /// The view now at full resolution, one ray per pixel (a still's order sets its `spp`).
    pub fn full_view(&self, tf: &TfEditor) -> View {
        let mut v = self.base.clone();
        v.camera = self.camera;
        v.tf = tf.tables();
        v.window = tf.render_window();
        v.settings.lighting = self.lighting;
        v.settings.spp = 1;
        v
    }

    /// What to render now, if anything, as the view to render and the pass it is for: an interactive
    /// frame at the refiner's scale, or the still at full size with the viewer's `spp`.
    pub fn order(&self, tf: &TfEditor) -> Option<(View, Pass)> {
        let pass = self.refiner.order()?;
        let mut view = self.full_view(tf);
        view.width = pass.width;
        view.height = pass.height;
        if pass.still {
            view.settings.spp = self.base.settings.spp;
        }
        Some((view, pass))
    }

    /// Takes what came back; true when it changed the image to show.
    pub fn absorb(&mut self, arrival: Arrival) -> bool {
        let current = |generation: u64| generation == self.refiner.generation();
        match arrival {
            Arrival::Frame {
                pass,
                generation,
                image,
                seconds,
            } => {
                if current(generation) {
                    self.refiner.absorb(pass, image, seconds);
                } else {
                    self.refiner.absorb_stale(pass, image, seconds);
                }
                true
            }
            Arrival::StillPass { generation, image } => {
                let now = current(generation);
                if now {
                    self.refiner.absorb_still_pass(image);
                }
                now
            }
            Arrival::Still(image) => match image {
                Some(image) => {
                    self.refiner.absorb_still(image);
                    true
                }
                None => false,
            },
        }
    }

    /// One line on what the viewer is doing.
    pub fn status(&self) -> String {
        let spp = self.base.settings.spp.max(1);
        match self.refiner.phase() {
            Phase::Converged => format!("converged ({spp} spp)"),
            Phase::Moving => "moving".into(),
            Phase::Refining => format!(
                "refining: still pass {} ({spp} spp)",
                self.refiner.still_passes()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gigavox::render::transfer::{TfTables, TransferFunction, Window};
    use gigavox::render::{RenderSettings, camera::Camera};
    use glam::Vec3;
    use std::sync::Arc;

    fn view() -> View {
        View {
            camera: Camera::framing(Vec3::ONE),
            width: 64,
            height: 32,
            tf: Arc::new(TfTables::new(
                &TransferFunction::preset("grayscale", 1.0).expect("preset"),
            )),
            window: Window::IDENTITY,
            settings: RenderSettings {
                spp: 4,
                ..RenderSettings::default()
            },
        }
    }

    fn editor() -> TfEditor {
        TfEditor::new(
            TransferFunction::preset("bone", 1.0).expect("preset"),
            Some("bone".into()),
            [0.0, 1.0],
            [0.0, 1.0],
            1.0,
            crate::histogram::ValueSample::default(),
        )
    }

    fn image(w: u32, h: u32) -> Image {
        Image {
            width: w,
            height: h,
            rgba: vec![[0.0; 4]; (w * h) as usize],
            depth: vec![f32::INFINITY; (w * h) as usize],
        }
    }

    /// The lens controls change the views ordered from then on, and invalidate the one shown; refused
    /// values and repeats change nothing.
    #[test]
    fn the_lens_reaches_the_orders() {
        let tf = editor();
        let mut c = Controller::new(view(), 20.0);
        let generation = c.generation();
        assert!(!c.set_lens(0.0, None), "the pinhole is the default");
        assert!(c.set_lens(0.05, Some(2.0)));
        assert!(c.generation() > generation);
        assert!(!c.set_lens(0.05, Some(2.0)));
        assert!(!c.set_lens(-1.0, None) && !c.set_lens(0.1, Some(0.0)));
        assert!(!c.set_lens(f32::NAN, None));
        let full = c.full_view(&tf);
        assert_eq!(
            (full.settings.aperture, full.settings.focus),
            (0.05, Some(2.0))
        );
    }

    /// The full view is the base view with the camera now and the editor's tables and window, one ray
    /// per pixel; a still's order restores the viewer's `spp`, a moving frame's does not.
    #[test]
    fn orders_carry_the_camera_the_tables_and_the_stills_spp() {
        let tf = editor();
        let mut c = Controller::new(view(), 20.0);
        let moved = navigation_step(c.camera());
        assert!(c.move_camera(moved));
        assert!(!c.move_camera(moved), "the same camera again is no change");
        let full = c.full_view(&tf);
        assert_eq!(full.camera, moved);
        assert_eq!(full.window, tf.render_window());
        assert_eq!(full.settings.spp, 1);
        let (frame, pass) = c.order(&tf).expect("a moving view orders a frame");
        assert!(!pass.still);
        assert_eq!((frame.width, frame.height), (pass.width, pass.height));
        assert_eq!(frame.settings.spp, 1);
        // The frame comes back: the still is next (after the view settles).
        assert!(c.absorb(Arrival::Frame {
            pass,
            generation: c.generation(),
            image: image(pass.width, pass.height),
            seconds: 0.01,
        }));
        let still = c.refiner().next().expect("the still is next");
        assert!(still.still);
        std::thread::sleep(crate::refine::SETTLE);
        let (view, pass) = c.order(&tf).expect("settled: the still is ordered");
        assert!(pass.still);
        assert_eq!((view.width, view.height), (64, 32));
        assert_eq!(view.settings.spp, 4);
    }

    /// What comes back for an older view never converges the current one; the current still's end does.
    #[test]
    fn stale_arrivals_do_not_converge_the_view() {
        let mut c = Controller::new(view(), 20.0);
        let old = c.generation();
        let pass = c.refiner().next().expect("frame");
        c.move_camera(navigation_step(c.camera()));
        assert!(c.absorb(Arrival::Frame {
            pass,
            generation: old,
            image: image(pass.width, pass.height),
            seconds: 0.01,
        }));
        assert_eq!(c.status(), "moving");
        assert!(!c.absorb(Arrival::StillPass {
            generation: old,
            image: image(64, 32),
        }));
        let pass = c.refiner().next().expect("frame");
        c.absorb(Arrival::Frame {
            pass,
            generation: c.generation(),
            image: image(pass.width, pass.height),
            seconds: 0.01,
        });
        assert!(c.status().starts_with("refining: still pass 0"));
        assert!(c.absorb(Arrival::StillPass {
            generation: c.generation(),
            image: image(64, 32),
        }));
        assert!(c.status().starts_with("refining: still pass 1"));
        assert!(!c.absorb(Arrival::Still(None)));
        assert!(!c.refiner().converged());
        assert!(c.absorb(Arrival::Still(Some(image(64, 32)))));
        assert_eq!(c.status(), "converged (4 spp)");
        assert!(c.reset_camera());
        assert_eq!(*c.camera(), c.base().camera);
        assert_eq!(c.status(), "moving");
    }

    /// A new light is a change of the view like a camera move: orders carry it, and a converged still
    /// starts over.
    #[test]
    fn a_changed_light_is_ordered_and_restarts_the_still() {
        let tf = editor();
        let mut c = Controller::new(view(), 20.0);
        assert!(!c.scatters());
        assert_eq!(*c.lighting(), c.base().settings.lighting);
        let pass = c.refiner().next().expect("frame");
        c.absorb(Arrival::Frame {
            pass,
            generation: c.generation(),
            image: image(pass.width, pass.height),
            seconds: 0.01,
        });
        assert!(c.absorb(Arrival::Still(Some(image(64, 32)))));
        assert!(c.refiner().converged());
        let before = c.generation();
        let lit = Lighting {
            phase_g: -0.4,
            shadow_cone_degrees: None,
            ..*c.lighting()
        };
        assert!(c.set_lighting(lit));
        assert!(!c.set_lighting(lit), "the same light again is no change");
        assert!(c.generation() > before);
        assert!(!c.refiner().converged());
        let (ordered, _) = c.order(&tf).expect("the new light is rendered");
        assert_eq!(ordered.settings.lighting, lit);
        assert_eq!(c.full_view(&tf).settings.lighting, lit);
    }

    fn navigation_step(camera: &Camera) -> Camera {
        crate::navigation::orbit(camera, 0.3, 0.1)
    }
}
