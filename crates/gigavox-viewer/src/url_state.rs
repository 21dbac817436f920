//! The web viewer's state in its URL: `?source=sponge&size=320x240&eye=1.6,-1.2,1.1&target=0.5,0.5,0.5&
//! tf=bone&window=0,4095`, with `gigavox render`'s flag names (without the dashes) and value syntax
//! ([`gigavox::options::parse`], the CLI's own parsers), so a view is shared as a link and the same link's
//! parameters, as flags, render the same image.

use std::fmt::Write;

use gigavox::render::Shading;
use gigavox::render::camera::{Camera, Projection};
use percent_encoding::{AsciiSet, CONTROLS, percent_decode_str, utf8_percent_encode};

use gigavox::options::command_line::{lighting_flags, shell_quote, vec3};
use gigavox::options::parse as args;
use gigavox::options::{self, ViewOptions};

/// What a page's URL says.
#[derive(Debug, Clone, PartialEq)]
pub struct UrlState {
    /// A built-in scene name, or a store's URL (relative to the page or absolute).
    pub source: String,
    pub view: ViewOptions,
    /// `--node-pool`, `--brick-pool` in bytes (`None`: the viewer's defaults for the adapter).
    pub node_pool: Option<u64>,
    pub brick_pool: Option<u64>,
}

impl Default for UrlState {
    fn default() -> Self {
        Self {
            source: "sponge".into(),
            view: ViewOptions::default(),
            node_pool: None,
            brick_pool: None,
        }
    }
}

/// The keys [`UrlState::parse`] takes.
pub const KEYS: &[&str] = &[
    "source",
    "size",
    "eye",
    "target",
    "up",
    "fov",
    "ortho",
    "tf",
    "window",
    "shading",
    "lod-bias",
    "step",
    "spp",
    "termination",
    "background",
    "amplify",
    "light",
    "phase",
    "ambient",
    "emission",
    "shadow-cone",
    "aperture",
    "focus",
    "node-pool",
    "brick-pool",
];

fn number<T: std::str::FromStr>(key: &str, value: &str) -> Result<T, String> {
    value
        .trim()
        .parse()
        .map_err(|_| format!("{key}: expected a number, got {value:?}"))
}

impl UrlState {
    /// Parses a query string (with or without its leading `?`); each value in the CLI's syntax.
    /// Unknown keys and malformed values are errors naming the key.
    pub fn parse(query: &str) -> Result<Self, String> {
        let mut state = Self::default();
        let query = query.strip_prefix('?').unwrap_or(query);
        for pair in query.split('&').filter(|p| !p.is_empty()) {
            let (raw_key, raw_value) = pair.split_once('=').unwrap_or((pair, ""));
            let decode = |s: &str| {
                percent_decode_str(&s.replace('+', " "))
                    .decode_utf8()
                    .map(|c| c.into_owned())
                    .map_err(|_| format!("{s:?} is not UTF-8 once decoded"))
            };
            let key = decode(raw_key)?.replace('_', "-");
            let value = decode(raw_value)?;
            let with_key = |e: String| format!("{key}: {e}");
            let v = &mut state.view;
            match key.as_str() {
                "source" if !value.is_empty() => state.source = value,
                "source" => return Err("source: empty".into()),
                "size" => v.size = args::size(&value).map_err(with_key)?,
                "eye" => v.eye = Some(args::vec3(&value).map_err(with_key)?),
                "target" => v.target = Some(args::vec3(&value).map_err(with_key)?),
                "up" => v.up = args::vec3(&value).map_err(with_key)?,
                "fov" => v.fov = number(&key, &value)?,
                "ortho" => v.ortho = Some(number(&key, &value)?),
                "tf" => v.tf = Some(value),
                "window" => v.window = Some(args::pair(&value).map_err(with_key)?),
                "shading" => {
                    v.shading = match value.as_str() {
                        "none" => Shading::None,
                        "phong" => Shading::Phong,
                        "scatter" => Shading::Scatter,
                        _ => {
                            return Err(format!("shading: none, phong or scatter, got {value:?}"));
                        }
                    }
                }
                "lod-bias" => v.lod_bias = number(&key, &value)?,
                "step" => v.step = number(&key, &value)?,
                "spp" => v.spp = number(&key, &value)?,
                "termination" => v.termination = number(&key, &value)?,
                "background" => v.background = Some(args::rgba(&value).map_err(with_key)?),
                "amplify" => v.amplify = Some(args::amplify(&value).map_err(with_key)?),
                "light" => v.light = Some(args::light(&value).map_err(with_key)?),
                "phase" => v.phase = number(&key, &value)?,
                "ambient" => v.ambient = number(&key, &value)?,
                "emission" => v.emission = number(&key, &value)?,
                "shadow-cone" => v.shadow_cone = args::shadow_cone(&value).map_err(with_key)?.0,
                "aperture" => v.aperture = number(&key, &value)?,
                "focus" => v.focus = Some(number(&key, &value)?),
                "node-pool" => state.node_pool = Some(args::bytes(&value).map_err(with_key)?),
                "brick-pool" => state.brick_pool = Some(args::bytes(&value).map_err(with_key)?),
                _ => {
                    return Err(format!(
                        "unknown URL parameter {key:?} (known: {})",
                        KEYS.join(", ")
                    ));
                }
            }
        }
        state.view.validate()?;
        Ok(state)
    }

    /// The pairs of this state with `camera` and the transfer function's `tf`/`window` as they are now:
    /// what [`Self::query`] and [`Self::render_command`] write.
    fn pairs(
        &self,
        camera: &Camera,
        tf: Option<&str>,
        window: [f64; 2],
    ) -> Vec<(&'static str, String)> {
        let (w, h) = self.view.size;
        let mut out = vec![
            ("source", self.source.clone()),
            ("size", format!("{w}x{h}")),
            ("eye", vec3(camera.eye)),
            ("target", vec3(camera.target)),
            ("up", vec3(camera.up)),
        ];
        match camera.projection {
            Projection::Perspective { fov_y_degrees } => {
                out.push(("fov", fov_y_degrees.to_string()))
            }
            Projection::Orthographic { width } => out.push(("ortho", width.to_string())),
        }
        if let Some(tf) = tf {
            out.push(("tf", tf.to_string()));
        }
        out.push(("window", format!("{},{}", window[0], window[1])));
        match self.view.shading {
            Shading::None => out.push(("shading", "none".into())),
            Shading::Phong => {}
            Shading::Scatter => {
                out.push(("shading", "scatter".into()));
                // The light as the view has it, printed where it differs from the default light of
                // the camera printed (which comes from over that camera's shoulder).
                if let Some(lighting) = options::lighting(&self.view, camera) {
                    for (flag, value) in lighting_flags(&lighting, camera) {
                        out.push((flag.trim_start_matches('-'), value));
                    }
                }
            }
        }
        if self.view.spp != ViewOptions::default().spp {
            out.push(("spp", self.view.spp.to_string()));
        }
        // Depth of field only when on: a pinhole view's link stays as it was.
        if self.view.aperture > 0.0 {
            out.push(("aperture", self.view.aperture.to_string()));
            if let Some(focus) = self.view.focus {
                out.push(("focus", focus.to_string()));
            }
        }
        out
    }

    /// The query string (with `?`) of this view now: a link that opens it again.
    pub fn query(&self, camera: &Camera, tf: Option<&str>, window: [f64; 2]) -> String {
        // Keep `,` and `/` readable; escape what would end a pair or the query.
        const VALUE: &AsciiSet = &CONTROLS
            .add(b' ')
            .add(b'&')
            .add(b'#')
            .add(b'+')
            .add(b'%')
            .add(b'=');
        let mut q = String::from("?");
        for (i, (k, v)) in self.pairs(camera, tf, window).iter().enumerate() {
            if i > 0 {
                q.push('&');
            }
            let _ = write!(q, "{k}={}", utf8_percent_encode(v, VALUE));
        }
        q
    }

    /// The same view as a `gigavox render` command line (the viewer's "copy as `gigavox render`").
    pub fn render_command(&self, camera: &Camera, tf: Option<&str>, window: [f64; 2]) -> String {
        let mut line = String::from("gigavox render");
        for (k, v) in self.pairs(camera, tf, window) {
            let quoted = shell_quote(&v);
            if k == "source" {
                let _ = write!(line, " {quoted}");
            } else {
                let _ = write!(line, " --{k} {quoted}");
            }
        }
        line
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn the_issue_example_parses_with_the_cli_syntax() {
        let s = UrlState::parse(
            "?source=sponge&size=320x240&eye=1.6,-1.2,1.1&target=0.5,0.5,0.5&tf=bone&window=0,4095",
        )
        .unwrap();
        assert_eq!(s.source, "sponge");
        assert_eq!(s.view.size, (320, 240));
        assert_eq!(s.view.eye, Some(Vec3::new(1.6, -1.2, 1.1)));
        assert_eq!(s.view.target, Some(Vec3::splat(0.5)));
        assert_eq!(s.view.tf.as_deref(), Some("bone"));
        assert_eq!(s.view.window, Some([0.0, 4095.0]));
        // Everything else keeps `gigavox render`'s defaults.
        assert_eq!(s.view.spp, ViewOptions::default().spp);
        assert_eq!(UrlState::parse("").unwrap(), UrlState::default());
    }

    #[test]
    fn bad_values_and_unknown_keys_name_the_key() {
        for (q, key) in [
            ("size=320", "size"),
            ("eye=1,2", "eye"),
            ("window=a,b", "window"),
            ("shading=flat", "shading"),
            ("spp=0", "--spp"),
            ("colour=red", "colour"),
            ("brick-pool=12parsecs", "brick-pool"),
            ("light=0,0,0", "light"),
            ("light=1,2", "light"),
            ("phase=1", "--phase"),
            ("phase=x", "phase"),
            ("ambient=-1", "--ambient"),
            ("emission=-0.5", "--emission"),
            ("shadow-cone=95", "shadow-cone"),
            ("shadow-cone=abc", "shadow-cone"),
            ("aperture=-0.1", "--aperture"),
            ("aperture=wide", "aperture"),
            ("focus=0", "--focus"),
        ] {
            let e = UrlState::parse(q).unwrap_err();
            assert!(e.contains(key), "{q}: {e}");
        }
    }

    #[test]
    fn a_query_written_reads_back_as_the_same_view() {
        let mut s = UrlState::parse("source=http://h:8000/bunny.zarr&size=64x48&spp=2").unwrap();
        let camera = Camera {
            eye: Vec3::new(400.0, -150.5, 90.0),
            target: Vec3::new(86.0, 86.0, 90.0),
            up: Vec3::new(0.0, 0.0, -1.0),
            projection: Projection::Perspective {
                fov_y_degrees: 12.0,
            },
        };
        let q = s.query(&camera, Some("bone"), [0.0, 4095.0]);
        let back = UrlState::parse(&q).unwrap();
        assert_eq!(back.source, "http://h:8000/bunny.zarr");
        assert_eq!(back.view.eye, Some(camera.eye));
        assert_eq!(back.view.target, Some(camera.target));
        assert_eq!(back.view.up, camera.up);
        assert_eq!(back.view.fov, 12.0);
        assert_eq!(back.view.tf.as_deref(), Some("bone"));
        assert_eq!(back.view.spp, 2);
        s.view.tf = Some("bone".into());
        let cmd = s.render_command(&camera, Some("bone"), [0.0, 4095.0]);
        assert!(
            cmd.starts_with(
                "gigavox render http://h:8000/bunny.zarr --size 64x48 --eye 400,-150.5,90"
            ),
            "{cmd}"
        );
        assert!(cmd.contains("--tf bone --window 0,4095"), "{cmd}");
        assert!(!q.contains("aperture") && !q.contains("focus"), "{q}");
    }

    #[test]
    fn the_lens_round_trips_through_the_query_and_the_command() {
        let s = UrlState::parse("source=sponge&aperture=0.025&focus=2.75").unwrap();
        assert_eq!((s.view.aperture, s.view.focus), (0.025, Some(2.75)));
        let camera = Camera::framing(Vec3::ONE);
        let q = s.query(&camera, None, [0.0, 1.0]);
        let back = UrlState::parse(&q).unwrap();
        assert_eq!((back.view.aperture, back.view.focus), (0.025, Some(2.75)));
        let cmd = s.render_command(&camera, None, [0.0, 1.0]);
        assert!(cmd.ends_with("--aperture 0.025 --focus 2.75"), "{cmd}");
        // The focus alone (the default aperture 0) parses, and has nothing to say in a link.
        let focus_only = UrlState::parse("focus=3").unwrap();
        assert_eq!(focus_only.view.focus, Some(3.0));
        assert!(
            !focus_only
                .query(&camera, None, [0.0, 1.0])
                .contains("focus")
        );
    }

    fn camera() -> Camera {
        Camera {
            eye: Vec3::new(3.0, 1.5, 2.0),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 30.0,
            },
        }
    }

    #[test]
    fn the_scatter_keys_parse_with_the_cli_syntax() {
        let s = UrlState::parse(
            "shading=scatter&light=1,2,3,1,0.5,0&phase=-0.25&ambient=0.3&emission=1.5&shadow_cone=off",
        )
        .unwrap();
        let v = &s.view;
        assert_eq!(v.shading, Shading::Scatter);
        let light = v.light.expect("a light");
        assert_eq!(light.direction, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(light.radiance, [1.0, 0.5, 0.0]);
        assert_eq!((v.phase, v.ambient, v.emission), (-0.25, 0.3, 1.5));
        assert_eq!(v.shadow_cone, None);
        let s = UrlState::parse("shading=scatter&shadow-cone=0").unwrap();
        assert_eq!(s.view.shadow_cone, Some(0.0));
        assert_eq!(s.view.light, None);
    }

    #[test]
    fn a_scatter_query_reads_back_as_the_same_light() {
        let camera = camera();
        // Defaults print only the shading (the default light is the printed camera's).
        let s = UrlState::parse("shading=scatter").unwrap();
        let q = s.query(&camera, None, [0.0, 1.0]);
        assert!(q.contains("shading=scatter"), "{q}");
        for key in ["light", "phase", "ambient", "emission", "shadow-cone"] {
            assert!(!q.contains(&format!("&{key}=")), "{key} in {q}");
        }
        let s = UrlState::parse(
            "shading=scatter&light=0,1,0,2,2,2&phase=0.6&ambient=0&emission=0.5&shadow-cone=10.5",
        )
        .unwrap();
        let q = s.query(&camera, None, [0.0, 1.0]);
        let back = UrlState::parse(&q).unwrap();
        assert_eq!(back.view.shading, Shading::Scatter);
        let lit = |s: &UrlState| options::lighting(&s.view, &camera).unwrap();
        assert_eq!(lit(&back), lit(&s), "{q}");
        let cmd = s.render_command(&camera, None, [0.0, 1.0]);
        assert!(
            cmd.contains(
                "--shading scatter --light 0,1,0,2,2,2 --phase 0.6 --ambient 0 --emission 0.5 \
                 --shadow-cone 10.5"
            ),
            "{cmd}"
        );
        // A light made explicit (as the viewer writes an edited one back) and then seen from another
        // camera is printed, so the link lights the volume as the page did.
        let mut s = UrlState::parse("shading=scatter&shadow-cone=off").unwrap();
        let first = lit(&s);
        s.view.set_lighting(&first);
        let moved = Camera {
            eye: Vec3::new(-2.0, 0.5, 0.5),
            ..camera
        };
        let q = s.query(&moved, None, [0.0, 1.0]);
        assert!(
            q.contains("&light=") && q.contains("&shadow-cone=off"),
            "{q}"
        );
        let back = UrlState::parse(&q).unwrap();
        let again = options::lighting(&back.view, &moved).unwrap();
        assert!(
            (Vec3::from(again.direction) - Vec3::from(first.direction)).length() < 1e-6,
            "{q}"
        );
    }
}
