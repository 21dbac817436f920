//! What the next frame renders: the rule that keeps the viewer interactive and still converges.
//!
//! - **Moving** (the camera or the transfer function changed): render interactive frames at a resolution
//!   scale `s` (each axis) chosen to hold the target frame rate. The cost of a full-resolution frame is
//!   estimated from every frame rendered, `c ← 0.7·c + 0.3·t/s²` (a frame at scale `s` that took `t`
//!   seconds; the cost is proportional to the pixel count), and a moving frame uses
//!   `s = clamp(√(T/c), 1/8, 1)` with `T = 0.8 / target_fps` (80% of the frame for the rays, the rest for
//!   the window). The default target is 20 fps. The average keeps the scale from oscillating when frame
//!   times vary.
//! - **Refining** once a frame of the current view has arrived: the still of the view at full
//!   resolution — `Session`'s still, the same as `gigavox render` runs: passes until every ray is done
//!   (rays that stopped at missing data resume, so it converges whatever the pools), then each jittered
//!   sub-pixel position of `--spp`, averaged. Its passes are shown as they come; the window orders it
//!   only after the view has stayed unchanged for [`SETTLE`], so a drag that pauses between mouse events
//!   does not start one.
//! - **Converged** with the still's image: nothing more is rendered until something changes.
//!
//! Production is asynchronous throughout: interactive frames never wait for producers, a frame just
//! shows what is resident.
//!
//! Frames are rendered on the render worker while the window goes on, so a frame may arrive for a view
//! that has changed since ([`Refiner::absorb_stale`]): it still measures the cost of a frame and is
//! shown until the current view's first frame arrives. A still whose view changed gives up.

use std::time::Duration;

use gigavox::render::Image;
use web_time::Instant;

pub const MIN_SCALE: f32 = 1.0 / 8.0;

/// How long the view must stay unchanged before its still starts.
pub const SETTLE: Duration = Duration::from_millis(150);

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    Moving,
    Refining,
    Converged,
}

/// One order to the renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pass {
    pub width: u32,
    pub height: u32,
    pub scale: f32,
    /// The still of the view at full resolution, not an interactive frame.
    pub still: bool,
}

#[derive(Debug)]
pub struct Refiner {
    full: (u32, u32),
    target_seconds: f64,
    scale: f32,
    /// Estimated seconds of a full-resolution frame (`None` before the first frame).
    full_cost: Option<f64>,
    phase: Phase,
    /// Passes of the current still shown so far.
    still_passes: u32,
    /// The latest image worth showing.
    shown: Option<Image>,
    /// Changes of the view so far: orders carry it, so what comes back for an older view is known.
    generation: u64,
    /// When the view, unchanged since, will have settled ([`SETTLE`]).
    settle_until: Option<Instant>,
}

impl Refiner {
    pub fn new(full: (u32, u32), target_fps: f32) -> Self {
        Self {
            full,
            target_seconds: 0.8 / target_fps as f64,
            scale: 1.0,
            full_cost: None,
            phase: Phase::Moving,
            still_passes: 0,
            shown: None,
            generation: 0,
            settle_until: None,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// Passes of the still at work shown so far.
    pub fn still_passes(&self) -> u32 {
        self.still_passes
    }

    pub fn converged(&self) -> bool {
        self.phase == Phase::Converged
    }

    /// Something the image depends on changed: start over (at the moving scale), in a new generation,
    /// and let the still wait until the view has settled.
    pub fn invalidate(&mut self) {
        self.phase = Phase::Moving;
        self.still_passes = 0;
        self.generation += 1;
        self.settle_until = Some(Instant::now() + SETTLE);
    }

    /// How many times the view has changed: the tag of what is ordered now.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// How much longer the view must stay unchanged before its still may start; `None` once it has
    /// settled.
    pub fn settle_wait(&self) -> Option<Duration> {
        let left = self.settle_until?.saturating_duration_since(Instant::now());
        (!left.is_zero()).then_some(left)
    }

    /// What to order now: [`Self::next`], except that the still waits for the view to settle.
    pub fn order(&self) -> Option<Pass> {
        if self.phase == Phase::Refining && self.settle_wait().is_some() {
            return None;
        }
        self.next()
    }

    /// What to render now; `None` when converged.
    pub fn next(&self) -> Option<Pass> {
        let (w, h) = self.full;
        match self.phase {
            Phase::Converged => None,
            Phase::Moving => {
                let s = self.scale;
                let dim = |d: u32| ((d as f32 * s).round() as u32).clamp(1, d);
                Some(Pass {
                    width: dim(w),
                    height: dim(h),
                    scale: s,
                    still: false,
                })
            }
            Phase::Refining => Some(Pass {
                width: w,
                height: h,
                scale: 1.0,
                still: true,
            }),
        }
    }

    /// Takes the interactive frame rendered for `pass` (of the current view); `render_seconds` is the
    /// time its rays took. The still comes next.
    pub fn absorb(&mut self, pass: Pass, image: Image, render_seconds: f64) {
        self.measure(pass, render_seconds);
        if self.phase == Phase::Moving {
            self.shown = Some(image);
            self.phase = Phase::Refining;
        }
    }

    /// Takes a frame rendered for a view that has changed since it was ordered (see the module docs).
    pub fn absorb_stale(&mut self, pass: Pass, image: Image, render_seconds: f64) {
        self.measure(pass, render_seconds);
        self.shown = Some(image);
    }

    /// Shows a pass of the current view's still.
    pub fn absorb_still_pass(&mut self, image: Image) {
        if self.phase == Phase::Refining {
            self.shown = Some(image);
            self.still_passes += 1;
        }
    }

    /// The current view's still is done: its image is the converged view.
    pub fn absorb_still(&mut self, image: Image) {
        if self.phase == Phase::Refining {
            self.shown = Some(image);
            self.phase = Phase::Converged;
        }
    }

    /// Folds a frame's time into the estimated cost of a full-resolution frame and the moving scale.
    fn measure(&mut self, pass: Pass, render_seconds: f64) {
        let cost = render_seconds.max(1e-6) / (pass.scale as f64 * pass.scale as f64);
        let cost = match self.full_cost {
            None => cost,
            Some(c) => 0.7 * c + 0.3 * cost,
        };
        self.full_cost = Some(cost);
        self.scale = ((self.target_seconds / cost).sqrt() as f32).clamp(MIN_SCALE, 1.0);
    }

    /// The image to show: the converged still, its latest pass, or the latest frame.
    pub fn shown(&self) -> Option<&Image> {
        self.shown.as_ref()
    }

    /// The converged view, if it is there.
    pub fn converged_image(&self) -> Option<&Image> {
        self.shown.as_ref().filter(|_| self.converged())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, v: f32) -> Image {
        Image {
            width: w,
            height: h,
            rgba: vec![[v; 4]; (w * h) as usize],
            depth: vec![0.0; (w * h) as usize],
        }
    }

    #[test]
    fn the_moving_scale_follows_the_averaged_cost_of_a_full_frame() {
        let mut r = Refiner::new((400, 200), 20.0);
        let pass = r.next().unwrap();
        assert_eq!((pass.width, pass.height, pass.still), (400, 200, false));
        // T = 0.04 s; a full frame of 0.16 s → scale √(0.04/0.16) = 0.5.
        r.absorb(pass, image(400, 200, 0.0), 0.16);
        assert!((r.scale() - 0.5).abs() < 1e-6);
        r.invalidate();
        let pass = r.next().unwrap();
        assert_eq!((pass.width, pass.height), (200, 100));
        // A frame at scale ½ taking 0.01 s costs 0.04 s at full size: c = 0.7·0.16 + 0.3·0.04 = 0.124.
        r.absorb(pass, image(200, 100, 0.0), 0.01);
        assert!(
            (r.scale() - (0.04f32 / 0.124).sqrt()).abs() < 1e-5,
            "{}",
            r.scale()
        );
        // Very fast frames bring it back to 1, never above; very slow ones stop at 1/8.
        for _ in 0..20 {
            r.invalidate();
            let pass = r.next().unwrap();
            r.absorb(pass, image(pass.width, pass.height, 0.0), 1e-5);
        }
        assert_eq!(r.scale(), 1.0);
        for _ in 0..40 {
            r.invalidate();
            let pass = r.next().unwrap();
            r.absorb(pass, image(pass.width, pass.height, 0.0), 100.0);
        }
        assert_eq!(r.scale(), MIN_SCALE);
        r.invalidate();
        assert_eq!(r.next().unwrap().width, 50);
    }

    #[test]
    fn a_changed_view_is_a_new_generation_whose_still_waits_to_settle() {
        let mut r = Refiner::new((4, 2), 20.0);
        assert_eq!((r.generation(), r.settle_wait()), (0, None));
        r.invalidate();
        assert_eq!(r.generation(), 1);
        // Moving frames are ordered at once; the still only after SETTLE unchanged.
        let p = r.order().unwrap();
        assert!(!p.still);
        r.absorb(p, image(4, 2, 1.0), 0.01);
        assert_eq!(r.phase(), Phase::Refining);
        assert!(r.settle_wait().is_some_and(|w| w <= SETTLE));
        assert_eq!(r.order(), None);
        assert!(
            r.next().is_some_and(|p| p.still),
            "next() names the still regardless"
        );
        std::thread::sleep(SETTLE);
        assert_eq!(r.settle_wait(), None);
        assert!(r.order().is_some_and(|p| p.still));
    }

    #[test]
    fn a_frame_of_the_view_then_its_still_converges_it() {
        let mut r = Refiner::new((4, 2), 20.0);
        let p = r.next().unwrap();
        r.absorb(p, image(4, 2, 9.0), 0.01);
        assert_eq!(r.phase(), Phase::Refining);
        let still = r.next().unwrap();
        assert_eq!((still.width, still.height, still.still), (4, 2, true));
        r.absorb_still_pass(image(4, 2, 1.0));
        r.absorb_still_pass(image(4, 2, 2.0));
        assert_eq!(r.still_passes(), 2);
        assert_eq!(
            r.shown().unwrap().rgba[0],
            [2.0; 4],
            "the latest pass is shown"
        );
        assert!(r.converged_image().is_none());
        r.absorb_still(image(4, 2, 3.0));
        assert!(r.converged());
        assert!(r.next().is_none());
        assert_eq!(r.converged_image().unwrap().rgba[0], [3.0; 4]);
        r.invalidate();
        assert_eq!(r.phase(), Phase::Moving);
        assert!(r.converged_image().is_none());
        assert!(!r.next().unwrap().still);
    }

    #[test]
    fn a_frame_or_still_for_a_view_changed_since_is_shown_and_timed_but_converges_nothing() {
        let mut r = Refiner::new((4, 2), 20.0);
        let p = r.next().unwrap();
        r.absorb(p, image(4, 2, 1.0), 0.01);
        // The camera moves while the still renders: its passes and its end arrive afterwards.
        r.invalidate();
        r.absorb_still_pass(image(4, 2, 7.0));
        r.absorb_still(image(4, 2, 7.0));
        assert_eq!(r.phase(), Phase::Moving, "still waiting for the new view");
        assert_eq!(r.shown().unwrap().rgba[0], [1.0; 4]);
        // A frame ordered before the move arrives after it: shown and timed, no phase change.
        let p = r.next().unwrap();
        r.invalidate();
        r.absorb_stale(p, image(4, 2, 5.0), 0.64);
        assert_eq!(r.phase(), Phase::Moving);
        assert_eq!(
            r.shown().unwrap().rgba[0],
            [5.0; 4],
            "the latest image is shown"
        );
        // It timed a full frame: c = 0.7·0.01 + 0.3·0.64 = 0.199 s → scale √(0.04/0.199).
        assert!((r.scale() - (0.04f32 / 0.199).sqrt()).abs() < 1e-5);
    }
}
