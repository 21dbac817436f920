//! The level-of-detail rule, defined once: which level of the tree a ray samples at distance `t`, how it
//! blends two levels, and how long its steps are. The CPU caster calls these functions; the GPU backend
//! builds its uniforms from [`Lod`] and its WGSL functions carry the same names (`lod_level`,
//! `lod_target_level`, `lod_line`, `lod_fine_weight`).
//!
//! # The rule
//!
//! A pixel's cone has diameter `c(t) = cone_base + cone_slope·t` (its footprint). A voxel of level `l` is
//! `r·N^-l` wide, `r` the root voxel's width. The *continuous level* is
//!
//! ```text
//! λ(t) = log_N( r / (lod_bias · c(t)) ) − LOD_SHIFT,     clamped to ≤ finest
//! ```
//!
//! A ray descends to the *fine* level `f = ⌈λ⌉` and samples `lerp(coarse, fine, w)` with the parent
//! ("coarse", level `f − 1`) and the fine weight `w = λ − (f − 1) ∈ (0, 1]`. With `λ = L + w` the fine
//! voxel is `lod_bias·c·N^(LOD_SHIFT − 1 + w)` wide and the coarse one `N` times that.
//!
//! Why `LOD_SHIFT = ½`: with no shift, the fine level's voxels range down to `c/N` — a third of a pixel in
//! a 27-tree — and one ray per pixel point-samples detail finer than its pixel: moiré on every data set
//! finer than the image. With the shift, the finest level sampled is never finer than `c/√N` (0.71 px for
//! N = 2, 0.58 px for N = 3) and only with a weight that goes to 0 there, while the log-weighted mean voxel
//! `w·log(fine) + (1−w)·log(coarse)` is `c·√N` for every `w`: each sample is an average over about a pixel,
//! which is what a filtered (mipmapped) image means. Jittered sub-pixel rays ([`super::subpixel`]) remove
//! the rest of the aliasing in stills. Orthographic views have a constant cone, so a constant level.
//!
//! # Blend weight along a ray
//!
//! `λ(t)` costs a logarithm. Inside one node a ray samples along the chord of `λ` between the node's entry
//! and exit ([`Lod::line`]): linear in `t`, exact at both ends, so the weight is continuous across nodes
//! and never needs a `ln` per sample.
//!
//! # A lens: a cone that shrinks, then grows
//!
//! With depth of field ([`super::lens`]) the footprint is the pixel cone plus the circle of confusion,
//! `c(t) = cone_base + cone_slope·t + coc_scale·|t − focus|` with `coc_scale = 2·aperture/focus`
//! ([`Lod::footprint`]). It is convex in `t` with its minimum at `focus` (where the lens is wider than
//! the pixel cone), so `λ` rises up to the focal distance and falls beyond it: it is *unimodal*, no longer
//! monotone. Without a lens `λ` only falls along a ray, and the casters used that: the weight at a node's
//! exit bounded the weights inside, the entry's level was the finest wanted inside. With a lens:
//! - a data node's march is cut into *pieces* ([`Lod::piece_end`]) at the focal distance and where the
//!   rising `λ` passes the node's own level (so the ray descends again to the finer level it now wants);
//!   inside a piece `λ` and its chord are monotone, so their extremes are at the piece's ends;
//! - [`Lod::coarsest_on`] and [`Lod::finest_on`] give those extremes: the parent brick is idle if the
//!   fine weight is 1 at both ends, the march step and the noise follow the finer end.
//!
//! Without a lens every one of these is the old expression (the exit's level, the entry's level, no
//! cut), evaluated the same way: the pinhole images are unchanged bit for bit.

use glam::Vec3;

use super::RenderSettings;
use super::camera::RayGenerator;
use crate::volume::VolumeInfo;

/// Levels the casters support (per-level step lengths; GPU counters). gigavox's deepest legal tree
/// (virtual resolution 2²², M ≥ 4, N = 2) has 21.
pub const MAX_LEVELS: usize = 24;

/// How many levels coarser than "voxel = footprint" a ray samples; see the module docs.
pub const LOD_SHIFT: f32 = 0.5;

/// `ln` of a footprint larger than any scene's ([`Lod::piece_end`]); the GPU's prelude has the same.
pub const MAX_FOOTPRINT_EXPONENT: f32 = 80.0;

/// Stands in for an unbounded level (a zero footprint): far above any tree's finest level, and finite
/// so that the GPU never sees an infinity in a uniform.
const UNBOUNDED_LEVEL: f32 = 1.0e6;

/// The per-frame constants of the level-of-detail rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lod {
    /// `λ(t) = level_offset − ln(c(t))·inv_ln_n` before the clamp: `log_N(r / lod_bias) − LOD_SHIFT`.
    pub level_offset: f32,
    /// `1 / ln N`.
    pub inv_ln_n: f32,
    pub cone_base: f32,
    pub cone_slope: f32,
    /// `2·aperture/focus`: the circle of confusion's growth per unit of distance from the focal plane
    /// (0 without a lens; [`super::lens`]).
    pub coc_scale: f32,
    /// The focus distance (> 0).
    pub focus: f32,
    /// The finest level of the tree's data.
    pub finest: u32,
    /// `λ` never exceeds it: `finest`, or `finest + octaves` with amplification ([`super::amplify`]),
    /// whose virtual levels have steps of their own.
    pub cap: u32,
    /// World step length of each level (virtual ones included): `step_voxels` times the level's voxel
    /// width.
    pub level_step: [f32; MAX_LEVELS],
    /// Brick-space gradient → world-space gradient direction (1/spacing, up to a common factor).
    pub gradient_scale: Vec3,
}

/// The continuous level along a ray inside one node: `λ(t) ≈ a + b·t` (the chord between the node's
/// entry and exit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LodLine {
    pub a: f32,
    pub b: f32,
}

impl LodLine {
    /// The chord through `(t_entry, l0)` and `(t_exit, l1)` (constant `l0` over an empty or unbounded
    /// span): a primary ray's level inside a node, and a shadow cone's ([`super::light`]).
    #[inline]
    pub fn chord(l0: f32, l1: f32, t_entry: f32, t_exit: f32) -> Self {
        let span = t_exit - t_entry;
        if span > 0.0 && span.is_finite() {
            let b = (l1 - l0) / span;
            Self {
                a: l0 - b * t_entry,
                b,
            }
        } else {
            Self { a: l0, b: 0.0 }
        }
    }

    #[inline]
    pub fn level(&self, t: f32) -> f32 {
        self.a + self.b * t
    }
}

impl Lod {
    pub fn new(info: &VolumeInfo, settings: &RenderSettings, rays: &RayGenerator) -> Self {
        let tree = info.tree;
        let inv_ln_n = 1.0 / (tree.n as f32).ln();
        let root_voxel = info.voxel_world_size(0);
        let level_offset = if settings.lod_bias > 0.0 {
            ((root_voxel / settings.lod_bias).ln() * inv_ln_n - LOD_SHIFT)
                .clamp(-UNBOUNDED_LEVEL, UNBOUNDED_LEVEL)
        } else {
            UNBOUNDED_LEVEL
        };
        let cap = tree.finest_level() + settings.amplify.virtual_levels(&tree);
        let focus = settings.focus_distance(rays);
        let mut level_step = [0.0; MAX_LEVELS];
        let finest_voxel = info.voxel_world_size(tree.finest_level());
        for (level, step) in level_step.iter_mut().enumerate().take(cap as usize + 1) {
            let level = level as u32;
            let voxel = if level <= tree.finest_level() {
                info.voxel_world_size(level)
            } else {
                finest_voxel / (tree.n as f32).powi((level - tree.finest_level()) as i32)
            };
            *step = settings.step_voxels * voxel;
        }
        let spacing = Vec3::new(
            info.spacing[0] as f32,
            info.spacing[1] as f32,
            info.spacing[2] as f32,
        );
        Self {
            level_offset,
            inv_ln_n,
            cone_base: rays.cone_base,
            cone_slope: rays.cone_slope,
            coc_scale: lens_coc_scale(settings.aperture, focus),
            focus,
            finest: tree.finest_level(),
            cap,
            level_step,
            gradient_scale: spacing.recip() * spacing.max_element(),
        }
    }

    /// The footprint `c(t)` of a pixel at distance `t`: its cone ([`RayGenerator::cone`]) plus, with a lens,
    /// the circle of confusion `coc_scale·|t − focus|` (see the module docs). The one definition; the
    /// WGSL `cone` is its port.
    #[inline]
    pub fn footprint(&self, t: f32) -> f32 {
        let pixel = self.cone_base + self.cone_slope * t;
        if self.coc_scale > 0.0 {
            pixel + self.coc_scale * (t - self.focus).abs()
        } else {
            pixel
        }
    }

    /// Whether a lens widens the cone, making `λ` unimodal instead of non-increasing along a ray.
    #[inline]
    pub fn has_lens(&self) -> bool {
        self.coc_scale > 0.0
    }

    /// The continuous level `λ(t)` (see the module docs); the cap where the cone is empty.
    #[inline]
    pub fn level(&self, t: f32) -> f32 {
        self.level_of_footprint(self.footprint(t))
    }

    /// The continuous level for a cone of diameter `cone` (world units): a pixel's footprint, or a
    /// shadow cone's ([`super::light`]); the cap where the cone is empty.
    #[inline]
    pub fn level_of_footprint(&self, cone: f32) -> f32 {
        if cone <= 0.0 {
            return self.cap as f32;
        }
        (self.level_offset - cone.ln() * self.inv_ln_n).min(self.cap as f32)
    }

    /// The level a descent at distance `t` aims for: the fine level `⌈λ(t)⌉` (≥ 0).
    #[inline]
    pub fn target_level(&self, t: f32) -> u32 {
        target_of(self.level(t))
    }

    /// The chord of `λ` over `[t_entry, t_exit]`: what a ray uses for every sample inside one node.
    #[inline]
    pub fn line(&self, t_entry: f32, t_exit: f32) -> LodLine {
        self.line_from(self.level(t_entry), t_entry, t_exit)
    }

    /// [`Self::line`] given `l0 = λ(t_entry)`, which a descent at `t_entry` has already computed: one
    /// logarithm fewer per node.
    #[inline]
    pub fn line_from(&self, l0: f32, t_entry: f32, t_exit: f32) -> LodLine {
        LodLine::chord(l0, self.level(t_exit), t_entry, t_exit)
    }

    /// Where the piece of a data node of `node_level` that a ray enters at `t` ends, the node's own exit
    /// being `exit`: `exit` without a lens. With one the piece ends at the focal distance (the cusp of
    /// `λ`) or sooner where `λ` crosses a level that makes its chord a poor fit: rising before the focus,
    /// where it exceeds `node_level` (the ray wants a finer node; the next descent finds it); falling
    /// after it, where it drops below `node_level − 1` (the fine weight reaches 0: the parent is the node
    /// wanted); and where the raw `λ` crosses the cap, where the capped one bends. So inside a piece `λ`
    /// is monotone and spans at most one level, as inside a node without a lens, and its chord stays
    /// close (see the module docs). A node coarser than wanted (children not resident, or none) is cut
    /// the same way; its re-descents find it again.
    #[inline]
    pub fn piece_end(&self, t: f32, exit: f32, node_level: u32) -> f32 {
        if !self.has_lens() {
            return exit;
        }
        let mut end = exit;
        let mut cut = |t_cross: f32| {
            if t_cross > t && t_cross < end {
                end = t_cross;
            }
        };
        // On either side of the focus the footprint is linear, c(t) = c0 + s·t; λ(t) crosses L where
        // c(t) = N^(offset − L) (`level_footprint`).
        if t < self.focus {
            cut(self.focus);
            let s = self.cone_slope - self.coc_scale;
            if s < 0.0 {
                let c0 = self.cone_base + self.coc_scale * self.focus;
                cut((self.level_footprint(node_level) - c0) / s);
                cut((self.level_footprint(self.cap) - c0) / s);
            }
        } else {
            let s = self.cone_slope + self.coc_scale;
            let c0 = self.cone_base - self.coc_scale * self.focus;
            cut((self.level_footprint(self.cap) - c0) / s);
            if node_level > 0 {
                cut((self.level_footprint(node_level - 1) - c0) / s);
            }
        }
        end
    }

    /// The footprint at which `λ = level` (before the cap): `N^(level_offset − level)`. The exponent is
    /// capped so that no infinity arises (WGSL does not promise IEEE ones): a footprint of e^80 is never
    /// reached, so the cap changes no cut.
    #[inline]
    fn level_footprint(&self, level: u32) -> f32 {
        ((self.level_offset - level as f32) / self.inv_ln_n)
            .min(MAX_FOOTPRINT_EXPONENT)
            .exp()
    }

    /// The coarsest (lowest) value of `line` over `[t0, t1]`, a piece ([`Self::piece_end`]): the exit's
    /// without a lens (the level only coarsens along the ray), else the lower end's (monotone in a piece).
    #[inline]
    pub fn coarsest_on(&self, line: &LodLine, t0: f32, t1: f32) -> f32 {
        if self.has_lens() {
            line.level(t0).min(line.level(t1))
        } else {
            line.level(t1)
        }
    }

    /// The finest (highest) value of `line` over a piece `[t0, t1]`: the entry's without a lens, else the
    /// higher end's.
    #[inline]
    pub fn finest_on(&self, line: &LodLine, t0: f32, t1: f32) -> f32 {
        if self.has_lens() {
            line.level(t0).max(line.level(t1))
        } else {
            line.level(t0)
        }
    }

    /// World step length of `level`.
    #[inline]
    pub fn step(&self, level: u32) -> f32 {
        self.level_step[level as usize]
    }

    /// The step inside a data node of `node_level` whose finest continuous level on the piece marched is
    /// `level` ([`Self::finest_on`]: the entry's without a lens): the node's own level's, or, for a
    /// finest-level node sampled past the finest level (amplification), the virtual level's that wants.
    #[inline]
    pub fn march_step(&self, node_level: u32, level: f32) -> f32 {
        if node_level == self.finest && level > self.finest as f32 {
            self.step(target_of(level).min(self.cap))
        } else {
            self.step(node_level)
        }
    }
}

/// `2·aperture/focus`, 0 for the pinhole (aperture 0) or a focus that is not a positive finite number
/// (the options refuse those; a renderer given one anyway draws the pinhole image).
fn lens_coc_scale(aperture: f32, focus: f32) -> f32 {
    let scale = 2.0 * aperture / focus;
    if aperture > 0.0 && focus > 0.0 && scale.is_finite() {
        scale
    } else {
        0.0
    }
}

/// `⌈max(λ, 0)⌉`.
#[inline]
pub fn target_of(level: f32) -> u32 {
    level.max(0.0).ceil() as u32
}

/// The weight of `fine_level` in the blend with its parent at continuous level `level`: 1 samples the
/// fine level alone, 0 the parent alone.
#[inline]
pub fn fine_weight(level: f32, fine_level: u32) -> f32 {
    (level - (fine_level as f32 - 1.0)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::Camera;
    use crate::tree::TreeShape;

    fn make_lod(n: u32, camera: Camera, size: u32, lod_bias: f32) -> (Lod, VolumeInfo) {
        let tree = TreeShape::new(n, 8, 8).unwrap();
        let info = VolumeInfo::unit_cube("test", tree);
        let rays = camera.rays(size, size).unwrap();
        let settings = RenderSettings {
            lod_bias,
            ..Default::default()
        };
        (Lod::new(&info, &settings, &rays), info)
    }

    #[test]
    fn orthographic_level_is_where_a_voxel_is_root_over_n_to_the_level() {
        for n in [2u32, 3] {
            // Frame width 1 over 64 pixels: footprint 1/64 everywhere.
            let camera = Camera {
                eye: Vec3::new(0.5, 0.5, -1.0),
                target: Vec3::splat(0.5),
                up: Vec3::Y,
                projection: crate::render::camera::Projection::Orthographic { width: 1.0 },
            };
            let (lod, info) = make_lod(n, camera, 64, 1.0);
            let root = info.voxel_world_size(0);
            let expected = (root * 64.0).ln() / (n as f32).ln() - 0.5;
            for t in [0.0, 0.5, 3.0] {
                assert!(
                    (lod.level(t) - expected).abs() < 1e-5,
                    "{n}: {}",
                    lod.level(t)
                );
            }
            // The fine level's voxel is at least footprint/√N; its parent's at most footprint·√N·N.
            let f = lod.target_level(1.0);
            let fine_voxel = info.voxel_world_size(f);
            let footprint = 1.0 / 64.0;
            assert!(fine_voxel >= footprint / (n as f32).sqrt() * 0.999);
            assert!(fine_voxel <= footprint * (n as f32).sqrt() * 1.001);
            // The log-weighted mean voxel is footprint·√N.
            let w = fine_weight(lod.level(1.0), f);
            let coarse_voxel = fine_voxel * n as f32;
            let mean = (w * fine_voxel.ln() + (1.0 - w) * coarse_voxel.ln()).exp();
            assert!(
                (mean / (footprint * (n as f32).sqrt()) - 1.0).abs() < 1e-3,
                "{n}: mean voxel {mean}"
            );
        }
    }

    #[test]
    fn perspective_level_drops_by_one_each_time_the_distance_grows_n_fold() {
        for n in [2u32, 3] {
            let (lod, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, 1.0);
            for t in [0.01f32, 0.3, 1.0] {
                let d = lod.level(t) - lod.level(t * n as f32);
                if lod.level(t) < lod.finest as f32 {
                    assert!((d - 1.0).abs() < 1e-4, "{n} at {t}: {d}");
                }
            }
            // lod_bias scales the footprint: a bias of N is one level coarser.
            let (coarser, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, n as f32);
            assert!((lod.level(2.0) - coarser.level(2.0) - 1.0).abs() < 1e-4);
            // A tiny bias forces the finest level; a zero one too.
            let (forced, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, 1e-6);
            assert_eq!(forced.target_level(2.0), forced.finest);
            let (zero, _) = make_lod(n, Camera::framing(Vec3::ONE), 256, 0.0);
            assert_eq!(zero.target_level(2.0), zero.finest);
        }
    }

    #[test]
    fn with_a_lens_the_pieces_are_monotone_and_span_at_most_a_level() {
        let tree = TreeShape::new(2, 8, 8).unwrap();
        let info = VolumeInfo::unit_cube("test", tree);
        let rays = Camera::framing(Vec3::ONE).rays(256, 256).unwrap();
        let focus = 2.0;
        let settings = RenderSettings {
            aperture: 0.05,
            focus: Some(focus),
            ..Default::default()
        };
        let lod = Lod::new(&info, &settings, &rays);
        assert!(lod.has_lens() && lod.focus == focus);
        // The footprint: the cone plus the circle of confusion, smallest at the focus.
        assert_eq!(lod.footprint(focus), rays.cone(focus));
        assert!((lod.footprint(1.0) - rays.cone(1.0) - 0.05).abs() < 1e-6);
        assert!(lod.level(1.5) < lod.level(focus) && lod.level(3.0) < lod.level(focus));
        // March a ray through pieces, each piece in a node at the level the descent wants at its entry.
        let (mut t, far) = (0.5f32, 6.0f32);
        let mut crossed_focus = false;
        while t < far {
            let level = lod.target_level(t).min(lod.finest);
            let end = lod.piece_end(t, far, level);
            assert!(end > t);
            crossed_focus |= end == focus;
            let samples: Vec<f32> = (0..=32)
                .map(|k| lod.level(t + (end - t) * k as f32 / 32.0))
                .collect();
            let rising = samples.windows(2).all(|w| w[1] >= w[0] - 1e-5);
            let falling = samples.windows(2).all(|w| w[1] <= w[0] + 1e-5);
            assert!(rising || falling, "[{t}, {end}]: {samples:?}");
            let (lo, hi) = samples
                .iter()
                .fold((f32::MAX, f32::MIN), |(a, b), &l| (a.min(l), b.max(l)));
            // At most one level, apart from the last piece, which runs to the ray's end.
            assert!(
                hi - lo <= 1.0 + 1e-4 || end == far,
                "[{t}, {end}]: {lo}..{hi}"
            );
            let line = lod.line(t, end);
            assert_eq!(
                lod.coarsest_on(&line, t, end),
                line.level(t).min(line.level(end))
            );
            assert_eq!(
                lod.finest_on(&line, t, end),
                line.level(t).max(line.level(end))
            );
            t = end + 1e-4;
        }
        assert!(crossed_focus);
        // Without a lens, nothing is cut and the old ends are used.
        let pinhole = Lod::new(&info, &RenderSettings::default(), &rays);
        assert!(!pinhole.has_lens());
        assert_eq!(pinhole.piece_end(1.0, 3.0, 4), 3.0);
        let line = pinhole.line(1.0, 3.0);
        assert_eq!(pinhole.coarsest_on(&line, 1.0, 3.0), line.level(3.0));
        assert_eq!(pinhole.finest_on(&line, 1.0, 3.0), line.level(1.0));
    }

    #[test]
    fn blend_weight_is_continuous_along_a_ray_across_nodes_and_levels() {
        for n in [2u32, 3] {
            let (lod, _) = make_lod(n, Camera::framing(Vec3::ONE), 512, 1.0);
            // Nodes along a ray: boundaries at geometric spacing, as a ray crossing ever coarser nodes.
            let mut bounds = vec![0.05f32];
            while *bounds.last().unwrap() < 4.0 {
                let t = *bounds.last().unwrap();
                bounds.push(t * 1.07 + 0.01);
            }
            let mut prev: Option<(f32, f32)> = None; // (t, blended level)
            for pair in bounds.windows(2) {
                let line = lod.line(pair[0], pair[1]);
                // Exact at both ends.
                assert!((line.level(pair[0]) - lod.level(pair[0])).abs() < 1e-4);
                assert!((line.level(pair[1]) - lod.level(pair[1])).abs() < 1e-4);
                for k in 0..=8 {
                    let t = pair[0] + (pair[1] - pair[0]) * k as f32 / 8.0;
                    let l = line.level(t);
                    // Within the chord error of the true curve.
                    assert!(
                        (l - lod.level(t)).abs() < 0.01,
                        "{t}: {l} vs {}",
                        lod.level(t)
                    );
                    if let Some((tp, lp)) = prev {
                        // Continuous and monotone: no jump larger than the slope allows.
                        let slope = (1.0 / (tp.max(1e-3) * (n as f32).ln())) * 1.5;
                        assert!(l <= lp + 1e-4 && lp - l <= slope * (t - tp) + 1e-4, "{t}");
                    }
                    prev = Some((t, l));
                }
            }
            // The sampled field mixes two levels whose weights sum to one and change continuously as the
            // fine level switches: at λ = L exactly, level L alone (w = 1 of fine L == w = 0 of fine L+1).
            let l = 3.0f32;
            assert_eq!(fine_weight(l, 3), 1.0);
            assert_eq!(fine_weight(l, 4), 0.0);
            assert!(fine_weight(l + 1e-5, 4) < 2e-5);
            assert!(fine_weight(l + 1e-3, 4) < 2e-3);
            assert_eq!(target_of(l), 3);
            assert_eq!(target_of(l + 1e-3), 4);
        }
    }
}
