//! A view as a `gigavox render` command line, so that a view found interactively (the native viewer's
//! `C` key, the web page's "copy as command") renders as a still: one quoting and one spelling of the
//! camera for every front end. Floats print in Rust's shortest round-trip form, so the command
//! reproduces the camera bit for bit.

use glam::Vec3;

use crate::options::ViewOptions;
use crate::render::camera::{Camera, Projection};
use crate::render::light::Lighting;

/// `arg` quoted for a POSIX shell when it needs it (single quotes; a `'` inside becomes `'\''`).
pub fn shell_quote(arg: &str) -> String {
    let plain = !arg.is_empty()
        && arg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./,:=+@%".contains(c));
    if plain {
        arg.to_string()
    } else {
        format!("'{}'", arg.replace('\'', r"'\''"))
    }
}

/// `x,y,z`, each in shortest round-trip form: the syntax of [`super::parse::vec3`].
pub fn vec3(v: Vec3) -> String {
    format!("{},{},{}", v.x, v.y, v.z)
}

/// The flags and values that give `camera`: `--eye`, `--target`, `--up`, then `--fov` or `--ortho`.
pub fn camera_flags(camera: &Camera) -> Vec<(&'static str, String)> {
    let mut out = vec![
        ("--eye", vec3(camera.eye)),
        ("--target", vec3(camera.target)),
        ("--up", vec3(camera.up)),
    ];
    match camera.projection {
        Projection::Perspective { fov_y_degrees } => out.push(("--fov", fov_y_degrees.to_string())),
        Projection::Orthographic { width } => out.push(("--ortho", width.to_string())),
    }
    out
}

/// How far (in cosine) a light's direction may be from the default one and still count as it: the
/// default is recomputed from the camera, so a light that was never moved differs by rounding only.
const SAME_DIRECTION: f32 = 1.0 - 1e-6;

/// The flags of `--shading scatter`'s `lighting` that differ from `gigavox render`'s defaults seen
/// through `camera`: `--light` (its default comes from over that camera's shoulder, so a light that
/// stayed put while the camera moved is printed), `--phase`, `--ambient`, `--emission`,
/// `--shadow-cone`, in the syntax of [`super::parse`].
pub fn lighting_flags(lighting: &Lighting, camera: &Camera) -> Vec<(&'static str, String)> {
    let defaults = ViewOptions::default();
    let mut out = Vec::new();
    let direction = Vec3::from(lighting.direction);
    let default_direction =
        crate::options::lighting(&defaults, camera).map(|l| Vec3::from(l.direction));
    let moved =
        default_direction.is_none_or(|d| direction.normalize_or_zero().dot(d) < SAME_DIRECTION);
    let [r, g, b] = lighting.radiance;
    if lighting.radiance != [1.0; 3] {
        out.push(("--light", format!("{},{r},{g},{b}", vec3(direction))));
    } else if moved {
        out.push(("--light", vec3(direction)));
    }
    for (flag, value, default) in [
        ("--phase", lighting.phase_g, defaults.phase),
        ("--ambient", lighting.ambient, defaults.ambient),
        ("--emission", lighting.emission, defaults.emission),
    ] {
        if value != default {
            out.push((flag, value.to_string()));
        }
    }
    if lighting.shadow_cone_degrees != defaults.shadow_cone {
        let cone = super::parse::ShadowCone(lighting.shadow_cone_degrees);
        out.push(("--shadow-cone", cone.to_string()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotes_only_what_a_shell_would_split_or_expand() {
        assert_eq!(shell_quote("bunny.zarr"), "bunny.zarr");
        assert_eq!(shell_quote("http://h:8000/a.zarr"), "http://h:8000/a.zarr");
        assert_eq!(shell_quote("my file.png"), "'my file.png'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("$HOME"), "'$HOME'");
    }

    fn camera() -> Camera {
        Camera {
            eye: Vec3::new(0.5, 0.5, 3.0),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 30.0,
            },
        }
    }

    #[test]
    fn the_default_light_prints_nothing_and_changes_print_what_parses_back() {
        let camera = camera();
        let defaults = crate::options::lighting(&ViewOptions::default(), &camera).unwrap();
        assert!(lighting_flags(&defaults, &camera).is_empty());
        // The same light seen from elsewhere is no longer the default there.
        let elsewhere = Camera {
            eye: Vec3::new(3.0, 0.5, 0.5),
            ..camera
        };
        let flags = lighting_flags(&defaults, &elsewhere);
        assert_eq!(flags.len(), 1, "{flags:?}");
        let light = super::super::parse::light(&flags[0].1).unwrap();
        assert_eq!(light.direction, Vec3::from(defaults.direction));
        let edited = Lighting {
            radiance: [1.0, 0.5, 0.25],
            phase_g: -0.5,
            ambient: 0.0,
            emission: 2.5,
            shadow_cone_degrees: None,
            ..defaults
        };
        let flags = lighting_flags(&edited, &camera);
        let value = |flag: &str| flags.iter().find(|(f, _)| *f == flag).unwrap().1.clone();
        let light = super::super::parse::light(&value("--light")).unwrap();
        assert_eq!(light.radiance, [1.0, 0.5, 0.25]);
        assert_eq!(light.direction, Vec3::from(defaults.direction));
        assert_eq!(value("--phase"), "-0.5");
        assert_eq!(value("--ambient"), "0");
        assert_eq!(value("--emission"), "2.5");
        assert_eq!(value("--shadow-cone"), "off");
        let soft = Lighting {
            shadow_cone_degrees: Some(12.5),
            ..defaults
        };
        assert_eq!(
            lighting_flags(&soft, &camera),
            vec![("--shadow-cone", "12.5".to_string())]
        );
    }

    #[test]
    fn camera_flags_round_trip_through_the_parser() {
        let camera = Camera {
            eye: Vec3::new(0.1, -0.2, 3.0e-7),
            target: Vec3::splat(0.5),
            up: Vec3::Z,
            projection: Projection::Orthographic { width: 2.25 },
        };
        let flags = camera_flags(&camera);
        let value = |flag: &str| flags.iter().find(|(f, _)| *f == flag).unwrap().1.clone();
        assert_eq!(
            super::super::parse::vec3(&value("--eye")).unwrap(),
            camera.eye
        );
        assert_eq!(
            super::super::parse::vec3(&value("--up")).unwrap(),
            camera.up
        );
        assert_eq!(value("--ortho").parse::<f32>().unwrap(), 2.25);
        assert!(flags.iter().all(|(f, _)| *f != "--fov"));
    }
}
