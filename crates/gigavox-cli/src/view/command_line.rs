//! The current view as a `gigavox render` command line, so a view found interactively renders as a still.
//!
//! It is the viewer's own command line with the viewer-only options and the camera options dropped, and
//! the current camera, window and (when known) transfer function appended, and under `--shading scatter`
//! the light as the viewer has it now, where it differs from `gigavox render`'s defaults. Every float is printed in
//! Rust's shortest round-trip form, so the command reproduces the camera bit for bit.

use gigavox::options::command_line::{camera_flags, lighting_flags, shell_quote as quote};
use gigavox::render::camera::Camera;
use gigavox::render::light::Lighting;

/// Options of `view` (not `render`) and options the current state replaces, each with whether it takes a
/// value.
const DROPPED: &[(&str, bool)] = &[
    ("--script", true),
    ("--exit-when-converged", false),
    ("--screenshot", true),
    ("--record", true),
    ("--camera-out", true),
    ("--target-fps", true),
    ("--max-frames", true),
    ("--eye", true),
    ("--target", true),
    ("--up", true),
    ("--fov", true),
    ("--ortho", true),
    ("--window", true),
    ("--tf", true),
    ("--aperture", true),
    ("--focus", true),
];

/// The light's options, which the light now replaces under `--shading scatter`.
const LIGHT: &[(&str, bool)] = &[
    ("--light", true),
    ("--phase", true),
    ("--ambient", true),
    ("--emission", true),
    ("--shadow-cone", true),
];

/// `args` are the arguments after `view`; `tf` the transfer function's preset name or file, `None` when
/// it was edited and not saved (the command then uses the scene's own and says so); `lighting` the light
/// now under `--shading scatter` (`None` otherwise); `lens` the panel's aperture and focus now (printed
/// only when the aperture is not 0, the pinhole).
pub fn render_command(
    args: &[String],
    camera: &Camera,
    window: [f64; 2],
    tf: Option<&str>,
    lighting: Option<&Lighting>,
    lens: (f32, Option<f32>),
) -> String {
    let mut out = vec!["gigavox".to_string(), "render".to_string()];
    let light: &[(&str, bool)] = if lighting.is_some() { LIGHT } else { &[] };
    let replaced = |name: &str| DROPPED.iter().chain(light).find(|(n, _)| *n == name);
    let mut i = 0;
    while i < args.len() {
        let a = &args[i];
        let name = a.split('=').next().unwrap_or(a);
        match replaced(name) {
            Some((_, takes_value)) => {
                i += if *takes_value && !a.contains('=') {
                    2
                } else {
                    1
                };
            }
            None => {
                out.push(quote(a));
                i += 1;
            }
        }
    }
    for (flag, value) in camera_flags(camera) {
        out.push(format!("{flag} {value}"));
    }
    out.push(format!("--window {},{}", window[0], window[1]));
    if let Some(tf) = tf {
        out.push(format!("--tf {}", quote(tf)));
    }
    if let Some(lighting) = lighting {
        for (flag, value) in lighting_flags(lighting, camera) {
            out.push(format!("{flag} {}", quote(&value)));
        }
    }
    let (aperture, focus) = lens;
    if aperture > 0.0 {
        out.push(format!("--aperture {aperture}"));
        if let Some(focus) = focus {
            out.push(format!("--focus {focus}"));
        }
    }
    out.join(" ")
}

/// The arguments after the `view` subcommand in this process's command line.
pub fn own_view_args() -> Vec<String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().position(|a| a == "view") {
        Some(i) => args[i + 1..].to_vec(),
        None => args,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gigavox::render::camera::Projection;
    use glam::Vec3;

    #[test]
    fn drops_viewer_options_and_appends_the_camera() {
        let args: Vec<String> = [
            "sponge",
            "--size",
            "96x96",
            "--script",
            "s.json",
            "--exit-when-converged",
            "--eye=1,2,3",
            "--fov",
            "40",
            "-o",
            "my file.png",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let camera = Camera {
            eye: Vec3::new(0.1, 0.2, 3.0),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 35.5,
            },
        };
        let line = render_command(
            &args,
            &camera,
            [0.0, 1.0],
            Some("bone"),
            None,
            (0.0, Some(2.0)),
        );
        assert_eq!(
            line,
            "gigavox render sponge --size 96x96 -o 'my file.png' --eye 0.1,0.2,3 --target 0.5,0.5,0.5 \
             --up 0,1,0 --fov 35.5 --window 0,1 --tf bone"
        );
    }

    #[test]
    fn under_scatter_the_light_now_replaces_the_light_options() {
        let args: Vec<String> = [
            "noise",
            "--shading",
            "scatter",
            "--phase",
            "0.7",
            "--shadow-cone=off",
            "--ambient",
            "0.5",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let camera = Camera {
            eye: Vec3::new(0.5, 0.5, 3.0),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 30.0,
            },
        };
        let options = gigavox::options::ViewOptions::default();
        let defaults = gigavox::options::lighting(&options, &camera).unwrap();
        // Back to the defaults in the panel: none of the light's flags is left.
        let line = render_command(
            &args,
            &camera,
            [0.0, 1.0],
            None,
            Some(&defaults),
            (0.0, None),
        );
        assert_eq!(
            line,
            "gigavox render noise --shading scatter --eye 0.5,0.5,3 --target 0.5,0.5,0.5 --up 0,1,0 \
             --fov 30 --window 0,1"
        );
        let edited = Lighting {
            direction: [0.0, 1.0, 0.0],
            phase_g: -0.25,
            shadow_cone_degrees: None,
            ..defaults
        };
        let line = render_command(&args, &camera, [0.0, 1.0], None, Some(&edited), (0.0, None));
        assert!(
            line.ends_with("--window 0,1 --light 0,1,0 --phase -0.25 --shadow-cone off"),
            "{line}"
        );
        // Without scatter, the light's flags pass through as typed.
        let line = render_command(&args, &camera, [0.0, 1.0], None, None, (0.0, None));
        assert!(
            line.contains("--phase 0.7 --shadow-cone=off --ambient 0.5"),
            "{line}"
        );
    }

    #[test]
    fn the_panels_lens_replaces_the_command_lines() {
        let args: Vec<String> = ["sponge", "--aperture", "0.5", "--focus=9"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let camera = Camera::framing(Vec3::ONE);
        let line = render_command(&args, &camera, [0.0, 1.0], None, None, (0.02, Some(2.5)));
        assert!(line.starts_with("gigavox render sponge --eye"), "{line}");
        assert!(
            line.ends_with("--window 0,1 --aperture 0.02 --focus 2.5"),
            "{line}"
        );
        let pinhole = render_command(&args, &camera, [0.0, 1.0], None, None, (0.0, None));
        assert!(
            !pinhole.contains("--aperture") && !pinhole.contains("--focus"),
            "{pinhole}"
        );
    }
}
