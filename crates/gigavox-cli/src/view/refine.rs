//! What the next frame renders: the rule that keeps the viewer interactive and still converges.
//!
//! - **Moving** (the camera or the transfer function changed this frame): render at a resolution scale
//!   `s` (each axis) chosen to hold the target frame rate. The cost of a full-resolution frame is
//!   estimated from every frame rendered, `c ← 0.7·c + 0.3·t/s²` (a frame at scale `s` that took `t`
//!   seconds; the cost is proportional to the pixel count), and a moving frame uses
//!   `s = clamp(√(T/c), 1/8, 1)` with `T = 0.8 / target_fps` (80% of the frame for the rays, the rest for
//!   the window). The default target is 20 fps. The average keeps the scale from oscillating when frame
//!   times vary.
//! - **Still**: render at full resolution with the pixel-centre ray until a frame is *complete* — it asked
//!   for nothing and no production is pending — then the same for each jittered sub-pixel position
//!   `subpixel::offset(k)`, `k = 1 … spp−1`, averaging the complete frames (premultiplied RGBA, as
//!   `Session::render_still` does, so the converged view equals `gigavox render` of the same camera).
//! - **Converged** once `spp` complete frames are averaged: nothing more is rendered until something
//!   changes.
//!
//! Production is asynchronous throughout: frames never wait for producers, a frame that is not complete
//! just shows what is resident and is rendered again.
//!
//! Frames are rendered on the render worker while the window goes on, so a frame may arrive for a view
//! that has changed since ([`Refiner::absorb_stale`]): it still measures the cost of a frame and is
//! shown until the current view's first frame arrives, but it is no sample of the current view.

use gigavox::render::Image;
use gigavox::render::subpixel;

pub const MIN_SCALE: f32 = 1.0 / 8.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    Moving,
    /// Full resolution, converging sub-pixel sample `k`.
    Refining {
        k: u32,
    },
    Converged,
}

/// One frame's order to the renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pass {
    pub width: u32,
    pub height: u32,
    pub subpixel: [f32; 2],
    pub scale: f32,
}

#[derive(Debug)]
pub struct Refiner {
    full: (u32, u32),
    spp: u32,
    target_seconds: f64,
    scale: f32,
    /// Estimated seconds of a full-resolution frame (`None` before the first frame).
    full_cost: Option<f64>,
    phase: Phase,
    sum: Option<Image>,
    samples: u32,
    /// The latest image worth showing (the mean while supersampling).
    shown: Option<Image>,
    /// `shown` is of the current view (not a frame that arrived after the view changed).
    shown_current: bool,
}

impl Refiner {
    pub fn new(full: (u32, u32), spp: u32, target_fps: f32) -> Self {
        Self {
            full,
            spp: spp.max(1),
            target_seconds: 0.8 / target_fps as f64,
            scale: 1.0,
            full_cost: None,
            phase: Phase::Refining { k: 0 },
            sum: None,
            samples: 0,
            shown: None,
            shown_current: false,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// Complete sub-pixel samples averaged so far, and how many make a converged view.
    pub fn samples(&self) -> (u32, u32) {
        (self.samples, self.spp)
    }

    pub fn converged(&self) -> bool {
        self.phase == Phase::Converged
    }

    /// Something the image depends on changed: start over (at the moving scale).
    pub fn invalidate(&mut self) {
        self.phase = Phase::Moving;
        self.sum = None;
        self.samples = 0;
        self.shown_current = false;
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
                    subpixel: [0.5, 0.5],
                    scale: s,
                })
            }
            Phase::Refining { k } => Some(Pass {
                width: w,
                height: h,
                subpixel: subpixel::offset(k),
                scale: 1.0,
            }),
        }
    }

    /// Takes the frame rendered for `pass`: `complete` when it asked for nothing and nothing is pending;
    /// `render_seconds` is the time its rays took.
    pub fn absorb(&mut self, pass: Pass, image: Image, complete: bool, render_seconds: f64) {
        self.measure(pass, render_seconds);
        match self.phase {
            Phase::Converged => {}
            Phase::Moving => {
                self.show(image);
                // The next frame refines unless something changes again.
                self.phase = Phase::Refining { k: 0 };
            }
            Phase::Refining { k } => {
                if !complete {
                    if self.samples == 0 {
                        self.show(image);
                    }
                    return;
                }
                match self.sum.as_mut() {
                    None => self.sum = Some(image),
                    Some(acc) => {
                        for (a, b) in acc.rgba.iter_mut().zip(&image.rgba) {
                            for c in 0..4 {
                                a[c] += b[c];
                            }
                        }
                    }
                }
                self.samples += 1;
                let mut mean = self.sum.clone().expect("a sample was just added");
                if self.samples > 1 {
                    let inv = 1.0 / self.samples as f32;
                    for p in &mut mean.rgba {
                        for c in p.iter_mut() {
                            *c *= inv;
                        }
                    }
                }
                self.show(mean);
                self.phase = if k + 1 >= self.spp {
                    Phase::Converged
                } else {
                    Phase::Refining { k: k + 1 }
                };
            }
        }
    }

    /// Takes a frame rendered for a view that has changed since it was ordered (see the module docs).
    pub fn absorb_stale(&mut self, pass: Pass, image: Image, render_seconds: f64) {
        self.measure(pass, render_seconds);
        if self.samples == 0 {
            self.shown = Some(image);
            self.shown_current = false;
        }
    }

    fn show(&mut self, image: Image) {
        self.shown = Some(image);
        self.shown_current = true;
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

    /// The image to show: the mean of the complete samples, or the latest frame before there is one.
    pub fn shown(&self) -> Option<&Image> {
        self.shown.as_ref()
    }

    /// The best full-resolution image of the current view so far (the mean of the complete samples), if
    /// any.
    pub fn full_resolution(&self) -> Option<&Image> {
        self.shown
            .as_ref()
            .filter(|i| self.shown_current && (i.width, i.height) == self.full)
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
        let mut r = Refiner::new((400, 200), 1, 20.0);
        r.invalidate();
        let pass = r.next().unwrap();
        assert_eq!((pass.width, pass.height), (400, 200));
        // T = 0.04 s; a full frame of 0.16 s → scale √(0.04/0.16) = 0.5.
        r.absorb(pass, image(400, 200, 0.0), true, 0.16);
        assert!((r.scale() - 0.5).abs() < 1e-6);
        r.invalidate();
        let pass = r.next().unwrap();
        assert_eq!((pass.width, pass.height), (200, 100));
        // A frame at scale ½ taking 0.01 s costs 0.04 s at full size: c = 0.7·0.16 + 0.3·0.04 = 0.124.
        r.absorb(pass, image(200, 100, 0.0), true, 0.01);
        assert!(
            (r.scale() - (0.04f32 / 0.124).sqrt()).abs() < 1e-5,
            "{}",
            r.scale()
        );
        // Very fast frames bring it back to 1, never above; very slow ones stop at 1/8.
        for _ in 0..20 {
            r.invalidate();
            let pass = r.next().unwrap();
            r.absorb(pass, image(pass.width, pass.height, 0.0), true, 1e-5);
        }
        assert_eq!(r.scale(), 1.0);
        for _ in 0..40 {
            r.invalidate();
            let pass = r.next().unwrap();
            r.absorb(pass, image(pass.width, pass.height, 0.0), true, 100.0);
        }
        assert_eq!(r.scale(), MIN_SCALE);
        r.invalidate();
        assert_eq!(r.next().unwrap().width, 50);
    }

    #[test]
    fn still_frames_refine_then_average_complete_jittered_samples() {
        let mut r = Refiner::new((4, 2), 3, 20.0);
        assert_eq!(r.next().unwrap().subpixel, [0.5, 0.5]);
        let p = r.next().unwrap();
        r.absorb(p, image(4, 2, 9.0), false, 0.01);
        assert_eq!(r.samples(), (0, 3));
        assert!(
            r.full_resolution().is_some(),
            "an incomplete frame is shown"
        );
        r.absorb(p, image(4, 2, 1.0), true, 0.01);
        let p = r.next().unwrap();
        assert_eq!(p.subpixel, subpixel::offset(1));
        r.absorb(p, image(4, 2, 2.0), true, 0.01);
        let p = r.next().unwrap();
        assert_eq!(p.subpixel, subpixel::offset(2));
        r.absorb(p, image(4, 2, 6.0), true, 0.01);
        assert!(r.converged());
        assert!(r.next().is_none());
        assert_eq!(r.full_resolution().unwrap().rgba[0], [3.0; 4]);
        r.invalidate();
        assert_eq!(r.phase(), Phase::Moving);
        assert_eq!(r.samples(), (0, 3));
    }

    #[test]
    fn a_frame_for_a_view_changed_since_is_shown_and_timed_but_is_no_sample() {
        let mut r = Refiner::new((4, 2), 2, 20.0);
        let p = r.next().unwrap();
        r.absorb(p, image(4, 2, 1.0), true, 0.01);
        assert_eq!(r.samples(), (1, 2));
        // The camera moves while the next sample renders; that sample arrives afterwards.
        let p = r.next().unwrap();
        r.invalidate();
        r.absorb_stale(p, image(4, 2, 5.0), 0.64);
        assert_eq!(r.phase(), Phase::Moving, "still waiting for the new view");
        assert_eq!(r.samples(), (0, 2));
        assert_eq!(
            r.shown().unwrap().rgba[0],
            [5.0; 4],
            "the latest image is shown"
        );
        assert!(
            r.full_resolution().is_none(),
            "but it is not the current view's, so no screenshot takes it"
        );
        // It timed a full frame: c = 0.7·0.01 + 0.3·0.64 = 0.199 s → scale √(0.04/0.199).
        assert!((r.scale() - (0.04f32 / 0.199).sqrt()).abs() < 1e-5);
        let p = r.next().unwrap();
        r.absorb(p, image(p.width, p.height, 2.0), true, 0.01);
        let p = r.next().unwrap();
        r.absorb(p, image(4, 2, 3.0), true, 0.01);
        let p = r.next().unwrap();
        r.absorb(p, image(4, 2, 5.0), true, 0.01);
        assert!(r.converged());
        assert_eq!(r.full_resolution().unwrap().rgba[0], [4.0; 4]);
    }
}
