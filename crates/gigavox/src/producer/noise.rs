//! A procedural cloud: fractal (fBm) value noise inside a soft sphere, deterministic from a `u64` seed.
//!
//! ```text
//! density_l(p) = mask(|p − centre|) · clamp((fbm_l(p) − threshold) · gain, 0, 1)
//! fbm_l(p)     = Σ_{o < octaves_l} persistence^o · noise_o(p · frequency · 2^o)
//! ```
//!
//! `noise_o` is value noise: lattice values in `[−1, 1)` hashed from the seed, the octave and the integer
//! lattice point with the SplitMix64 finaliser, interpolated trilinearly with the quintic fade
//! `6t⁵ − 15t⁴ + 10t³`. The mask is 1 inside `radius − falloff`, 0 beyond `radius`, smoothstep between.
//!
//! **Procedural prefilter.** Level `l` drops the octaves whose wavelength `1 / (frequency · 2^o)` is
//! below two of its voxels (their Nyquist limit): `octaves_l` counts the octaves with
//! `frequency · 2^o ≤ resolution_l / 2`. The base octave always qualifies, because the frequency is
//! limited to `M/2` (two root voxels per wavelength). Coarse levels are therefore the band-limited cloud,
//! not the box filter of the fine ones; the conformance suite compares means.
//!
//! **Classification** is provable. Value noise with the quintic fade has `|∂noise/∂x| ≤ 1.875 · 2` per
//! lattice unit, so `fbm_l` is Lipschitz with `L_l = √3 · 3.75 · Σ persistence^o · frequency · 2^o` over
//! the kept octaves; over the node's [`NodeBall`] it lies within `fbm_l(centre) ± L_l · radius`, and
//! everywhere within `± Σ persistence^o` over the kept octaves (the amplitude bound). The octaves
//! finer levels add are bounded by their amplitudes, so every finer level lies within that interval
//! widened by the dropped amplitudes. The mask is bounded from the centre's distance ± radius. A node is
//! `Empty` where the subtree bound stores as 0 — the mask vanishes on the whole ball, or the noise cannot
//! reach the threshold — `Constant(1)` where it stores as 1, and otherwise `Data` bounded by the
//! node's own level.

use thiserror::Error;

use crate::brick::{BrickLayout, Voxel, quantize};
use crate::producer::grid::{BrickAxes, NodeBall, fill_rows, procedural_class};
use crate::producer::hash::mix64;
use crate::producer::{NodeClass, ProduceError, Producer, check_request};
use crate::tree::{NodeKey, TreeError, TreeShape};
use crate::volume::VolumeInfo;

/// Bound of the value-noise gradient per lattice unit: `√3 · max fade' · max lattice difference`.
const NOISE_LIPSCHITZ: f64 = 1.732_050_807_568_877_3 * 1.875 * 2.0;
/// Covers rounding in the centre evaluation of a bound that is otherwise exact.
const BOUND_SLACK: f64 = 1e-9;
/// Most octaves accepted: beyond 24 the finest wavelength is below any supported voxel.
pub const MAX_OCTAVES: u32 = 24;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum NoiseError {
    #[error("noise parameter {name} is {value}; it must be {expected}")]
    BadParameter {
        name: &'static str,
        value: f64,
        expected: String,
    },
    #[error("no tree for the noise cloud: {0}")]
    Tree(#[from] TreeError),
}

/// The cloud's shape and texture. Build with [`NoiseParams::default`] and the chained setters.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseParams {
    /// Octaves at the finest level at most (fewer where the finest level cannot resolve them).
    pub octaves: u32,
    /// Lattice cells per unit of the base octave; at most `M/2`.
    pub frequency: f64,
    /// Amplitude ratio of successive octaves, in `(0, 1]`.
    pub persistence: f64,
    /// fBm value below which the cloud is empty.
    pub threshold: f64,
    /// Density per unit of fBm above the threshold (before the clamp to 1).
    pub gain: f64,
    /// Centre of the mask sphere, tree space.
    pub centre: [f64; 3],
    /// Radius where the mask reaches 0.
    pub radius: f64,
    /// Width of the mask's soft edge, in `(0, radius]`.
    pub falloff: f64,
}

impl Default for NoiseParams {
    fn default() -> Self {
        Self {
            octaves: 6,
            frequency: 2.0,
            persistence: 0.5,
            threshold: 0.05,
            gain: 3.0,
            centre: [0.5; 3],
            radius: 0.45,
            falloff: 0.15,
        }
    }
}

impl NoiseParams {
    pub fn octaves(mut self, octaves: u32) -> Self {
        self.octaves = octaves;
        self
    }

    pub fn frequency(mut self, frequency: f64) -> Self {
        self.frequency = frequency;
        self
    }

    pub fn persistence(mut self, persistence: f64) -> Self {
        self.persistence = persistence;
        self
    }

    pub fn threshold(mut self, threshold: f64) -> Self {
        self.threshold = threshold;
        self
    }

    pub fn gain(mut self, gain: f64) -> Self {
        self.gain = gain;
        self
    }

    pub fn sphere(mut self, centre: [f64; 3], radius: f64, falloff: f64) -> Self {
        self.centre = centre;
        self.radius = radius;
        self.falloff = falloff;
        self
    }

    fn validate(&self, tree: &TreeShape) -> Result<(), NoiseError> {
        let bad = |name, value: f64, expected: String| {
            Err(NoiseError::BadParameter {
                name,
                value,
                expected,
            })
        };
        let max_frequency = tree.brick_size as f64 / 2.0;
        if !(1..=MAX_OCTAVES).contains(&self.octaves) {
            return bad(
                "octaves",
                self.octaves as f64,
                format!("in 1..={MAX_OCTAVES}"),
            );
        }
        if !(self.frequency > 0.0 && self.frequency <= max_frequency) {
            return bad(
                "frequency",
                self.frequency,
                format!("in (0, M/2 = {max_frequency}] so the root resolves the base octave"),
            );
        }
        if !(self.persistence > 0.0 && self.persistence <= 1.0) {
            return bad("persistence", self.persistence, "in (0, 1]".into());
        }
        if !self.threshold.is_finite() {
            return bad("threshold", self.threshold, "finite".into());
        }
        if !(self.gain.is_finite() && self.gain > 0.0) {
            return bad("gain", self.gain, "finite and positive".into());
        }
        if let Some(&c) = self.centre.iter().find(|c| !c.is_finite()) {
            return bad("centre", c, "finite".into());
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return bad("radius", self.radius, "finite and positive".into());
        }
        if !(self.falloff > 0.0 && self.falloff <= self.radius) {
            return bad(
                "falloff",
                self.falloff,
                format!("in (0, radius = {}]", self.radius),
            );
        }
        Ok(())
    }

    /// The soft sphere: 1 inside `radius − falloff`, 0 beyond `radius`, smoothstep between; monotone
    /// non-increasing in `distance`.
    fn mask(&self, distance: f64) -> f64 {
        if distance >= self.radius {
            0.0
        } else if distance <= self.radius - self.falloff {
            1.0
        } else {
            let t = (self.radius - distance) / self.falloff;
            t * t * (3.0 - 2.0 * t)
        }
    }

    /// The density for a mask value and an fBm value; monotone in both.
    fn shade(&self, mask: f64, fbm: f64) -> f64 {
        mask * ((fbm - self.threshold) * self.gain).clamp(0.0, 1.0)
    }
}

/// One octave: its lattice seed, amplitude and frequency.
#[derive(Debug, Clone, Copy)]
struct Octave {
    seed: u64,
    amplitude: f64,
    frequency: f64,
}

/// What the classification bound needs per level.
#[derive(Debug, Clone, Copy)]
struct LevelNoise {
    /// Octaves kept at this level (a prefix of the octave list).
    octaves: usize,
    /// Lipschitz constant of this level's fBm.
    lipschitz: f64,
    /// Sum of the kept octaves' amplitudes: `|fbm_l| ≤ amplitude`.
    amplitude: f64,
    /// Sum of the amplitudes finer levels add.
    tail: f64,
}

/// The fBm noise cloud producer. See the module docs.
#[derive(Debug, Clone)]
pub struct NoiseCloud {
    info: VolumeInfo,
    seed: u64,
    params: NoiseParams,
    octaves: Vec<Octave>,
    levels: Vec<LevelNoise>,
}

impl NoiseCloud {
    /// A cloud with the default [`NoiseParams`].
    pub fn new(seed: u64, n: u32, brick_size: u32, depth: u32) -> Result<Self, NoiseError> {
        Self::with_params(seed, n, brick_size, depth, NoiseParams::default())
    }

    pub fn with_params(
        seed: u64,
        n: u32,
        brick_size: u32,
        depth: u32,
        params: NoiseParams,
    ) -> Result<Self, NoiseError> {
        let tree = TreeShape::new(n, brick_size, depth)?;
        params.validate(&tree)?;
        let octaves: Vec<Octave> = (0..params.octaves)
            .map(|o| Octave {
                seed: mix64(seed ^ mix64(o as u64 + 1)),
                amplitude: params.persistence.powi(o as i32),
                frequency: params.frequency * 2f64.powi(o as i32),
            })
            .collect();
        let kept = |level: u32| {
            let nyquist = tree.level_resolution(level) as f64 / 2.0;
            octaves
                .iter()
                .take_while(|o| o.frequency <= nyquist)
                .count()
        };
        let finest = kept(tree.finest_level());
        let levels = (0..depth)
            .map(|level| {
                let count = kept(level);
                LevelNoise {
                    octaves: count,
                    lipschitz: octaves[..count]
                        .iter()
                        .map(|o| NOISE_LIPSCHITZ * o.amplitude * o.frequency)
                        .sum(),
                    amplitude: octaves[..count].iter().map(|o| o.amplitude).sum(),
                    tail: octaves[count..finest].iter().map(|o| o.amplitude).sum(),
                }
            })
            .collect();
        Ok(Self {
            info: VolumeInfo::unit_cube(format!("noise cloud {seed:#x}"), tree),
            seed,
            params,
            octaves,
            levels,
        })
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn params(&self) -> &NoiseParams {
        &self.params
    }

    /// Octaves `level` keeps under the prefilter.
    ///
    /// # Panics
    /// If `level ≥ depth`.
    pub fn octaves_at(&self, level: u32) -> usize {
        self.levels[level as usize].octaves
    }

    /// The prefiltered density of `level` at tree-space point `p`, evaluated directly (bricks take a
    /// faster route to the same values).
    ///
    /// # Panics
    /// If `level ≥ depth`, like an out-of-bounds slice index.
    pub fn density(&self, level: u32, p: [f64; 3]) -> f64 {
        let mask = self.params.mask(distance(p, self.params.centre));
        self.params.shade(mask, self.fbm(level, p))
    }

    fn fbm(&self, level: u32, p: [f64; 3]) -> f64 {
        self.octaves[..self.levels[level as usize].octaves]
            .iter()
            .map(|o| o.amplitude * value_noise(o.seed, p.map(|c| c * o.frequency)))
            .sum()
    }

    /// Adds octave `octave`'s contribution to `acc` for every brick voxel: lattice values fetched once
    /// per brick into a small table, fade weights once per axis.
    fn accumulate(&self, octave: &Octave, centres: &[Vec<f64>; 3], acc: &mut [f64]) {
        let axes: [OctaveAxis; 3] =
            std::array::from_fn(|a| OctaveAxis::new(&centres[a], octave.frequency));
        let [nx, ny, _] = axes.each_ref().map(|a| a.cells);
        let table = lattice_table(octave.seed, &axes);
        let corner = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
        let edge = centres[0].len();
        for (z, (&cz, &wz)) in axes[2].cell.iter().zip(&axes[2].weight).enumerate() {
            for (y, (&cy, &wy)) in axes[1].cell.iter().zip(&axes[1].weight).enumerate() {
                let row = &mut acc[edge * (y + edge * z)..][..edge];
                for (out, (&cx, &wx)) in
                    row.iter_mut().zip(axes[0].cell.iter().zip(&axes[0].weight))
                {
                    let c = std::array::from_fn(|i| {
                        table[corner(cx + (i & 1), cy + (i >> 1 & 1), cz + (i >> 2))]
                    });
                    *out += octave.amplitude * trilerp(c, [wx, wy, wz]);
                }
            }
        }
    }
}

fn distance(p: [f64; 3], c: [f64; 3]) -> f64 {
    let d = [0, 1, 2].map(|a| p[a] - c[a]);
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Quintic fade `6t⁵ − 15t⁴ + 10t³`: C² at lattice points, derivative at most 1.875.
#[inline]
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// The lattice value at integer point `i` for `seed`, uniform in `[−1, 1)`.
#[inline]
fn lattice(seed: u64, i: [i64; 3]) -> f64 {
    let h = mix64(seed ^ mix64(i[0] as u64 ^ mix64(i[1] as u64 ^ mix64(i[2] as u64))));
    (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

/// Trilinear blend of the corner values `c` (index bit 0 = +x, bit 1 = +y, bit 2 = +z) with faded
/// weights `w`.
#[inline]
fn trilerp(c: [f64; 8], w: [f64; 3]) -> f64 {
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let x00 = lerp(c[0], c[1], w[0]);
    let x10 = lerp(c[2], c[3], w[0]);
    let x01 = lerp(c[4], c[5], w[0]);
    let x11 = lerp(c[6], c[7], w[0]);
    lerp(lerp(x00, x10, w[1]), lerp(x01, x11, w[1]), w[2])
}

/// Value noise at lattice-space point `q`.
fn value_noise(seed: u64, q: [f64; 3]) -> f64 {
    let base = q.map(|c| c.floor());
    let w = [0, 1, 2].map(|a| fade(q[a] - base[a]));
    let i = base.map(|b| b as i64);
    let c = std::array::from_fn(|k| {
        lattice(
            seed,
            [
                i[0] + (k & 1) as i64,
                i[1] + (k >> 1 & 1) as i64,
                i[2] + (k >> 2) as i64,
            ],
        )
    });
    trilerp(c, w)
}

/// One axis of one octave over a brick: each voxel's lattice cell (relative to `origin`) and faded
/// weight, computed exactly as [`value_noise`] computes them so both routes agree bit for bit.
struct OctaveAxis {
    origin: i64,
    /// Lattice points the brick touches along this axis (cells + 1).
    cells: usize,
    cell: Vec<usize>,
    weight: Vec<f64>,
}

impl OctaveAxis {
    fn new(centres: &[f64], frequency: f64) -> Self {
        let floors: Vec<f64> = centres.iter().map(|&p| (p * frequency).floor()).collect();
        let origin = floors.iter().copied().fold(f64::INFINITY, f64::min) as i64;
        let last = floors.iter().copied().fold(f64::NEG_INFINITY, f64::max) as i64;
        let cell = floors
            .iter()
            .map(|&f| (f as i64 - origin) as usize)
            .collect();
        let weight = centres
            .iter()
            .zip(&floors)
            .map(|(&p, &f)| fade(p * frequency - f))
            .collect();
        Self {
            origin,
            cells: (last - origin + 2) as usize,
            cell,
            weight,
        }
    }
}

/// Lattice values of every point the brick touches, x fastest.
fn lattice_table(seed: u64, axes: &[OctaveAxis; 3]) -> Vec<f64> {
    let mut table = Vec::with_capacity(axes.iter().map(|a| a.cells).product());
    for z in 0..axes[2].cells as i64 {
        for y in 0..axes[1].cells as i64 {
            for x in 0..axes[0].cells as i64 {
                let i = [x + axes[0].origin, y + axes[1].origin, z + axes[2].origin];
                table.push(lattice(seed, i));
            }
        }
    }
    table
}

impl Producer for NoiseCloud {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        let ball = NodeBall::new(&self.info.tree, key);
        let level = self.levels[key.level as usize];
        let terminal = key.level == self.info.tree.finest_level();
        let d = ball.distance_to(self.params.centre);
        let mask_hi = self.params.mask((d - ball.radius).max(0.0));
        if mask_hi == 0.0 {
            return Ok(NodeClass::EMPTY);
        }
        let mask_lo = self.params.mask(d + ball.radius);
        // This level's fBm over the ball: the Lipschitz bound around the centre, within the amplitude
        // bound; finer levels add at most `tail` either way.
        let f = self.fbm(key.level, ball.centre);
        let spread = level.lipschitz * ball.radius + BOUND_SLACK;
        let lo = (f - spread).max(-level.amplitude);
        let hi = (f + spread).min(level.amplitude);
        let subtree = procedural_class(
            self.params.shade(mask_lo, lo - level.tail),
            self.params.shade(mask_hi, hi + level.tail),
            terminal,
        );
        // Data bounds cover the whole subtree: rays skip every level below a transparent range.
        Ok(subtree)
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        let tree = &self.info.tree;
        let res = tree.level_resolution(key.level);
        let axes = BrickAxes::new(key, tree.brick_size, [res; 3]);
        let centres: [Vec<f64>; 3] = std::array::from_fn(|a| axes.centres(a, res));
        let mut acc = vec![0.0; brick.len()];
        for octave in &self.octaves[..self.levels[key.level as usize].octaves] {
            self.accumulate(octave, &centres, &mut acc);
        }
        let c = self.params.centre;
        let squares: [Vec<f64>; 3] = std::array::from_fn(|a| {
            centres[a]
                .iter()
                .map(|&p| (p - c[a]) * (p - c[a]))
                .collect()
        });
        let edge = BrickLayout::new(tree.brick_size).edge();
        fill_rows(brick, edge, |y, z, row| {
            let fbm = &acc[edge * (y + edge * z)..][..edge];
            let dyz = squares[1][y] + squares[2][z];
            for ((out, &f), &dx2) in row.iter_mut().zip(fbm).zip(&squares[0]) {
                let mask = self.params.mask((dx2 + dyz).sqrt());
                *out = quantize(self.params.shade(mask, f) as f32);
            }
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brick::dequantize;
    use crate::producer::conformance::{self, ConformanceOptions};

    /// Dropping an octave moves a brick's mean through the threshold's clamp; the worst difference
    /// seen in these trees is 0.026, so 0.05 leaves a margin while still catching a wrong level.
    fn options() -> ConformanceOptions {
        ConformanceOptions {
            mip_tolerance: None,
            prefilter_tolerance: 0.05,
            ..ConformanceOptions::default()
        }
    }

    #[test]
    fn passes_conformance_for_n2_and_n3() {
        for (n, m, depth) in [(2, 8, 4), (3, 6, 3), (2, 5, 4)] {
            let cloud = NoiseCloud::new(7, n, m, depth).expect("valid cloud");
            let report = conformance::check(&cloud, &options());
            assert!(report.data_nodes > 10 && report.mip_nodes > 3, "{report:?}");
            assert!(report.constant_nodes > 0, "{report:?}");
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_bricks_and_another_seed_does_not() {
        let a = NoiseCloud::new(42, 2, 8, 3).expect("valid cloud");
        let b = NoiseCloud::new(42, 2, 8, 3).expect("valid cloud");
        let c = NoiseCloud::new(43, 2, 8, 3).expect("valid cloud");
        let layout = BrickLayout::new(8);
        let brick = |p: &NoiseCloud, key| {
            let mut v = vec![0; layout.voxels()];
            p.produce_brick(key, &mut v).expect("in tree");
            v
        };
        for key in [
            NodeKey::ROOT,
            NodeKey::new(2, 1, 2, 1),
            NodeKey::new(1, 1, 0, 1),
        ] {
            assert_eq!(brick(&a, key), brick(&b, key), "{key}");
            assert_eq!(a.classify(key).ok(), b.classify(key).ok(), "{key}");
            assert_ne!(brick(&a, key), brick(&c, key), "{key}");
        }
    }

    #[test]
    fn bricks_equal_the_direct_evaluation() {
        let cloud = NoiseCloud::new(3, 3, 6, 3).expect("valid cloud");
        let layout = BrickLayout::new(6);
        let e = layout.edge();
        let mut brick = vec![0; layout.voxels()];
        for key in [
            NodeKey::ROOT,
            NodeKey::new(1, 1, 1, 2),
            NodeKey::new(2, 4, 5, 3),
        ] {
            cloud.produce_brick(key, &mut brick).expect("in tree");
            let res = cloud.info().tree.level_resolution(key.level) as i64;
            for (i, &v) in brick.iter().enumerate() {
                let b = [i % e, (i / e) % e, i / (e * e)];
                let p = [0, 1, 2].map(|a| {
                    let g = key.coords()[a] as i64 * 6 + b[a] as i64 - 1;
                    (g.clamp(0, res - 1) as f64 + 0.5) / res as f64
                });
                let want = cloud.density(key.level, p);
                assert!((dequantize(v) as f64 - want).abs() < 1e-5, "{key} {b:?}");
            }
        }
    }

    #[test]
    fn the_prefilter_drops_octaves_below_two_voxels() {
        // M=8, N=2: levels resolve 8, 16, 32, 64 voxels; frequency 2·2^o ≤ res/2 keeps 2, 3, 4, 5.
        let cloud = NoiseCloud::with_params(1, 2, 8, 4, NoiseParams::default().octaves(8))
            .expect("valid cloud");
        let kept: Vec<usize> = (0..4).map(|l| cloud.octaves_at(l)).collect();
        assert_eq!(kept, vec![2, 3, 4, 5]);
    }

    #[test]
    fn nodes_outside_the_sphere_or_below_the_threshold_are_empty() {
        let cloud = NoiseCloud::new(9, 2, 8, 4).expect("valid cloud");
        // The corner node [0, 1/8]³ is 0.65 from the centre; the mask ends at 0.45.
        assert_eq!(
            cloud.classify(NodeKey::new(3, 0, 0, 0)).expect("in tree"),
            NodeClass::EMPTY
        );
        // A threshold above the largest possible fBm (Σ amplitudes < 2) empties the whole cloud.
        let never = NoiseCloud::with_params(9, 2, 8, 4, NoiseParams::default().threshold(2.5))
            .expect("valid cloud");
        assert_eq!(
            never.classify(NodeKey::ROOT).expect("root"),
            NodeClass::EMPTY
        );
        // A threshold far below makes the sphere's core solid.
        let solid = NoiseCloud::with_params(9, 2, 8, 4, NoiseParams::default().threshold(-3.0))
            .expect("valid cloud");
        assert_eq!(
            solid.classify(NodeKey::new(3, 3, 3, 3)).expect("in tree"),
            NodeClass::constant(1.0)
        );
        assert!(conformance::check(&solid, &options()).constant_nodes > 0);
    }

    #[test]
    fn bad_parameters_are_typed_errors_naming_the_value() {
        let p = NoiseParams::default();
        for (params, name) in [
            (p.clone().octaves(0), "octaves"),
            (p.clone().frequency(5.0), "frequency"),
            (p.clone().persistence(1.5), "persistence"),
            (p.clone().gain(0.0), "gain"),
            (p.clone().threshold(f64::NAN), "threshold"),
            (p.clone().sphere([0.5; 3], 0.4, 0.5), "falloff"),
            (p.clone().sphere([0.5, f64::NAN, 0.5], 0.4, 0.1), "centre"),
        ] {
            let err = NoiseCloud::with_params(1, 2, 8, 3, params).expect_err(name);
            assert!(
                matches!(&err, NoiseError::BadParameter { name: n, .. } if *n == name),
                "{err}"
            );
        }
        let err = NoiseCloud::with_params(1, 2, 8, 3, p.frequency(5.0)).expect_err("frequency");
        assert!(err.to_string().contains('5') && err.to_string().contains("M/2 = 4"));
    }
}
