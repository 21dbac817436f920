//! A view from its options: the camera, image size, transfer function and render settings that
//! `gigavox render`'s flags, `gigavox view`, the web viewer's URL and the Python package's keywords all
//! name. One definition of the defaults, the checks and the framing, so a page opened with
//! `?eye=…&tf=bone`, `gigavox render --eye … --tf bone` and `Renderer.render(Camera(…), tf="bone")` are
//! the same view.
//!
//! Errors name the option the way the front end does ([`Naming`]): `--lod-bias` on the command line,
//! `lod_bias` in Python; their `Display` is the command line's.

pub mod command_line;
pub mod parse;

use std::sync::Arc;

use crate::producer::scenes::THREE_QUARTER;
use crate::render::amplify::Amplify;
use crate::render::camera::{Camera, DEFAULT_FOV_DEGREES, Projection, RayGenerator};
use crate::render::light::{self, Lighting};
use crate::render::transfer::{TfTables, TransferError, TransferFunction, Window};
use crate::render::{RenderSettings, Shading, View};
use crate::volume::VolumeInfo;
use glam::Vec3;

pub use crate::producer::scenes::Look;

impl Look {
    /// A store's: greyscale over the data's own range (when the store records one that is not a single
    /// value, else over the normalisation range), from three-quarters above. Every front end opens
    /// stores with it.
    pub fn of_store(data_range: Option<[f64; 2]>, value_range: [f64; 2]) -> Self {
        Self {
            default_tf: "grayscale",
            default_window: data_range.filter(|[lo, hi]| hi > lo).unwrap_or(value_range),
            view_direction: THREE_QUARTER,
        }
    }
}

/// More sub-pixel rays than this add nothing an 8-bit image can show.
pub const MAX_SPP: u32 = 1024;

/// The largest image edge in pixels.
pub const MAX_IMAGE_EDGE: u32 = 16384;

/// How a front end spells its options.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Naming {
    /// `--lod-bias`: the command line (and, without dashes, the web viewer's URL).
    Flags,
    /// `lod_bias`: Python's keyword arguments.
    Keywords,
}

/// An option that [`ViewOptions::validate`] or [`build_view`] can refuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Opt {
    Size,
    LodBias,
    Step,
    Termination,
    Spp,
    Tf,
    Light,
    Ambient,
    Phase,
    Emission,
    ShadowCone,
    Aperture,
    Focus,
}

impl Opt {
    pub fn name(self, naming: Naming) -> &'static str {
        let (flag, keyword) = match self {
            Opt::Size => ("--size", "size"),
            Opt::LodBias => ("--lod-bias", "lod_bias"),
            Opt::Step => ("--step", "step"),
            Opt::Termination => ("--termination", "termination"),
            Opt::Spp => ("--spp", "spp"),
            Opt::Tf => ("--tf", "tf"),
            Opt::Light => ("--light", "light"),
            Opt::Ambient => ("--ambient", "ambient"),
            Opt::Phase => ("--phase", "phase"),
            Opt::Emission => ("--emission", "emission"),
            Opt::ShadowCone => ("--shadow-cone", "shadow_cone"),
            Opt::Aperture => ("--aperture", "aperture"),
            Opt::Focus => ("--focus", "focus"),
        };
        match naming {
            Naming::Flags => flag,
            Naming::Keywords => keyword,
        }
    }
}

/// Why options do not make a view.
#[derive(Debug, thiserror::Error)]
pub enum OptionError {
    #[error("{}", self.message(Naming::Flags))]
    NotPositive { option: Opt, value: f32 },
    #[error("{}", self.message(Naming::Flags))]
    Termination(f32),
    #[error("{}", self.message(Naming::Flags))]
    Aperture(f32),
    #[error("{}", self.message(Naming::Flags))]
    Spp(u32),
    #[error("{}", self.message(Naming::Flags))]
    Size(u32, u32),
    #[error("{}", self.message(Naming::Flags))]
    Tf(TransferError),
    /// A number outside the range an option takes (`range` says it as people write ranges).
    #[error("{}", self.message(Naming::Flags))]
    OutOfRange {
        option: Opt,
        value: f32,
        range: &'static str,
    },
    /// A window, camera or amplification the volume cannot take (the message names no option).
    #[error("{0}")]
    View(String),
}

impl OptionError {
    /// The one-line message with the option spelled as `naming` says.
    pub fn message(&self, naming: Naming) -> String {
        match self {
            OptionError::NotPositive { option, value } => format!(
                "{} must be positive and finite (got {value})",
                option.name(naming)
            ),
            OptionError::Aperture(v) => format!(
                "{} must be zero or positive and finite (got {v})",
                Opt::Aperture.name(naming)
            ),
            OptionError::Termination(v) => format!(
                "{} must be in (0, 1] (got {v})",
                Opt::Termination.name(naming)
            ),
            OptionError::Spp(v) => format!(
                "{} must be between 1 and {MAX_SPP} (got {v})",
                Opt::Spp.name(naming)
            ),
            OptionError::Size(w, h) => format!(
                "{} must be between 1x1 and {MAX_IMAGE_EDGE}x{MAX_IMAGE_EDGE} (got {w}x{h})",
                Opt::Size.name(naming)
            ),
            OptionError::Tf(e @ TransferError::NeitherPresetNorFile(_)) => {
                format!("{} {e}", Opt::Tf.name(naming))
            }
            OptionError::Tf(e) => e.to_string(),
            OptionError::OutOfRange {
                option,
                value,
                range,
            } => format!("{} must be in {range} (got {value})", option.name(naming)),
            OptionError::View(message) => message.clone(),
        }
    }
}

/// The front ends whose errors are strings take these with `?`.
impl From<OptionError> for String {
    fn from(e: OptionError) -> Self {
        e.to_string()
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
    /// Premultiplied RGBA in [0, 1], composited behind the volume (the parsers premultiply what users
    /// give).
    pub background: Option<[f32; 4]>,
    pub depth_opacity: f32,
    pub spp: u32,
    pub amplify: Option<Amplify>,
    /// The scattering model's light: direction towards it (world space) and radiance; `None`: from
    /// over the viewer's shoulder ([`light::default_direction`]), white.
    pub light: Option<LightSpec>,
    pub ambient: f32,
    pub phase: f32,
    pub emission: f32,
    /// The light's angular size in degrees; `None`: no shadows.
    pub shadow_cone: Option<f32>,
    /// The lens radius in world units (0: the pinhole camera; `RenderSettings::aperture`).
    pub aperture: f32,
    /// The focus distance along the view direction in world units; `None`: the eye's distance to the
    /// target.
    pub focus: Option<f32>,
}

/// `--light DIR[,R,G,B]`: a directional light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightSpec {
    pub direction: Vec3,
    pub radiance: [f32; 3],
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
            spp: crate::render::subpixel::DEFAULT_STILL_SPP,
            amplify: None,
            light: None,
            ambient: light::DEFAULT_AMBIENT,
            phase: light::DEFAULT_PHASE_G,
            emission: 0.0,
            shadow_cone: Some(light::DEFAULT_SHADOW_CONE_DEGREES),
            aperture: 0.0,
            focus: None,
        }
    }
}

impl ViewOptions {
    /// The numbers that must be positive and finite (or in range).
    pub fn validate(&self) -> Result<(), OptionError> {
        let (w, h) = self.size;
        if w == 0 || h == 0 || w > MAX_IMAGE_EDGE || h > MAX_IMAGE_EDGE {
            return Err(OptionError::Size(w, h));
        }
        for (option, value) in [(Opt::LodBias, self.lod_bias), (Opt::Step, self.step)] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(OptionError::NotPositive { option, value });
            }
        }
        if !(self.termination > 0.0 && self.termination <= 1.0) {
            return Err(OptionError::Termination(self.termination));
        }
        if !(1..=MAX_SPP).contains(&self.spp) {
            return Err(OptionError::Spp(self.spp));
        }
        let out_of = |option, value, range| {
            Err(OptionError::OutOfRange {
                option,
                value,
                range,
            })
        };
        if let Some(l) = &self.light {
            if !(l.direction.is_finite() && l.direction.length_squared() > 0.0) {
                return out_of(
                    Opt::Light,
                    l.direction.length(),
                    "a nonzero finite direction",
                );
            }
            if let Some(&c) = l.radiance.iter().find(|c| !(c.is_finite() && **c >= 0.0)) {
                return out_of(Opt::Light, c, "[0, ∞) per colour channel");
            }
        }
        for (option, value) in [(Opt::Ambient, self.ambient), (Opt::Emission, self.emission)] {
            if !(value >= 0.0 && value.is_finite()) {
                return out_of(option, value, "[0, ∞)");
            }
        }
        if !(self.phase > -1.0 && self.phase < 1.0) {
            return out_of(Opt::Phase, self.phase, "(-1, 1)");
        }
        if let Some(angle) = self.shadow_cone
            && !((0.0..90.0).contains(&angle))
        {
            return out_of(Opt::ShadowCone, angle, "[0, 90) degrees");
        }
        if !(self.aperture >= 0.0 && self.aperture.is_finite()) {
            return Err(OptionError::Aperture(self.aperture));
        }
        if let Some(value) = self.focus
            && !(value > 0.0 && value.is_finite())
        {
            return Err(OptionError::NotPositive {
                option: Opt::Focus,
                value,
            });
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
) -> Result<TransferFunction, OptionError> {
    let tf_name = spec.unwrap_or(look.default_tf);
    TransferFunction::named(tf_name, info.world_extent().max_element()).map_err(OptionError::Tf)
}

/// The light `o` gives a camera with these rays: `--light`, or from over the camera's shoulder.
fn lighting_of(o: &ViewOptions, rays: &RayGenerator) -> Lighting {
    Lighting {
        direction: o
            .light
            .map_or_else(
                || light::default_direction(rays.forward, rays.up, rays.right),
                |l| l.direction.normalize(),
            )
            .to_array(),
        radiance: o.light.map_or([1.0; 3], |l| l.radiance),
        ambient: o.ambient,
        phase_g: o.phase,
        emission: o.emission,
        shadow_cone_degrees: o.shadow_cone,
    }
}

/// The light [`build_view`] gives `o` seen through `camera` (`None` when the camera casts no rays):
/// what a front end compares an edited light with to print only what differs from the defaults.
pub fn lighting(o: &ViewOptions, camera: &Camera) -> Option<Lighting> {
    camera.rays(1, 1).ok().map(|rays| lighting_of(o, &rays))
}

impl ViewOptions {
    /// The options that give `lighting` (its direction explicit: it no longer follows the camera), as
    /// a viewer writes back a light edited in its panel.
    pub fn set_lighting(&mut self, lighting: &Lighting) {
        self.light = Some(LightSpec {
            direction: Vec3::from(lighting.direction),
            radiance: lighting.radiance,
        });
        self.ambient = lighting.ambient;
        self.phase = lighting.phase_g;
        self.emission = lighting.emission;
        self.shadow_cone = lighting.shadow_cone_degrees;
    }
}

/// The view `o` describes of a volume `info` shown with `look` (the default camera frames the volume
/// from the look's direction, [`Camera::framing_towards`]).
pub fn build_view(o: &ViewOptions, info: &VolumeInfo, look: &Look) -> Result<View, OptionError> {
    o.validate()?;
    let extent = info.world_extent();
    let tf = resolve_tf(o.tf.as_deref(), info, look)?;
    let [lo, hi] = o.window.unwrap_or(look.default_window);
    let window =
        Window::new(info.value_range, lo, hi).map_err(|e| OptionError::View(e.to_string()))?;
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
        // Keep the volume framed at another field of view (the framing rule's distance).
        let radius = extent.length() * 0.5;
        let dir = (camera.eye - camera.target).normalize();
        camera.eye = camera.target + dir * (radius / (o.fov.to_radians() * 0.5).sin() * 1.02);
    }
    if let Some(width) = o.ortho {
        camera.projection = Projection::Orthographic { width };
    }
    if [camera.eye, camera.target, camera.up]
        .iter()
        .any(|v| !v.is_finite())
    {
        return Err(OptionError::View(
            "bad camera: eye, target and up must be finite".into(),
        ));
    }
    if let Some(amplify) = &o.amplify {
        amplify
            .check_tree(&info.tree)
            .map_err(|e| OptionError::View(e.to_string()))?;
    }
    let (width, height) = o.size;
    let rays = camera
        .rays(width, height)
        .map_err(|e| OptionError::View(format!("bad camera: {e}")))?;
    let lighting = lighting_of(o, &rays);
    let background = o.background.unwrap_or([0.0; 4]);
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
            background,
            depth_opacity: o.depth_opacity,
            subpixel: [0.5, 0.5],
            spp: o.spp,
            amplify: o.amplify.unwrap_or_default(),
            lighting,
            aperture: o.aperture,
            focus: o.focus,
            lens: [0.0, 0.0],
        },
    })
}
