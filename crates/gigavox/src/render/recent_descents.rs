//! The last few kd-restart descents of one tile of rays, answered again without walking the tree.
//!
//! Neighbouring rays of a tile cross the same nodes in the same order, so most descents end where one of
//! the previous rays' did. A descent from the root to a node depends only on the point, the level it
//! stops at and the pools (unchanged during a render), so an earlier descent answers a new one exactly
//! when the new point would take the same child at every level on the way down and stop at the same
//! node. The caster keeps one [`RecentDescents`] per tile and render: its content depends only on the
//! tile's earlier rays, in their fixed order, whatever thread casts the tile.
//!
//! # When a point takes the same path
//!
//! A descent picks the child `⌊(p − lo)·N/size⌋` at each level, in floats: near a node's face the rounded
//! result may differ from the exact one, and from the box the descent stored. A point at least
//! [`margin`] inside the box on every axis is far from every face the descent tests on its way down (the
//! node's faces are the nearest ones) compared with the rounding errors: each level's corner `lo` is
//! rounded once (at most an ulp of 1, 2⁻²⁴, in the unit tree cube, accumulating over the levels) and
//! each child index is a subtraction and a product of numbers below `N`, relative error below 2⁻²³. The
//! margin allows four ulps of 1 per level, more than both together. Deep nodes narrower than twice the
//! margin are never reused; they are still found by descents.

use glam::Vec3;

/// Descents kept per tile. The next ray follows the previous one's trail, so the ring must hold that
/// ray's whole trail: the CT bunny at 512² averages four descents per ray, and 32 leave room for the
/// long ones.
pub const RECENT: usize = 32;

/// How far inside a node of `level` a point must lie for its descent to be reused (tree space, where
/// the tree is the unit cube; see the module docs).
pub fn margin(level: u32) -> f32 {
    (level as f32 + 4.0) * 4.0 * f32::EPSILON / 2.0
}

/// Which descents a stored one answers: points in the box shrunk by [`margin`], the levels of detail
/// whose descents stop at the same node, and the same noise widening.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reach {
    inner_lo: Vec3,
    inner_hi: Vec3,
    /// Target levels (inclusive) whose descents stop at this node.
    targets: [u32; 2],
    noisy: bool,
}

impl Reach {
    /// The reach of a descent that ended at the node `[lo, lo + size]` of `level`, for the target
    /// levels `targets` and noise widening `noisy`; no point at all where the node is too small.
    pub fn new(lo: Vec3, size: f32, level: u32, targets: [u32; 2], noisy: bool) -> Self {
        let m = margin(level);
        let (inner_lo, inner_hi) = if size > 2.0 * m {
            (lo + Vec3::splat(m), lo + Vec3::splat(size - m))
        } else {
            (Vec3::INFINITY, Vec3::NEG_INFINITY)
        };
        Self {
            inner_lo,
            inner_hi,
            targets,
            noisy,
        }
    }

    /// Whether a descent to `p` stopping at `target` with widening `noisy` ends where this one did.
    #[inline]
    pub fn answers(&self, p: Vec3, target: u32, noisy: bool) -> bool {
        self.targets[0] <= target
            && target <= self.targets[1]
            && self.noisy == noisy
            && p.cmpge(self.inner_lo).all()
            && p.cmple(self.inner_hi).all()
    }
}

/// How many entries of the previous ray's trail a lookup tries, from where the last one matched: a
/// ray that crosses a node its neighbour did not (or skips one) finds the trail again one or two on.
const LOOK_AHEAD: usize = 4;

/// Longest trail kept per ray; a longer ray's later descents are not offered to the next ray.
const TRAIL: usize = 64;

/// A ring of the last [`RECENT`] descents with their reach, and the *trails* of the current and the
/// previous ray: the entries each used, in order. The next ray of a tile crosses about the same nodes in
/// the same order, so a lookup tries the previous ray's trail from where it last matched — a couple of
/// tests instead of a scan of the ring. Any entry that answers is a correct answer (see the module
/// docs); the trail only decides which are tried.
#[derive(Debug)]
pub struct RecentDescents<T> {
    entries: Vec<(Reach, T)>,
    /// The entry inserted last.
    newest: usize,
    /// Ring indices the previous ray used, in order, and how far along it the current ray is.
    previous: Trail,
    cursor: usize,
    current: Trail,
}

#[derive(Debug, Clone, Copy)]
struct Trail {
    entries: [u8; TRAIL],
    len: usize,
}

impl Trail {
    const EMPTY: Trail = Trail {
        entries: [0; TRAIL],
        len: 0,
    };

    #[inline]
    fn push(&mut self, i: usize) {
        if self.len < TRAIL {
            // RECENT ≤ 256: ring indices fit a byte.
            self.entries[self.len] = i as u8;
            self.len += 1;
        }
    }
}

impl<T> Default for RecentDescents<T> {
    fn default() -> Self {
        Self {
            entries: Vec::with_capacity(RECENT),
            newest: RECENT - 1,
            previous: Trail::EMPTY,
            cursor: 0,
            current: Trail::EMPTY,
        }
    }
}

impl<T> RecentDescents<T> {
    /// Starts the next ray: the one before becomes the trail to follow.
    #[inline]
    pub fn begin_ray(&mut self) {
        if self.current.len > 0 {
            std::mem::swap(&mut self.previous, &mut self.current);
            self.current.len = 0;
        }
        self.cursor = 0;
    }

    /// The entry ([`Self::get`]) of a stored descent that answers a descent to `p` stopping at `target`
    /// with widening `noisy`, among the next [`LOOK_AHEAD`] entries of the previous ray's trail.
    #[inline]
    pub fn find(&mut self, p: Vec3, target: u32, noisy: bool) -> Option<usize> {
        let end = (self.cursor + LOOK_AHEAD).min(self.previous.len);
        let (j, i) = (self.cursor..end)
            .map(|j| (j, self.previous.entries[j] as usize))
            .find(|&(_, i)| {
                self.entries
                    .get(i)
                    .is_some_and(|(reach, _)| reach.answers(p, target, noisy))
            })?;
        self.cursor = j + 1;
        self.current.push(i);
        Some(i)
    }

    /// The descent stored in entry `i` (from [`Self::find`]).
    #[inline]
    pub fn get(&self, i: usize) -> &T {
        &self.entries[i].1
    }

    /// Stores `value` with its reach (replacing the oldest entry when full) and returns it.
    pub fn insert(&mut self, reach: Reach, value: T) -> &T {
        self.newest = (self.newest + 1) % RECENT;
        if self.entries.len() < RECENT {
            self.entries.push((reach, value));
        } else {
            self.entries[self.newest] = (reach, value);
        }
        self.current.push(self.newest);
        &self.entries[self.newest].1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A new ray that looks for `p` first.
    fn first_of_a_ray(
        recent: &mut RecentDescents<u32>,
        p: Vec3,
        target: u32,
        noisy: bool,
    ) -> Option<u32> {
        recent.begin_ray();
        recent.find(p, target, noisy).map(|i| *recent.get(i))
    }

    #[test]
    fn answers_inside_the_margin_for_its_levels_and_widening_only() {
        let mut recent = RecentDescents::default();
        let lo = Vec3::new(0.25, 0.5, 0.0);
        recent.insert(Reach::new(lo, 0.25, 2, [2, 2], false), 7u32);
        let centre = lo + Vec3::splat(0.125);
        let mut first = |p, target, noisy| first_of_a_ray(&mut recent, p, target, noisy);
        assert_eq!(first(centre, 2, false), Some(7));
        assert_eq!(first(centre, 3, false), None, "another target level");
        assert_eq!(first(centre, 2, true), None, "another widening");
        let m = margin(2);
        assert_eq!(first(lo + Vec3::splat(m), 2, false), Some(7));
        for axis in 0..3 {
            let mut near = centre;
            near[axis] = lo[axis] + m * 0.5;
            assert_eq!(first(near, 2, false), None, "near the low face {axis}");
            near[axis] = lo[axis] + 0.25 - m * 0.5;
            assert_eq!(first(near, 2, false), None, "near the high face {axis}");
        }
        // A node narrower than twice the margin answers nothing.
        recent.begin_ray();
        let tiny = Reach::new(lo, 1.5 * m, 2, [2, 2], false);
        assert_eq!(recent.insert(tiny, 8), &8);
        assert_eq!(
            first_of_a_ray(&mut recent, lo + Vec3::splat(0.75 * m), 2, false),
            None
        );
    }

    /// Node `k` of a row of nodes along x, and a point inside it.
    fn node(k: usize) -> Reach {
        let lo = Vec3::new(k as f32 / 64.0, 0.0, 0.0);
        Reach::new(lo, 1.0 / 64.0, 6, [6, u32::MAX], false)
    }
    fn inside(k: usize) -> Vec3 {
        Vec3::new((k as f32 + 0.5) / 64.0, 0.5 / 64.0, 0.5 / 64.0)
    }

    /// Looks up the nodes of one ray in order, inserting those not found; returns which were found.
    fn ray(recent: &mut RecentDescents<u32>, nodes: &[usize]) -> Vec<bool> {
        recent.begin_ray();
        nodes
            .iter()
            .map(|&k| {
                let found = recent.find(inside(k), 6, false).map(|i| *recent.get(i));
                if let Some(v) = found {
                    assert_eq!(v as usize, k, "a stored descent answers its own node only");
                } else {
                    recent.insert(node(k), k as u32);
                }
                found.is_some()
            })
            .collect()
    }

    #[test]
    fn the_next_ray_follows_the_previous_ones_trail() {
        let mut recent = RecentDescents::default();
        assert_eq!(ray(&mut recent, &[0, 1, 2, 3, 4, 5]), [false; 6]);
        // Crosses the same nodes, plus node 9 between 2 and 3, and not node 4: found again after both.
        assert_eq!(
            ray(&mut recent, &[0, 1, 2, 9, 3, 5]),
            [true, true, true, false, true, true]
        );
        // The next ray follows that trail, node 9 included.
        assert_eq!(ray(&mut recent, &[0, 1, 2, 9, 3, 5]), [true; 6]);
        // Only the next entries of the trail are tried: node 5, five on, is descended to again (and
        // stored twice), and node 0 is still found at the trail's start.
        assert_eq!(ray(&mut recent, &[5, 0]), [false, true]);
    }

    #[test]
    fn keeps_the_last_entries() {
        let mut recent = RecentDescents::default();
        let first: Vec<usize> = (0..RECENT).collect();
        assert_eq!(ray(&mut recent, &first), [false; RECENT]);
        assert_eq!(ray(&mut recent, &first), [true; RECENT], "all kept");
        // As many new nodes again replace every entry: the first ray's nodes are gone.
        let second: Vec<usize> = (RECENT..2 * RECENT).collect();
        assert_eq!(ray(&mut recent, &second), [false; RECENT]);
        recent.begin_ray();
        assert!(
            first
                .iter()
                .all(|&k| recent.find(inside(k), 6, false).is_none())
        );
    }
}
