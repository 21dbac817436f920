//! A view as a `gigavox render` command line, so that a view found interactively (the native viewer's
//! `C` key, the web page's "copy as command") renders as a still: one quoting and one spelling of the
//! camera for every front end. Floats print in Rust's shortest round-trip form, so the command
//! reproduces the camera bit for bit.

use glam::Vec3;

use crate::render::camera::{Camera, Projection};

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
