//! The light's transmittance cached per brick, for interactive frames: a light that does not move while
//! the camera does pays for its shadows once, not every frame.
//!
//! A resident brick's entry holds the light's optical depth `−ln T` ([`super::light`]) at a grid of
//! points over its node, [`points_per_axis`] per axis from face to face (every other voxel of the brick's level),
//! each traced as a shadow cone whose footprint is the grid's spacing. A lit sample inside the node
//! interpolates them trilinearly instead of tracing a cone of its own. What an entry holds depends on
//! the brick, the light, the transfer function, the window and the level-of-detail rule — never on the
//! camera — so it stays valid while the camera moves, and is forgotten when:
//! - any of those inputs changes ([`LightKey`], compared at each render's start: all entries go);
//! - its slot receives another brick (the backend calls [`LightCache::forget`] as it writes bricks);
//! - one of its cones read a coarser stand-in for data not resident (the entry is *provisional*: used
//!   for the frame that made it, traced again by the next one, until its cones find what they want).
//!
//! Stills do not use it: their samples trace their own cones, so a converged still is exact
//! ([`super::caster`]); an interactive frame's lit samples differ from it by the interpolation.

use std::sync::{Arc, OnceLock};

use super::View;
use super::light::Lighting;
use super::transfer::{TfTables, Window};

/// What the entries were traced for: a render whose inputs differ forgets them all.
#[derive(Debug, Clone)]
pub struct LightKey {
    lighting: Lighting,
    tf: Arc<TfTables>,
    window: Window,
    lod_bias: f32,
    step_voxels: f32,
    amplify: super::amplify::Amplify,
}

impl LightKey {
    pub fn of(view: &View) -> Self {
        let s = &view.settings;
        Self {
            lighting: s.lighting,
            tf: view.tf.clone(),
            window: view.window,
            lod_bias: s.lod_bias,
            step_voxels: s.step_voxels,
            amplify: s.amplify,
        }
    }

    fn same(&self, other: &LightKey) -> bool {
        self.lighting == other.lighting
            && self.window == other.window
            && self.lod_bias == other.lod_bias
            && self.step_voxels == other.step_voxels
            && self.amplify == other.amplify
            && (Arc::ptr_eq(&self.tf, &other.tf) || self.tf.same_tables(&other.tf))
    }
}

/// Grid points per axis of a brick of `brick_size` voxels: every other voxel, both faces included.
pub fn points_per_axis(brick_size: u32) -> usize {
    brick_size.div_ceil(2) as usize + 1
}

/// One brick's grid of optical depths towards the light, x fastest.
#[derive(Debug)]
pub struct LightEntry {
    pub values: Box<[f32]>,
    /// Some cone read a coarser stand-in for data not resident: good for this frame only.
    pub provisional: bool,
}

/// Per slot, the entry traced for it, if any.
#[derive(Debug, Default)]
pub struct LightCache {
    key: Option<LightKey>,
    slots: Vec<OnceLock<LightEntry>>,
    points: usize,
}

impl LightCache {
    /// Readies the cache for a render of `view` from pools of `slots` slots of `brick_size`-voxel
    /// bricks: all entries go if the inputs changed (or the pools did), provisional ones always.
    pub fn begin(&mut self, view: &View, slots: usize, brick_size: u32) {
        let key = LightKey::of(view);
        let points = points_per_axis(brick_size);
        let same = self.slots.len() == slots
            && self.points == points
            && self.key.as_ref().is_some_and(|k| k.same(&key));
        if same {
            for entry in &mut self.slots {
                if entry.get().is_some_and(|e| e.provisional) {
                    entry.take();
                }
            }
        } else {
            self.slots = (0..slots).map(|_| OnceLock::new()).collect();
            self.points = points;
        }
        self.key = Some(key);
    }

    /// Forgets the entry of slot `slot` (it is receiving another brick).
    pub fn forget(&mut self, slot: usize) {
        if let Some(entry) = self.slots.get_mut(slot) {
            entry.take();
        }
    }

    /// The entry of slot `slot`, traced by `trace` if there is none (one thread traces it; others that
    /// need it meanwhile wait for it).
    #[inline]
    pub fn entry(&self, slot: usize, trace: impl FnOnce() -> LightEntry) -> &LightEntry {
        self.slots[slot].get_or_init(trace)
    }

    /// Grid points per axis.
    pub fn points(&self) -> usize {
        self.points
    }
}

/// Trilinear interpolation of an entry's grid at grid coordinates `u` (each in `[0, points − 1]`).
#[inline]
pub fn interpolate(values: &[f32], points: usize, u: [f32; 3]) -> f32 {
    let last = (points - 1) as f32;
    let mut i0 = [0usize; 3];
    let mut f = [0f32; 3];
    for a in 0..3 {
        let c = u[a].clamp(0.0, last);
        let fl = c.floor().min(last - 1.0).max(0.0);
        i0[a] = fl as usize;
        f[a] = c - fl;
    }
    let at = |x: usize, y: usize, z: usize| values[(z * points + y) * points + x];
    let [x, y, z] = i0;
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let c00 = lerp(at(x, y, z), at(x + 1, y, z), f[0]);
    let c10 = lerp(at(x, y + 1, z), at(x + 1, y + 1, z), f[0]);
    let c01 = lerp(at(x, y, z + 1), at(x + 1, y, z + 1), f[0]);
    let c11 = lerp(at(x, y + 1, z + 1), at(x + 1, y + 1, z + 1), f[0]);
    lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_exact_for_a_trilinear_function_and_hits_the_grid() {
        let points = 5;
        let f = |x: f32, y: f32, z: f32| 0.5 + 0.1 * x - 0.05 * y + 0.02 * z + 0.01 * x * y * z;
        let mut values = vec![0.0; points * points * points];
        for z in 0..points {
            for y in 0..points {
                for x in 0..points {
                    values[(z * points + y) * points + x] = f(x as f32, y as f32, z as f32);
                }
            }
        }
        for u in [
            [0.0, 0.0, 0.0],
            [4.0, 4.0, 4.0],
            [1.25, 3.5, 0.75],
            [3.99, 0.01, 2.0],
        ] {
            let got = interpolate(&values, points, u);
            assert!((got - f(u[0], u[1], u[2])).abs() < 1e-5, "{u:?}");
        }
        // Outside the grid: clamped to its faces.
        assert!((interpolate(&values, points, [-1.0, 0.0, 0.0]) - f(0.0, 0.0, 0.0)).abs() < 1e-6);
    }
}
