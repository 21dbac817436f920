//! Perlin-noise amplification (GigaVoxels §7: a CT "enriched with Perlin noise"): procedural detail
//! below the finest level of the data, evaluated at render time. The CPU caster calls these functions;
//! the GPU backend builds its uniforms from [`AmplifyConstants`] and its WGSL functions (`amplify_*`,
//! `perlin`, `pcg3d`) carry the same names and the same arithmetic, operation for operation.
//!
//! # The rule
//!
//! With amplification on, the level-of-detail rule ([`super::lod`]) lets the continuous level `λ` go
//! `octaves` levels past the data's finest level `F` (virtual levels, with their own step lengths). A ray
//! sampling a data node of level `F` at level `λ > F` sees the windowed field `x` (the transfer
//! function's coordinate) plus band-limited noise:
//!
//! ```text
//! x' = clamp(x + 4x(1−x) · Σ_k  w_k · A·½^k · perlin_k(p),  0, 1),    k = 0 .. octaves−1
//! w_k = clamp(λ − F − k, 0, 1)
//! ```
//!
//! - Octave `k` has a lattice of `cells·N^k` cells per axis across a level-`F` node, `cells =
//!   round(M / SCALE)` (`M` the brick size): its period is `SCALE / N^k` voxels of level `F`. It fades in
//!   while `λ` crosses `(F + k, F + k + 1)`, the levels whose voxels match its period: the level of detail
//!   filters the noise like the data, so a view that never asks for a level past `F` is unchanged bit for
//!   bit, and a closer one gains one octave per level.
//! - `4x(1−x)` confines the detail to the transfer function's transition: where the window clamps the
//!   field to 0 (air) or 1 (solid) nothing changes, so empty space stays empty and can still be skipped;
//!   boundaries gain detail and semi-transparent fringes, as in the paper. Empty-space skipping widens
//!   every value range by the largest change the noise can make there ([`AmplifyConstants::widen`]).
//! - The lattice is the level-`F` voxel grid's, addressed with wrapping `u32` arithmetic from the node's
//!   integer coordinates and the sample's position inside the node: exact at any depth (no `f32` world
//!   coordinate loses the fraction), and continuous across node faces (a face's lattice points are the
//!   same integers on both sides).
//! - Deterministic: a still converges to the same image whatever the pools.
//!
//! Left as they were: constant nodes (they hold no brick; a constant strictly inside the transition is
//! rendered without detail), data nodes coarser than `F` (a terminal coarse node, or an ancestor standing
//! in for a brick not resident), and shading normals (the bricks' normals; the noise changes density and
//! colour, not the lighting).

use glam::{UVec3, Vec3};
use thiserror::Error;

use crate::tree::TreeShape;

/// Amplitude factor from one octave to the next.
pub const GAIN: f32 = 0.5;
/// Octaves `--amplify` accepts.
pub const MAX_OCTAVES: u32 = 8;
/// Decorrelates the octaves' lattices: octave `k` hashes its corners with `k · OCTAVE_SEED` added to z.
pub const OCTAVE_SEED: u32 = 0x9E37_79B9;

/// What a user asks for: `--amplify AMPLITUDE[,SCALE[,OCTAVES]]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Amplify {
    /// Amplitude of the first octave in transfer-function units (0 = off).
    pub amplitude: f32,
    /// Period of the first octave in voxels of the data's finest level.
    pub scale: f32,
    pub octaves: u32,
}

impl Default for Amplify {
    fn default() -> Self {
        Self::OFF
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum AmplifyError {
    #[error("--amplify takes AMPLITUDE[,SCALE[,OCTAVES]], e.g. 0.3 or 0.3,2,3; got {0:?}")]
    Syntax(String),
    #[error("--amplify amplitude must be a finite number ≥ 0, got {0}")]
    Amplitude(f32),
    #[error("--amplify scale (the first octave's period in finest voxels) must be > 0, got {0}")]
    Scale(f32),
    #[error("--amplify octaves must be 1 to {MAX_OCTAVES}, got {0}")]
    Octaves(u32),
    #[error(
        "--amplify with {octaves} octaves needs {needed} levels of detail, but this tree has {depth} and the casters support {max}"
    )]
    TooDeep {
        octaves: u32,
        depth: u32,
        needed: u32,
        max: usize,
    },
}

impl Amplify {
    pub const OFF: Amplify = Amplify {
        amplitude: 0.0,
        scale: 1.0,
        octaves: 3,
    };

    pub fn is_on(&self) -> bool {
        self.amplitude > 0.0
    }

    /// Parses `AMPLITUDE[,SCALE[,OCTAVES]]` (defaults: scale 1, 3 octaves).
    pub fn parse(spec: &str) -> Result<Amplify, AmplifyError> {
        let syntax = || AmplifyError::Syntax(spec.to_string());
        let parts: Vec<&str> = spec.split(',').map(str::trim).collect();
        if parts.is_empty() || parts.len() > 3 {
            return Err(syntax());
        }
        let amplitude: f32 = parts[0].parse().map_err(|_| syntax())?;
        let scale: f32 = match parts.get(1) {
            Some(s) => s.parse().map_err(|_| syntax())?,
            None => Self::OFF.scale,
        };
        let octaves: u32 = match parts.get(2) {
            Some(s) => s.parse().map_err(|_| syntax())?,
            None => Self::OFF.octaves,
        };
        let amplify = Amplify {
            amplitude,
            scale,
            octaves,
        };
        amplify.validate()?;
        Ok(amplify)
    }

    /// Checks the parameters on their own (any tree).
    pub fn validate(&self) -> Result<(), AmplifyError> {
        if !(self.amplitude.is_finite() && self.amplitude >= 0.0) {
            return Err(AmplifyError::Amplitude(self.amplitude));
        }
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(AmplifyError::Scale(self.scale));
        }
        if !(1..=MAX_OCTAVES).contains(&self.octaves) {
            return Err(AmplifyError::Octaves(self.octaves));
        }
        Ok(())
    }

    /// Checks that `tree` has room for the virtual levels (the casters' per-level tables).
    pub fn check_tree(&self, tree: &TreeShape) -> Result<(), AmplifyError> {
        self.validate()?;
        let needed = tree.depth + self.octaves;
        if needed as usize > super::lod::MAX_LEVELS {
            return Err(AmplifyError::TooDeep {
                octaves: self.octaves,
                depth: tree.depth,
                needed,
                max: super::lod::MAX_LEVELS,
            });
        }
        Ok(())
    }

    /// Levels the level of detail may go past `tree`'s finest: the octaves (0 when off), never more than
    /// the casters' tables hold ([`Self::check_tree`] refuses such a request up front).
    pub fn virtual_levels(&self, tree: &TreeShape) -> u32 {
        if !self.is_on() {
            return 0;
        }
        let room = (super::lod::MAX_LEVELS as u32).saturating_sub(tree.depth);
        self.octaves.min(room)
    }
}

/// The per-frame constants of amplification (the GPU's `amplify_*` uniforms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AmplifyConstants {
    /// First octave's amplitude; 0 when off.
    pub amplitude: f32,
    /// The largest `|Σ_k w_k·A·½^k·perlin_k|`: `A·Σ_k ½^k` (each `perlin` is clamped to `[−1, 1]`).
    pub bound: f32,
    pub octaves: u32,
    /// Lattice cells per axis of a level-`finest` node for octave 0.
    pub cells: u32,
    pub n: u32,
    /// The data's finest level `F`.
    pub finest: u32,
    pub brick_size: f32,
}

impl AmplifyConstants {
    pub fn new(amplify: &Amplify, tree: &TreeShape) -> Self {
        let on = amplify.is_on();
        let octaves = amplify.virtual_levels(tree);
        let bound = (0..octaves)
            .map(|k| amplify.amplitude * GAIN.powi(k as i32))
            .sum();
        let cells = ((tree.brick_size as f32 / amplify.scale).round() as u32).max(1);
        Self {
            amplitude: if on { amplify.amplitude } else { 0.0 },
            bound,
            octaves,
            cells,
            n: tree.n,
            finest: tree.finest_level(),
            brick_size: tree.brick_size as f32,
        }
    }

    /// Whether a sample at continuous level `level` of a node of `node_level` gets noise.
    #[inline]
    pub fn active(&self, node_level: u32, level: f32) -> bool {
        self.octaves > 0 && node_level == self.finest && level > self.finest as f32
    }

    /// `x'` of the module docs: the windowed field `x` at brick coordinates `c` (the node's region is
    /// `[1, M+1]³`) of the level-`finest` node at integer coordinates `node`, sampled at level `level`.
    #[inline]
    pub fn apply(&self, x: f32, c: Vec3, node: UVec3, level: f32) -> f32 {
        let over = level - self.finest as f32;
        let m = 4.0 * x * (1.0 - x);
        if self.octaves == 0 || over <= 0.0 || m <= 0.0 {
            return x;
        }
        let local = c - Vec3::ONE;
        let mut sum = 0.0f32;
        let mut amplitude = self.amplitude;
        let mut cells = self.cells;
        for k in 0..self.octaves {
            let w = (over - k as f32).clamp(0.0, 1.0);
            if w <= 0.0 {
                break;
            }
            let g = local * (cells as f32 / self.brick_size);
            let i = g.floor();
            let f = g - i;
            let corner = UVec3::new(
                node.x.wrapping_mul(cells).wrapping_add(i.x as i32 as u32),
                node.y.wrapping_mul(cells).wrapping_add(i.y as i32 as u32),
                node.z.wrapping_mul(cells).wrapping_add(i.z as i32 as u32),
            );
            sum += w * amplitude * perlin(corner, f, k.wrapping_mul(OCTAVE_SEED));
            amplitude *= GAIN;
            cells = cells.wrapping_mul(self.n);
        }
        (x + m * sum).clamp(0.0, 1.0)
    }

    /// The range `[x_lo, x_hi]` of windowed values widened by the most the noise can change them:
    /// `bound · max 4x(1−x)` over the range. What empty-space skipping tests where noise may apply.
    #[inline]
    pub fn widen(&self, x_lo: f32, x_hi: f32) -> (f32, f32) {
        let m = if x_lo <= 0.5 && 0.5 <= x_hi {
            1.0
        } else {
            (4.0 * x_lo * (1.0 - x_lo)).max(4.0 * x_hi * (1.0 - x_hi))
        };
        let d = self.bound * m;
        (x_lo - d, x_hi + d)
    }
}

/// Ken Perlin's improved gradient noise (2002) at fraction `f ∈ [0,1)³` of the lattice cell whose
/// lower corner is `corner`, clamped to `[−1, 1]`; `seed` is added to the corners' z before hashing.
/// Zero at every lattice point; C² across cell faces (quintic fade).
#[inline]
pub fn perlin(corner: UVec3, f: Vec3, seed: u32) -> f32 {
    let u = Vec3::new(fade(f.x), fade(f.y), fade(f.z));
    let corner = UVec3::new(corner.x, corner.y, corner.z.wrapping_add(seed));
    let g = |dx: u32, dy: u32, dz: u32| {
        let h = pcg3d(UVec3::new(
            corner.x.wrapping_add(dx),
            corner.y.wrapping_add(dy),
            corner.z.wrapping_add(dz),
        ));
        gradient(h, f - Vec3::new(dx as f32, dy as f32, dz as f32))
    };
    let x00 = lerp(g(0, 0, 0), g(1, 0, 0), u.x);
    let x10 = lerp(g(0, 1, 0), g(1, 1, 0), u.x);
    let x01 = lerp(g(0, 0, 1), g(1, 0, 1), u.x);
    let x11 = lerp(g(0, 1, 1), g(1, 1, 1), u.x);
    let y0 = lerp(x00, x10, u.y);
    let y1 = lerp(x01, x11, u.y);
    lerp(y0, y1, u.z).clamp(-1.0, 1.0)
}

/// `a + (b − a)·t`: written out so that both backends round alike (WGSL's `mix` may differ).
#[inline]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// `6t⁵ − 15t⁴ + 10t³`.
#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// The dot product of `d` with one of the twelve cube-edge directions (four repeated to make sixteen),
/// chosen by the hash's low four bits: Perlin's improved-noise gradient set.
#[inline]
fn gradient(hash: u32, d: Vec3) -> f32 {
    let h = hash & 15;
    let u = if h < 8 { d.x } else { d.y };
    let v = if h < 4 {
        d.y
    } else if h == 12 || h == 14 {
        d.x
    } else {
        d.z
    };
    let u = if h & 1 == 0 { u } else { -u };
    let v = if h & 2 == 0 { v } else { -v };
    u + v
}

/// The `pcg3d` hash of Jarzynski and Olano, "Hash Functions for GPU Rendering" (JCGT 2020): a 3D
/// integer lattice point to 32 well-mixed bits, in wrapping `u32` arithmetic that WGSL computes
/// identically. Only the x word of its output is used, so the last round stops there.
#[inline]
pub fn pcg3d(v: UVec3) -> u32 {
    let mut x = v.x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
    let mut y = v.y.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
    let mut z = v.z.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
    x = x.wrapping_add(y.wrapping_mul(z));
    y = y.wrapping_add(z.wrapping_mul(x));
    z = z.wrapping_add(x.wrapping_mul(y));
    x ^= x >> 16;
    y ^= y >> 16;
    z ^= z >> 16;
    x.wrapping_add(y.wrapping_mul(z))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constants(amplitude: f32, scale: f32, octaves: u32) -> AmplifyConstants {
        let tree = TreeShape::new(2, 8, 4).unwrap();
        AmplifyConstants::new(
            &Amplify {
                amplitude,
                scale,
                octaves,
            },
            &tree,
        )
    }

    #[test]
    fn parse_accepts_the_documented_forms_and_refuses_the_rest() {
        assert_eq!(
            Amplify::parse("0.3").unwrap(),
            Amplify {
                amplitude: 0.3,
                scale: 1.0,
                octaves: 3
            }
        );
        assert_eq!(
            Amplify::parse("0.3, 2,4").unwrap(),
            Amplify {
                amplitude: 0.3,
                scale: 2.0,
                octaves: 4
            }
        );
        for bad in [
            "",
            "x",
            "0.3,",
            "0.3,2,3,4",
            "-1",
            "nan",
            "0.3,0",
            "0.3,1,0",
            "0.3,1,9",
        ] {
            assert!(Amplify::parse(bad).is_err(), "{bad:?}");
        }
        let deep = TreeShape::new(2, 4, 21).unwrap();
        assert!(matches!(
            Amplify::parse("0.3,1,4").unwrap().check_tree(&deep),
            Err(AmplifyError::TooDeep { .. })
        ));
        assert!(Amplify::parse("0.3,1,3").unwrap().check_tree(&deep).is_ok());
    }

    #[test]
    fn perlin_is_zero_on_the_lattice_bounded_and_continuous_across_cells() {
        let mut max = 0.0f32;
        let mut sum = 0.0f64;
        let mut count = 0;
        for i in 0..20u32 {
            let corner = UVec3::new(i.wrapping_mul(7919), i.wrapping_mul(104_729), 3 * i);
            assert_eq!(perlin(corner, Vec3::ZERO, 0), 0.0);
            for s in 0..64 {
                let f = Vec3::new(
                    (s % 4) as f32 / 4.0 + 0.1,
                    ((s / 4) % 4) as f32 / 4.0 + 0.05,
                    (s / 16) as f32 / 4.0 + 0.07,
                );
                let v = perlin(corner, f, 0);
                assert!((-1.0..=1.0).contains(&v));
                max = max.max(v.abs());
                sum += v as f64;
                count += 1;
                // The face x = 1 of this cell is the face x = 0 of the next one.
                let next = UVec3::new(corner.x + 1, corner.y, corner.z);
                let a = perlin(corner, Vec3::new(1.0 - 1e-6, f.y, f.z), 0);
                let b = perlin(next, Vec3::new(0.0, f.y, f.z), 0);
                assert!((a - b).abs() < 1e-4, "{a} vs {b}");
            }
        }
        // Gradient noise is not degenerate and has mean about zero.
        assert!(max > 0.3, "{max}");
        assert!((sum / count as f64).abs() < 0.1, "{}", sum / count as f64);
        // Different seeds decorrelate.
        let f = Vec3::splat(0.37);
        let seeds: Vec<f32> = (0u32..8)
            .map(|k| perlin(UVec3::new(5, 6, 7), f, k.wrapping_mul(OCTAVE_SEED)))
            .collect();
        assert!(seeds.windows(2).any(|w| w[0] != w[1]), "{seeds:?}");
    }

    #[test]
    fn apply_is_identity_at_or_below_the_finest_level_and_at_clamped_values() {
        let a = constants(0.5, 1.0, 3);
        let c = Vec3::new(2.3, 4.7, 5.1);
        let node = UVec3::new(3, 1, 2);
        for x in [0.0, 0.2, 0.5, 1.0] {
            assert_eq!(a.apply(x, c, node, a.finest as f32), x);
            assert_eq!(a.apply(x, c, node, a.finest as f32 - 0.7), x);
        }
        for level in [a.finest as f32 + 0.5, a.finest as f32 + 3.0] {
            assert_eq!(a.apply(0.0, c, node, level), 0.0);
            assert_eq!(a.apply(1.0, c, node, level), 1.0);
        }
        // Amplitude 0 is off.
        let off = constants(0.0, 1.0, 3);
        assert_eq!(off.apply(0.4, c, node, off.finest as f32 + 3.0), 0.4);
        // Inside the transition, past the finest level, it changes values and stays within the bound.
        let mut changed = 0;
        for s in 0..200 {
            let c = Vec3::new(1.0 + s as f32 * 0.037, 1.5 + s as f32 * 0.021, 3.3);
            let v = a.apply(0.5, c, node, a.finest as f32 + 3.0);
            assert!((v - 0.5).abs() <= a.bound + 1e-6);
            changed += (v != 0.5) as usize;
        }
        assert!(changed > 150, "{changed}");
    }

    #[test]
    fn noise_is_continuous_across_node_faces() {
        let a = constants(0.5, 1.0, 3);
        let level = a.finest as f32 + 2.6;
        let m = a.brick_size;
        for s in 0..50 {
            let (y, z) = (1.0 + s as f32 * 0.13, 1.0 + (s * 7 % 50) as f32 * 0.15);
            let here = a.apply(0.5, Vec3::new(m + 1.0, y, z), UVec3::new(4, 2, 1), level);
            let next = a.apply(0.5, Vec3::new(1.0, y, z), UVec3::new(5, 2, 1), level);
            assert!((here - next).abs() < 1e-5, "{here} vs {next}");
        }
    }

    #[test]
    fn octaves_fade_in_one_level_at_a_time() {
        let a = constants(0.5, 1.0, 3);
        let c = Vec3::new(2.31, 4.72, 5.13);
        let node = UVec3::new(1, 2, 3);
        let f = a.finest as f32;
        // Just past the finest level, the change is a small fraction of the first octave's.
        let d_small = (a.apply(0.5, c, node, f + 0.01) - 0.5).abs();
        let d_full = (a.apply(0.5, c, node, f + 1.0) - 0.5).abs();
        assert!(d_small <= 0.011 * d_full + 1e-6, "{d_small} vs {d_full}");
        // Between F+1 and F+2 only the second octave changes.
        let v1 = a.apply(0.5, c, node, f + 1.0);
        let v15 = a.apply(0.5, c, node, f + 1.5);
        let v2 = a.apply(0.5, c, node, f + 2.0);
        assert!(((v15 - v1) - 0.5 * (v2 - v1)).abs() < 1e-5);
    }

    #[test]
    fn widen_bounds_what_apply_can_do() {
        let a = constants(0.4, 2.0, 4);
        assert_eq!(a.widen(0.0, 0.0), (0.0, 0.0));
        assert_eq!(a.widen(1.0, 1.0), (1.0, 1.0));
        let (lo, hi) = a.widen(0.2, 0.3);
        for s in 0..400 {
            let x = 0.2 + 0.1 * (s % 10) as f32 / 9.0;
            let c = Vec3::new(1.0 + s as f32 * 0.019, 2.0 + s as f32 * 0.011, 4.5);
            let v = a.apply(x, c, UVec3::new(s, 1, 0), a.finest as f32 + 4.0);
            assert!(lo <= v && v <= hi, "{v} outside [{lo}, {hi}]");
        }
    }
}
