//! kd-restart: from the root down to the node containing a point at the level of detail a ray's cone
//! wants, or as far as the resident tree allows. No stack: the next node is found again from the root —
//! or taken from the previous ray of the tile where one of its descents provably ends at the same node
//! ([`RecentDescents`]). A descent stops early where the tree ends (terminal), where the children are
//! not resident, at a constant node, or at a node whose value range the transfer function makes
//! transparent; it files no requests and stamps nothing ([`super::feedback`] decides what counts).

use glam::{UVec3, Vec3};

use super::FrameConstants;
use super::Mode;
use super::feedback::Scratch;
use super::sample::BrickRef;
use crate::float_index::cell_index3;
use crate::node::{Node, SlotCoord};
use crate::render::lod::{MAX_LEVELS, target_of};
use crate::render::recent_descents::{Reach, RecentDescents};
use crate::tree::child_index;

/// A brick found on the way down, before its slices are taken ([`FrameConstants::brick_ref`]).
#[derive(Clone, Copy)]
pub(super) struct BrickAt {
    pub(super) slot: SlotCoord,
    pub(super) lo: Vec3,
    pub(super) size: f32,
    pub(super) level: u32,
    pub(super) node: UVec3,
    /// `node mod N`: which child of its parent the node is.
    pub(super) child: [u8; 3],
}

/// Where a descent ended.
#[derive(Clone, Copy)]
pub(super) enum Located<'a> {
    /// A region of one transfer-function coordinate: constant nodes (`exact`: the field is `lo = hi`
    /// throughout), and data nodes whose whole windowed range `[lo, hi]` is transparent
    /// ([`super::segment::UniformRegion`]).
    Uniform { lo: f32, hi: f32, exact: bool },
    /// A data region sampled from `fine`, blended with `coarse` (its parent) when present.
    Data {
        fine: BrickRef<'a>,
        coarse: Option<BrickRef<'a>>,
    },
    /// Nothing resident at all (only before the root brick exists): treated as transparent.
    Nothing,
}

#[derive(Clone, Copy)]
pub(super) struct Descent<'a> {
    pub(super) located: Located<'a>,
    /// Tree-space box of the deepest node reached: the ray samples this result until it leaves it.
    pub(super) lo: Vec3,
    pub(super) size: f32,
    /// Level and pool index of the deepest node, and of its parent with whether the parent has a brick.
    pub(super) level: u32,
    pub(super) parent: Option<(u32, bool)>,
    /// Node tiles passed on the way down, root tile first: what the ray needs resident to get here.
    pub(super) path: [u32; MAX_LEVELS],
    pub(super) path_len: usize,
    /// Pool index of the deepest node, whether it has a brick, and whether it stopped the descent for
    /// want of children (not subdivided): what [`FrameConstants::file_requests`] asks for.
    pub(super) node: u32,
    pub(super) has_brick: bool,
    pub(super) unsubdivided: bool,
    /// Target levels (inclusive) whose descents to the same point stop at this node: one where the
    /// level of detail stopped it, all from its level down where the tree did ([`RecentDescents`]).
    pub(super) targets: [u32; 2],
}

impl Descent<'_> {
    /// The descent reached the node the level of detail wants (or a terminal, constant or transparent
    /// node above it) and that node's own brick: nothing coarser stands in.
    pub(super) fn complete(&self) -> bool {
        matches!(self.located, Located::Uniform { .. }) || (!self.unsubdivided && self.has_brick)
    }
}

/// Where a descent stands on its way down: the current node, the path to it, and the two finest bricks
/// found so far (only the last two are ever sampled, so their slices are taken at the end).
struct Walk {
    /// Pool index, level, tree-space box, integer coordinates within the level, and which child of its
    /// parent it is, of the current node.
    node: u32,
    level: u32,
    lo: Vec3,
    size: f32,
    coords: UVec3,
    child: [u8; 3],
    /// The node above the current one, and whether it has a brick.
    parent: Option<(u32, bool)>,
    path: [u32; MAX_LEVELS],
    path_len: usize,
    best: Option<BrickAt>,
    /// `best`'s parent's brick, when `best`'s parent has one.
    parent_of_best: Option<BrickAt>,
}

impl Walk {
    fn root() -> Self {
        Self {
            node: 0,
            level: 0,
            lo: Vec3::ZERO,
            size: 1.0,
            coords: UVec3::ZERO,
            child: [0; 3],
            parent: None,
            path: [0; MAX_LEVELS],
            path_len: 1,
            best: None,
            parent_of_best: None,
        }
    }

    /// Notes the current node's brick, if it has one, as the finest found. Returns whether it has one.
    #[inline]
    fn note_brick(&mut self, brick: Option<SlotCoord>) -> bool {
        let Some(slot) = brick else {
            return false;
        };
        let level = self.level;
        self.parent_of_best = self.best.filter(|pb| pb.level + 1 == level);
        self.best = Some(BrickAt {
            slot,
            lo: self.lo,
            size: self.size,
            level,
            node: self.coords,
            child: self.child,
        });
        true
    }

    /// Steps into the child holding `p` of the current node, whose children are tile `tile`.
    #[inline]
    fn enter_child(&mut self, p: Vec3, n: u32, tile: u32, tile_nodes: u32, has_brick: bool) {
        // A tree has at most MAX_LEVELS levels, so the path (one tile per level) fits.
        self.path[self.path_len] = tile;
        self.path_len += 1;
        // The child holding p; rounding may put p a hair outside the node: the nearest child then.
        let rel = (p - self.lo) * (n as f32 / self.size);
        let c = cell_index3(rel.x, rel.y, rel.z, n - 1);
        self.size /= n as f32;
        self.lo += Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * self.size;
        self.child = c.map(|c| c as u8);
        self.coords = self
            .coords
            .wrapping_mul(UVec3::splat(n))
            .wrapping_add(UVec3::from(c));
        self.parent = Some((self.node, has_brick));
        self.node = tile * tile_nodes + child_index(n, c);
        self.level += 1;
    }

    /// The descent ending at the current node.
    fn end<'a>(
        &self,
        located: Located<'a>,
        has_brick: bool,
        unsubdivided: bool,
        targets: [u32; 2],
    ) -> Descent<'a> {
        Descent {
            located,
            lo: self.lo,
            size: self.size,
            level: self.level,
            parent: self.parent,
            path: self.path,
            path_len: self.path_len,
            node: self.node,
            has_brick,
            unsubdivided,
            targets,
        }
    }
}

impl<'d> FrameConstants<'d> {
    /// The node containing `p` at the wanted level: a recent descent of this tile that answers it
    /// ([`RecentDescents`]), or a new descent (kept for the next rays). Files what the descent asks for
    /// either way. Returns whether the descent is new: only a new one has anything to stamp in a frame.
    #[inline]
    pub(super) fn locate<'r>(
        &'d self,
        p: Vec3,
        level_wanted: f32,
        mode: Mode,
        recent: &'r mut RecentDescents<Descent<'d>>,
        scratch: &mut Scratch,
    ) -> (&'r Descent<'d>, bool) {
        let target = target_of(level_wanted);
        let noisy = self.noisy_below(level_wanted);
        if let Some(i) = recent.find(p, target, noisy) {
            scratch.stats.descents_reused += 1;
            let descent = recent.get(i);
            self.file_requests(descent, level_wanted, mode, scratch);
            return (descent, false);
        }
        let descent = self.descend(p, target, noisy, scratch);
        self.file_requests(&descent, level_wanted, mode, scratch);
        let reach = Reach::new(
            descent.lo,
            descent.size,
            descent.level,
            descent.targets,
            noisy,
        );
        (recent.insert(reach, descent), true)
    }

    /// Noise may apply below `level_wanted`: value ranges widen by what it can add (`amplify::widen`).
    #[inline]
    fn noisy_below(&self, level_wanted: f32) -> bool {
        self.amplify.octaves > 0 && level_wanted > self.amplify.finest as f32
    }

    /// kd-restart: from the root down to the node containing `p` at level `target`, or as far as the
    /// resident tree allows, with value ranges widened by the noise where `noisy`. Files no requests
    /// ([`Self::file_requests`]) and stamps nothing — the caller decides what counts as used
    /// ([`Self::stamp_descent`]).
    pub(super) fn descend(
        &self,
        p: Vec3,
        target: u32,
        noisy: bool,
        scratch: &mut Scratch,
    ) -> Descent<'_> {
        let pools = self.pools;
        let mut walk = Walk::root();
        scratch.stats.descents += 1;
        // Where the tree stops a descent, every deeper target stops there too; where the target does,
        // only that target.
        let (has_brick, unsubdivided, targets) = loop {
            let node = pools.nodes[walk.node as usize];
            if let Some(located) = self.uniform(node, walk.node, noisy) {
                scratch.descent_ends[walk.level as usize] += 1;
                let targets = [walk.level, u32::MAX];
                return walk.end(located, node.brick().is_some(), false, targets);
            }
            // Only where a brick is, and without building its slices: most levels of a descent are
            // passed through, and only the last two bricks found are sampled.
            let has_brick = walk.note_brick(node.brick());
            if node.is_terminal() {
                break (has_brick, false, [walk.level, u32::MAX]);
            }
            if walk.level >= target {
                break (has_brick, false, [walk.level, walk.level]);
            }
            let tile = node.child_tile();
            if tile == 0 {
                break (has_brick, true, [walk.level + 1, u32::MAX]);
            }
            walk.enter_child(p, self.n, tile, pools.layout.tile_nodes, has_brick);
        };
        // Only the bricks a ray samples count as used: ancestors passed on the way down may be evicted
        // (the root's brick, pinned, is the last fallback).
        scratch.descent_ends[walk.level as usize] += 1;
        let located = match walk.best {
            // Blend only when the sampled brick is the deepest node's own (not a fallback ancestor's).
            Some(fine) => {
                let coarse = if fine.level == walk.level {
                    walk.parent_of_best.map(|b| self.brick_ref(b))
                } else {
                    None
                };
                Located::Data {
                    fine: self.brick_ref(fine),
                    coarse,
                }
            }
            None => Located::Nothing,
        };
        walk.end(located, has_brick, unsubdivided, targets)
    }

    /// What a node stands for if it is one transfer-function coordinate throughout: a constant node, or
    /// a data node (pool index `index`) whose windowed range, widened by the noise where `noisy`, is
    /// transparent.
    #[inline]
    fn uniform(&self, node: Node, index: u32, noisy: bool) -> Option<Located<'d>> {
        if node.is_constant() {
            let x = self.window.apply(node.constant_value());
            return Some(Located::Uniform {
                lo: x,
                hi: x,
                exact: true,
            });
        }
        let (x_lo, x_hi) = self.window.range(self.pools.ranges[index as usize]);
        let (w_lo, w_hi) = self.noise_widened((x_lo, x_hi), noisy);
        self.tf
            .is_transparent(w_lo, w_hi)
            .then_some(Located::Uniform {
                lo: x_lo,
                hi: x_hi,
                exact: false,
            })
    }
}
