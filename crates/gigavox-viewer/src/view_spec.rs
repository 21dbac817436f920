//! A view from its options: the camera, image size, transfer function and render settings that
//! `gigavox render`'s flags and the web viewer's URL both name. One definition, so a page opened with
//! `?eye=…&tf=bone` renders the same view as `gigavox render --eye … --tf bone`.

use std::sync::Arc;

use gigavox::render::amplify::Amplify;
use gigavox::render::camera::{Camera, DEFAULT_FOV_DEGREES, Projection};
use gigavox::render::transfer::{TfTables, TransferError, TransferFunction, Window};
use gigavox::render::{RenderSettings, Shading, View};
use gigavox::volume::VolumeInfo;
use glam::Vec3;

/// How a source is shown unless the options say otherwise (a scene's look; the defaults of a store or a
/// raw file).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// A transfer function preset.
    pub default_tf: &'static str,
    /// Default window in data units.
    pub default_window: [f64; 2],
    /// Direction from the volume's centre towards the default eye.
    pub view_direction: Vec3,
}

impl Look {
    /// A store's: greyscale over the data's own range (when the store records one that is not a single
    /// value, else over the normalisation range), from three-quarters above. The CLI and the web
    /// viewer open stores with it.
    pub fn of_store(data_range: Option<[f64; 2]>, value_range: [f64; 2]) -> Self {
        Self {
            default_tf: "grayscale",
            default_window: data_range.filter(|[lo, hi]| hi > lo).unwrap_or(value_range),
            view_direction: gigavox::producer::scenes::THREE_QUARTER,
        }
    }
}

impl From<gigavox::producer::scenes::Look> for Look {
    fn from(l: gigavox::producer::scenes::Look) -> Self {
        Self {
            default_tf: l.default_tf,
            default_window: l.default_window,
            view_direction: l.view_direction,
        }
    }
}

/// The options of a view, with `gigavox render`'s names and defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewOptions {
    pub size: (u32, u32),
    pub eye: Option<Vec3>,
    pub target: Option<Vec3>,
    pub up: Vec3,
    pub fov: f32,
    pub ortho: Option<f32>,
    /// A preset or (native only) a JSON file; `None`: the look's own.
    pub tf: Option<String>,
    pub window: Option<[f64; 2]>,
    pub shading: Shading,
    pub lod_bias: f32,
    pub step: f32,
    pub termination: f32,
    pub background: Option<[f32; 4]>,
    pub depth_opacity: f32,
    pub spp: u32,
    pub amplify: Option<Amplify>,
}

impl Default for ViewOptions {
    /// `gigavox render`'s defaults.
    fn default() -> Self {
        Self {
            size: (512, 512),
            eye: None,
            target: None,
            up: Vec3::Y,
            fov: DEFAULT_FOV_DEGREES,
            ortho: None,
            tf: None,
            window: None,
            shading: Shading::Phong,
            lod_bias: 1.0,
            step: 0.5,
            termination: 0.99,
            background: None,
            depth_opacity: 0.5,
            spp: gigavox::render::subpixel::DEFAULT_STILL_SPP,
            amplify: None,
        }
    }
}

/// More sub-pixel rays than this add nothing an 8-bit image can show.
pub const MAX_SPP: u32 = 1024;

impl ViewOptions {
    /// The numbers that must be positive and finite (or in range), each with its flag's name.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |what: &str, v: f32| Err(format!("{what} must be positive and finite (got {v})"));
        if !(self.lod_bias > 0.0 && self.lod_bias.is_finite()) {
            return bad("--lod-bias", self.lod_bias);
        }
        if !(self.step > 0.0 && self.step.is_finite()) {
            return bad("--step", self.step);
        }
        if !(self.termination > 0.0 && self.termination <= 1.0) {
            return Err(format!(
                "--termination must be in (0, 1] (got {})",
                self.termination
            ));
        }
        if !(1..=MAX_SPP).contains(&self.spp) {
            return Err(format!(
                "--spp must be between 1 and {MAX_SPP} (got {})",
                self.spp
            ));
        }
        Ok(())
    }
}

/// The transfer function `spec` names (a preset scaled to the volume's size, or a JSON file); `None` is
/// the look's own.
pub fn resolve_tf(
    spec: Option<&str>,
    info: &VolumeInfo,
    look: &Look,
) -> Result<TransferFunction, String> {
    let tf_name = spec.unwrap_or(look.default_tf);
    TransferFunction::named(tf_name, info.world_extent().max_element()).map_err(|e| match e {
        TransferError::NeitherPresetNorFile(_) => format!("--tf {e}"),
        e => e.to_string(),
    })
}

/// The view `o` describes of a volume `info` shown with `look` (the default camera frames the volume
/// from the look's direction).
pub fn build_view(o: &ViewOptions, info: &VolumeInfo, look: &Look) -> Result<View, String> {
    let extent = info.world_extent();
    let tf = resolve_tf(o.tf.as_deref(), info, look)?;
    let [lo, hi] = o.window.unwrap_or(look.default_window);
    let window = Window::new(info.value_range, lo, hi).map_err(|e| e.to_string())?;
    let mut camera = Camera::framing_from(extent, look.view_direction);
    camera.up = o.up;
    camera.projection = Projection::Perspective {
        fov_y_degrees: o.fov,
    };
    if let Some(target) = o.target {
        let offset = camera.eye - camera.target;
        camera.target = target;
        camera.eye = target + offset;
    }
    if let Some(eye) = o.eye {
        camera.eye = eye;
    } else if o.fov != DEFAULT_FOV_DEGREES && o.fov > 0.0 && o.fov < 180.0 {
        // Keep the volume framed at another field of view.
        let radius = extent.length() * 0.5;
        let dir = (camera.eye - camera.target).normalize();
        camera.eye = camera.target + dir * (radius / (o.fov.to_radians() * 0.5).sin() * 1.02);
    }
    if let Some(width) = o.ortho {
        camera.projection = Projection::Orthographic { width };
    }
    if let Some(amplify) = &o.amplify {
        amplify.check_tree(&info.tree).map_err(|e| e.to_string())?;
    }
    let (width, height) = o.size;
    camera
        .rays(width, height)
        .map_err(|e| format!("bad camera: {e}"))?;
    Ok(View {
        camera,
        width,
        height,
        tf: Arc::new(TfTables::new(&tf)),
        window,
        settings: RenderSettings {
            lod_bias: o.lod_bias,
            step_voxels: o.step,
            shading: o.shading,
            termination_opacity: o.termination,
            background: o.background.unwrap_or([0.0; 4]),
            depth_opacity: o.depth_opacity,
            subpixel: [0.5, 0.5],
            spp: o.spp,
            amplify: o.amplify.unwrap_or_default(),
        },
    })
}
