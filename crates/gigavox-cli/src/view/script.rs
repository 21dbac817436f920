//! `--script FILE.json`: timed camera moves and key presses, for tests and demos.
//!
//! The file is a JSON list of steps, each with the frame it happens at and exactly one action:
//!
//! ```json
//! [
//!   {"at_frame": 0,  "orbit": [30, 0]},
//!   {"at_frame": 5,  "orbit": [60, 10]},
//!   {"at_frame": 10, "zoom": 1.25},
//!   {"at_frame": 12, "pan": [0.1, 0]},
//!   {"at_frame": 14, "fly": [0.2, 0, 0.05]},
//!   {"at_frame": 16, "look": [10, -5]},
//!   {"at_frame": 20, "key": "S"}
//! ]
//! ```
//!
//! `orbit` is `[yaw, pitch]` in degrees, `pan` `[dx, dy]` in fractions of the view's height, `zoom` a
//! factor (> 1 moves closer), `fly` `[forward, right, up]` in world units, `look` `[yaw, pitch]` in
//! degrees about the eye — the moves of [`super::navigation`]. `key` presses one of the viewer's keys:
//! `R` (reset the camera), `S` (screenshot), `C` (print the camera as a `gigavox render` command), `H`
//! (toggle the key help), `F` (toggle fly mode). Frames count the frames rendered, from 0: the steps
//! due at frame `f` apply after `f` frames have arrived from the render worker and before the next is
//! ordered, so a script plays the same way however fast the machine is; steps at the same frame apply in
//! file order.

use std::path::Path;

use anyhow::Context;

use crate::UserError;
use crate::error::user;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    Orbit([f32; 2]),
    Pan([f32; 2]),
    Zoom(f32),
    Fly([f32; 3]),
    Look([f32; 2]),
    Key(Key),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    Reset,
    Screenshot,
    CopyCamera,
    Help,
    Fly,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub at_frame: u32,
    pub action: Action,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStep {
    at_frame: u32,
    orbit: Option<[f32; 2]>,
    pan: Option<[f32; 2]>,
    zoom: Option<f32>,
    fly: Option<[f32; 3]>,
    look: Option<[f32; 2]>,
    key: Option<String>,
}

/// Steps sorted by frame (stable: file order within a frame).
#[derive(Debug, Clone, Default)]
pub struct Script {
    steps: Vec<Step>,
    next: usize,
}

pub fn load(path: &Path) -> anyhow::Result<Script> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| UserError(format!("--script {}: {e}", path.display())))?;
    parse(&text).with_context(|| format!("--script {}", path.display()))
}

pub fn parse(text: &str) -> anyhow::Result<Script> {
    let raw: Vec<RawStep> = serde_json::from_str(text).map_err(|e| user(e.to_string()))?;
    let mut steps = Vec::with_capacity(raw.len());
    for (i, r) in raw.into_iter().enumerate() {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        let mut actions = Vec::new();
        if let Some(o) = r.orbit {
            if !finite(&o) {
                return Err(user(format!("step {i}: orbit must be finite")));
            }
            actions.push(Action::Orbit(o));
        }
        if let Some(p) = r.pan {
            if !finite(&p) {
                return Err(user(format!("step {i}: pan must be finite")));
            }
            actions.push(Action::Pan(p));
        }
        if let Some(z) = r.zoom {
            if !(z.is_finite() && z > 0.0) {
                return Err(user(format!(
                    "step {i}: zoom must be positive and finite (got {z})"
                )));
            }
            actions.push(Action::Zoom(z));
        }
        if let Some(f) = r.fly {
            if !finite(&f) {
                return Err(user(format!("step {i}: fly must be finite")));
            }
            actions.push(Action::Fly(f));
        }
        if let Some(l) = r.look {
            if !finite(&l) {
                return Err(user(format!("step {i}: look must be finite")));
            }
            actions.push(Action::Look(l));
        }
        if let Some(k) = &r.key {
            let key = match k.to_ascii_uppercase().as_str() {
                "R" => Key::Reset,
                "S" => Key::Screenshot,
                "C" => Key::CopyCamera,
                "H" | "?" => Key::Help,
                "F" => Key::Fly,
                _ => {
                    return Err(user(format!(
                        "step {i}: unknown key {k:?} (use R, S, C, H or F)"
                    )));
                }
            };
            actions.push(Action::Key(key));
        }
        if actions.len() != 1 {
            return Err(user(format!(
                "step {i}: give exactly one of orbit, pan, zoom, fly, look, key (got {})",
                actions.len()
            )));
        }
        steps.push(Step {
            at_frame: r.at_frame,
            action: actions[0],
        });
    }
    steps.sort_by_key(|s| s.at_frame);
    Ok(Script { steps, next: 0 })
}

impl Script {
    /// The steps due at or before `frame` that have not been played yet.
    pub fn due(&mut self, frame: u32) -> Vec<Action> {
        let mut out = Vec::new();
        while let Some(s) = self.steps.get(self.next) {
            if s.at_frame > frame {
                break;
            }
            out.push(s.action);
            self.next += 1;
        }
        out
    }

    pub fn finished(&self) -> bool {
        self.next >= self.steps.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_play_in_frame_order() {
        let mut s = parse(
            r#"[{"at_frame": 3, "zoom": 2}, {"at_frame": 0, "orbit": [1, 2]}, {"at_frame": 3, "key": "r"}, {"at_frame": 9, "key": "?"}]"#,
        )
        .unwrap();
        assert_eq!(s.due(0), vec![Action::Orbit([1.0, 2.0])]);
        assert!(s.due(2).is_empty());
        assert!(!s.finished());
        assert_eq!(s.due(5), vec![Action::Zoom(2.0), Action::Key(Key::Reset)]);
        assert_eq!(s.due(9), vec![Action::Key(Key::Help)]);
        assert!(s.finished());
    }

    #[test]
    fn bad_steps_are_user_errors() {
        for bad in [
            r#"[{"at_frame": 0}]"#,
            r#"[{"at_frame": 0, "zoom": 2, "orbit": [1, 1]}]"#,
            r#"[{"at_frame": 0, "zoom": -1}]"#,
            r#"[{"at_frame": 0, "key": "Q"}]"#,
            r#"[{"at_frame": 0, "spin": 1}]"#,
            r#"{"at_frame": 0}"#,
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.is::<UserError>(), "{bad}: {e}");
        }
    }
}
