//! What a ray accumulates, front to back: its premultiplied colour, transmittance and depth
//! ([`Accum`]), its previous sample ([`Prev`]), all it carries from sample to sample while marching
//! ([`Marching`]) and between the passes of a still ([`RayState`]).

use glam::{Vec3, Vec4};

use super::FrameConstants;
use super::sample::LastData;
use crate::render::transfer::Segment;

/// Where a ray of a still stands between passes: everything the march carries from one sample to the
/// next, so a resumed ray continues exactly as if it had never stopped.
#[derive(Clone, Copy, Debug)]
pub struct RayState {
    pub(super) status: RayStatus,
    t: f32,
    accum: Accum,
    prev: Option<Prev>,
    prev_transparent: bool,
    /// The windowed field at `t` read from the border of the data region the ray left just before it
    /// stopped: what that region's bricks (no longer held) would give a transparent node entered at `t`.
    border_x: Option<f32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum RayStatus {
    /// Not cast yet.
    Fresh,
    /// Stopped at `t` for data that was not resident.
    Stopped,
    /// Left the volume or reached the termination opacity: its pixel is final.
    Done,
}

impl Default for RayState {
    fn default() -> Self {
        Self {
            status: RayStatus::Fresh,
            t: 0.0,
            accum: Accum {
                colour: Vec3::ZERO,
                transmittance: 1.0,
                depth: f32::INFINITY,
            },
            prev: None,
            prev_transparent: true,
            border_x: None,
        }
    }
}

impl RayState {
    /// True once the ray's pixel is final.
    pub fn is_done(&self) -> bool {
        self.status == RayStatus::Done
    }

    /// Premultiplied RGBA over `background` of what the ray has accumulated so far.
    pub(super) fn rgba(&self, background: [f32; 4]) -> [f32; 4] {
        let (c, tr) = (self.accum.colour, self.accum.transmittance);
        [
            c.x + tr * background[0],
            c.y + tr * background[1],
            c.z + tr * background[2],
            (1.0 - tr) + tr * background[3],
        ]
    }

    /// World distance at which the ray reached the depth opacity (∞ if it has not).
    pub(super) fn depth(&self) -> f32 {
        self.accum.depth
    }
}

/// Premultiplied colour, transmittance, and the `t` at which the opacity first reached the depth
/// opacity (∞ until then).
#[derive(Clone, Copy, Debug)]
pub(super) struct Accum {
    colour: Vec3,
    transmittance: f32,
    depth: f32,
}

impl Accum {
    /// Composites a segment ending at `t` behind what is there.
    #[inline]
    pub(super) fn add(&mut self, seg: Segment, t: f32, depth_opacity: f32) {
        if seg.alpha > 0.0 {
            self.colour += Vec3::from(seg.rgb) * (self.transmittance * seg.alpha);
            self.transmittance *= 1.0 - seg.alpha;
            if self.depth.is_infinite() && 1.0 - self.transmittance >= depth_opacity {
                self.depth = t;
            }
        }
    }

    #[inline]
    pub(super) fn opacity(&self) -> f32 {
        1.0 - self.transmittance
    }
}

/// The previous sample of a ray: position, transfer-function coordinate and its integral entry.
#[derive(Clone, Copy, Debug)]
pub(super) struct Prev {
    pub(super) t: f32,
    pub(super) x: f32,
    pub(super) integral: Vec4,
    /// `x` stands in for an unknown value (the end of a skipped transparent node).
    pub(super) estimated: bool,
}

/// A ray while it marches: where it is, what it has accumulated, and what the next segment starts from.
#[derive(Clone, Copy)]
pub(super) struct Marching<'d> {
    pub(super) t: f32,
    pub(super) accum: Accum,
    pub(super) prev: Option<Prev>,
    /// The previous sample may be transparent (σ = 0): only then can a transparent cell be skipped.
    pub(super) prev_transparent: bool,
    /// The data region the ray just left, whose brick border still covers the next half voxel.
    pub(super) last_data: Option<LastData<'d>>,
}

impl<'d> Marching<'d> {
    /// Takes up `state`: from the volume entry `t_near` if the ray is fresh.
    pub(super) fn resume(state: &RayState, t_near: f32) -> Self {
        Self {
            t: if state.status == RayStatus::Fresh {
                t_near
            } else {
                state.t
            },
            accum: state.accum,
            prev: state.prev,
            prev_transparent: state.prev_transparent,
            last_data: state.border_x.map(LastData::Value),
        }
    }

    /// Crosses a region with nothing resident (only before the root brick exists) to `t_next`: as
    /// transparent, with no previous sample to join.
    pub(super) fn cross_nothing(&mut self, t_next: f32) {
        self.prev = None;
        self.prev_transparent = true;
        self.last_data = None;
        self.t = t_next;
    }

    /// The state of a ray stopped at `p = p(t)` for data that is not resident: what the last data
    /// region's bricks give there is kept as a value, since they may be gone when the ray resumes.
    pub(super) fn stopped(&self, frame: &FrameConstants, p: Vec3) -> RayState {
        RayState {
            status: RayStatus::Stopped,
            t: self.t,
            accum: self.accum,
            prev: self.prev,
            prev_transparent: self.prev_transparent,
            border_x: self.last_data.map(|last| last.value(frame, p, self.t)),
        }
    }

    /// The state of a ray whose pixel is final.
    pub(super) fn finished(&self) -> RayState {
        RayState {
            status: RayStatus::Done,
            t: self.t,
            accum: self.accum,
            prev: self.prev,
            prev_transparent: self.prev_transparent,
            border_x: None,
        }
    }
}
