//! The built-in procedural scenes by name, each with the look that suits it (transfer function preset,
//! window, view direction): what `gigavox render sponge` and Python's `gigavox.scene("sponge")` open,
//! defined once so the two render the same image.

use std::sync::Arc;

use glam::Vec3;

use crate::producer::Producer;
use crate::producer::fractal::{FRACTAL_BRICK, FractalProducer};
use crate::producer::menger::MengerSponge;
use crate::producer::noise::NoiseCloud;
use crate::producer::sdf::{SdfProducer, SdfShape};

/// Built-in scenes, each in the unit cube.
pub const SCENES: &[(&str, &str)] = &[
    (
        "sponge",
        "the Menger sponge (N=3), the paper's fractal; 19683³ virtual voxels by default",
    ),
    (
        "fractal",
        "one 81³ brick used recursively (N=3; the Menger brick or --brick-file): any depth via --levels",
    ),
    ("noise", "an fBm noise cloud, deterministic from --seed"),
    ("sphere", "a spherical shell (signed distance field)"),
    ("torus", "a torus shell (signed distance field)"),
];

/// Nearly face-on, so the sponge's through-holes show the background and its depth reads.
pub const SPONGE_VIEW: Vec3 = Vec3::new(0.42, 0.33, 1.0);

/// The three-quarter view most volumes are shown from.
pub const THREE_QUARTER: Vec3 = Vec3::new(0.55, 0.45, 0.7);

/// How a scene is shown unless the user says otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// A transfer function preset.
    pub default_tf: &'static str,
    /// Default window in data units.
    pub default_window: [f64; 2],
    /// Direction from the volume's centre towards the default eye.
    pub view_direction: Vec3,
}

/// A scene's producer with its look.
#[derive(Debug, Clone)]
pub struct Scene {
    pub producer: Arc<dyn Producer>,
    pub look: Look,
}

/// Tree options of a procedural scene; `None` takes the scene's own default.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SceneOptions {
    pub n: Option<u32>,
    pub brick: Option<u32>,
    pub levels: Option<u32>,
    pub seed: u64,
}

/// The scene `name` (one of [`SCENES`]) with `options`, or `Ok(None)` when `name` is not a scene. Errors
/// are the producers' own messages (a bad N, M or depth for that scene).
pub fn procedural(name: &str, options: SceneOptions) -> Result<Option<Scene>, String> {
    let unit = [0.0, 1.0];
    let look = |default_tf, view_direction| Look {
        default_tf,
        default_window: unit,
        view_direction,
    };
    let scene: (Arc<dyn Producer>, Look) = match name {
        "sponge" => {
            let n = options.n.unwrap_or(3);
            if n != 3 {
                return Err(format!("the Menger sponge needs N=3 (got N={n})"));
            }
            let sponge =
                MengerSponge::new(options.brick.unwrap_or(27), options.levels.unwrap_or(7))
                    .map_err(|e| e.to_string())?;
            (Arc::new(sponge), look("sponge", SPONGE_VIEW))
        }
        "fractal" => {
            let fractal =
                FractalProducer::menger(fractal_levels(options)?).map_err(|e| e.to_string())?;
            (Arc::new(fractal), look("sponge", SPONGE_VIEW))
        }
        "noise" => {
            let cloud = NoiseCloud::new(
                options.seed,
                options.n.unwrap_or(2),
                options.brick.unwrap_or(16),
                options.levels.unwrap_or(6),
            )
            .map_err(|e| e.to_string())?;
            (Arc::new(cloud), look("cloud", THREE_QUARTER))
        }
        "sphere" | "torus" => {
            let shape = if name == "sphere" {
                SdfShape::sphere_shell([0.5; 3], 0.38, 0.04)
            } else {
                SdfShape::torus_shell([0.5; 3], 0.3, 0.12, 0.03)
            }
            .map_err(|e| e.to_string())?;
            let shape = SdfProducer::new(
                shape,
                options.n.unwrap_or(2),
                options.brick.unwrap_or(16),
                options.levels.unwrap_or(7),
            )
            .map_err(|e| e.to_string())?;
            (Arc::new(shape), look("bone", THREE_QUARTER))
        }
        _ => return Ok(None),
    };
    Ok(Some(Scene {
        producer: scene.0,
        look: scene.1,
    }))
}

/// The depth of the `fractal` scene (default 7), after checking that `options` ask for its own tree (N = 3,
/// 81³ bricks) if they ask for one at all.
pub fn fractal_levels(options: SceneOptions) -> Result<u32, String> {
    if options.n.is_some_and(|n| n != 3) || options.brick.is_some_and(|m| m != FRACTAL_BRICK) {
        return Err(format!(
            "the fractal scene is a 27-tree of {FRACTAL_BRICK}³ bricks (N=3, M={FRACTAL_BRICK})"
        ));
    }
    Ok(options.levels.unwrap_or(7))
}

/// The `fractal` scene built from a user's brick (`bytes`: raw 81³ u8 or u16 little-endian).
pub fn fractal_from_brick(bytes: &[u8], options: SceneOptions) -> Result<Scene, String> {
    let levels = fractal_levels(options)?;
    let brick = FractalProducer::brick_from_bytes(bytes).map_err(|e| e.to_string())?;
    let fractal =
        FractalProducer::from_brick(brick, levels, "fractal").map_err(|e| e.to_string())?;
    Ok(Scene {
        producer: Arc::new(fractal),
        look: Look {
            default_tf: "sponge",
            default_window: [0.0, 1.0],
            view_direction: SPONGE_VIEW,
        },
    })
}
