//! Instancing: any producer's volume repeated `A×B×C` times on a grid, its bricks shared between copies.
//!
//! **Layout.** Each copy occupies its source's tree cube (`R = M·N^(D−1)` finest voxels per axis): copy
//! `(a,b,c)` starts at `(a·R, b·R, c·R)`, so a copy whose dims are smaller than `R` is followed by
//! empty padding (the last copy on each axis is not padded: the volume ends with its data). With copies
//! on the tree cube's grid, every node of level `l ≥ j` (`N^j ≥ max(A,B,C)`) lies in one copy and *is*
//! the source's node of level `l − j`: instancing is exact at brick granularity at every level the
//! source has. The `j` coarser levels span several copies; they are built from the source's root brick
//! tiled over the grid (`M` must be a multiple of `N^j`) by the box filter in the source's sample type,
//! one factor N at a time ([`crate::mip::reduce`], [`Producer::sample_type`]), as a dense volume's
//! pyramid is: a source that fills its tree cube, tiled and made dense (`np.tile`), has the same voxels
//! at every level (bit for bit for integer types; a float source's levels above its root may differ by
//! a quantum, as they are reduced from its normalised root rather than from its values). A smaller
//! source's copies are padded, and each keeps its own pyramid: a coarse voxel that would straddle a
//! copy's data and its padding in a written-out volume is the copy's own there.
//!
//! **Borders and sharing.** A node's brick border reads its neighbours at the same level. Inside a copy
//! that is the source's own brick, so a node away from its copy's faces has its source node's brick and
//! content key: it is produced once for all copies. A node at a face towards another copy or towards the
//! padding reads the neighbouring copy's voxels (or zeros) there; its key adds which faces do, so such
//! bricks are produced once per face pattern (at most 2 per face: first/last copy on that axis or not).
//! Producing them reads the neighbouring source bricks too.
//!
//! **Shared subtrees.** Below a node of level `≥ j`, every descendant lies in the same copy and is the
//! source's descendant of the same relative position; whether it is a face node (and towards which
//! sides) follows from its source key and the node's own face pattern: a descendant can reach the
//! previous copy on an axis only if the node does, and the next copy or the padding only if the node's
//! brick does (a node that ends inside the source's data has descendants that do too). So its whole
//! subtree — classes, bricks, content keys — is a function of the source key and the face pattern, and
//! [`Producer::subtree_content`] packs those (as `brick_content` does, in the subtree key space): the
//! subtrees of nodes away from the faces between copies are produced once for all copies. Nodes of the
//! `j` coarser levels span several copies and name no subtree.
//!
//! **Classes** are the dense volume's, exactly: the range of every brick of the node's subtree, borders
//! included (a dense producer's subtree range). Away from the faces between copies that is the source's
//! class. At such a face it adds what the subtree's bricks read across it: at every level from the
//! node's down, the one-voxel shell around the node's region that lies in another copy or the padding,
//! read from the source (the tiled volume is periodic, clamped at its outer faces). The levels above
//! the source's root join their own bricks' ranges with their children's. So a source that fills its
//! tree cube, tiled and materialised as one dense volume (`np.tile`), has the same voxels in every
//! brick and the same classes. That matters to the image, not only to speed: the renderer integrates
//! constant nodes as leaves, and skips a transparent data node whole, which places the samples after
//! it differently from a march through it. Ranges are computed once per source node and face pattern
//! (the key of the shared bricks).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use thiserror::Error;

use crate::brick::{BrickLayout, Voxel, dequantize, quantize};
use crate::mip::{self, DType, Normaliser, Sample};
use crate::producer::grid::{BrickAxes, beyond_dims, level_dims};
use crate::producer::{Content, ContentKey, NodeClass, ProduceError, Producer, check_request};
use crate::tree::{NodeKey, TreeError, TreeShape};
use crate::volume::VolumeInfo;

#[derive(Debug, Error)]
pub enum InstanceError {
    #[error("an instance grid needs at least one copy per axis (got {0:?})")]
    EmptyGrid([u32; 3]),
    #[error(
        "a {grid:?} grid needs {j} more level(s) above the source, and brick size {m} is not a multiple of {n}^{j}"
    )]
    BrickTooSmall {
        grid: [u32; 3],
        j: u32,
        n: u32,
        m: u32,
    },
    #[error("no tree holds a {grid:?} grid of this source: {source}")]
    Tree {
        grid: [u32; 3],
        #[source]
        source: TreeError,
    },
    #[error("cannot classify the source's root: {0}")]
    Root(#[from] ProduceError),
}

#[derive(Debug)]
pub struct InstanceProducer {
    inner: Arc<dyn Producer>,
    info: VolumeInfo,
    grid: [u32; 3],
    /// Levels above the source's root: `N^j ≥ max(grid)`.
    j: u32,
    /// The source root's class (bounds every source voxel).
    root: NodeClass,
    /// Levels `0..j`, coarsest first, each its level's voxels over its dims (x fastest): made on first
    /// use ([`InstanceProducer::coarse_levels`]).
    coarse: Mutex<Option<Arc<Vec<Vec<Voxel>>>>>,
    /// Subtree ranges (stored voxels) of face nodes by source key and face pattern, and of the nodes
    /// above the source's root by key, as they are computed.
    ranges: Mutex<HashMap<(NodeKey, u8), (Voxel, Voxel)>>,
}

impl InstanceProducer {
    pub fn new(inner: Arc<dyn Producer>, grid: [u32; 3]) -> Result<Self, InstanceError> {
        if grid.contains(&0) {
            return Err(InstanceError::EmptyGrid(grid));
        }
        let source = inner.info().clone();
        let (n, m) = (source.tree.n, source.tree.brick_size);
        let widest = *grid.iter().max().unwrap_or(&1);
        let mut j = 0;
        while (n as u64).pow(j) < widest as u64 {
            j += 1;
        }
        if m % n.pow(j) != 0 {
            return Err(InstanceError::BrickTooSmall { grid, j, n, m });
        }
        let tree = TreeShape::new(n, m, source.tree.depth + j)
            .map_err(|source| InstanceError::Tree { grid, source })?;
        let r = source.tree.virtual_resolution();
        let dims = std::array::from_fn(|a| (grid[a] as u64 - 1) * r + source.dims[a]);
        let root = inner.classify(NodeKey::ROOT)?;
        let info = VolumeInfo {
            name: format!("{} ×{}x{}x{}", source.name, grid[0], grid[1], grid[2]),
            tree,
            dims,
            spacing: source.spacing,
            value_range: source.value_range,
        };
        Ok(Self {
            inner,
            info,
            grid,
            j,
            root,
            coarse: Mutex::new(None),
            ranges: Mutex::new(HashMap::new()),
        })
    }

    fn source(&self) -> &VolumeInfo {
        self.inner.info()
    }

    /// For a node of level `≥ j`: its copy, its source key, and per axis whether its brick reaches the
    /// previous copy (bit `2a`) or the next copy / the padding (bit `2a+1`).
    fn locate(&self, key: NodeKey) -> ([u32; 3], NodeKey, u8) {
        let li = key.level - self.j;
        let per_copy = self.source().tree.nodes_per_axis(li);
        let m = self.info.tree.brick_size as u64;
        let inner_dims = level_dims(self.source(), li);
        let coords = key.coords();
        let copy: [u32; 3] = std::array::from_fn(|a| (coords[a] as u64 / per_copy) as u32);
        let local: [u32; 3] = std::array::from_fn(|a| (coords[a] as u64 % per_copy) as u32);
        let mut faces = 0u8;
        for a in 0..3 {
            if local[a] == 0 && copy[a] > 0 {
                faces |= 1 << (2 * a);
            }
            if (local[a] as u64 + 1) * m >= inner_dims[a] && copy[a] + 1 < self.grid[a] {
                faces |= 1 << (2 * a + 1);
            }
        }
        let inner_key = NodeKey::new(li, local[0], local[1], local[2]);
        (copy, inner_key, faces)
    }

    /// The source's level-`li` voxel at `p` (in its level grid), zero beyond its dims (padding).
    fn source_voxel(
        &self,
        li: u32,
        p: [u64; 3],
        cache: &mut HashMap<NodeKey, Vec<Voxel>>,
    ) -> Result<Voxel, ProduceError> {
        let dims = level_dims(self.source(), li);
        if (0..3).any(|a| p[a] >= dims[a]) {
            return Ok(0);
        }
        let m = self.info.tree.brick_size as u64;
        let key = NodeKey::new(li, (p[0] / m) as u32, (p[1] / m) as u32, (p[2] / m) as u32);
        let layout = BrickLayout::new(self.info.tree.brick_size);
        let b = match cache.entry(key) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => {
                let mut b = vec![0; layout.voxels()];
                self.inner.produce_brick(key, &mut b)?;
                e.insert(b)
            }
        };
        let [x, y, z] = p.map(|c| (c % m) as usize + 1);
        Ok(b[layout.index(x, y, z)])
    }

    fn produce_fine(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        let (copy, inner_key, faces) = self.locate(key);
        let mut cache = HashMap::new();
        let layout = BrickLayout::new(self.info.tree.brick_size);
        let mut own = vec![0; layout.voxels()];
        self.inner.produce_brick(inner_key, &mut own)?;
        if faces == 0 {
            brick.copy_from_slice(&own);
            return Ok(());
        }
        let li = inner_key.level;
        let r = self.source().tree.level_resolution(li);
        let m = self.info.tree.brick_size as i64;
        let inner_dims = level_dims(self.source(), li);
        let axes = BrickAxes::new(
            key,
            self.info.tree.brick_size,
            level_dims(&self.info, key.level),
        );
        let e = layout.edge();
        for z in 0..e {
            for y in 0..e {
                for x in 0..e {
                    // Outer level voxel (clamped to the volume), then its copy and source position.
                    let p = [axes.axis(0)[x], axes.axis(1)[y], axes.axis(2)[z]];
                    let c: [u64; 3] = std::array::from_fn(|a| p[a] / r);
                    let s: [u64; 3] = std::array::from_fn(|a| p[a] % r);
                    let same_copy = (0..3).all(|a| c[a] == copy[a] as u64);
                    let in_dims = (0..3).all(|a| s[a] < inner_dims[a]);
                    let b: [i64; 3] =
                        std::array::from_fn(|a| s[a] as i64 - inner_key.coords()[a] as i64 * m + 1);
                    let in_own = (0..3).all(|a| (0..=m + 1).contains(&b[a]));
                    brick[layout.index(x, y, z)] = if same_copy && in_dims && in_own {
                        own[layout.index(b[0] as usize, b[1] as usize, b[2] as usize)]
                    } else {
                        self.source_voxel(li, s, &mut cache)?
                    };
                }
            }
        }
        Ok(())
    }

    /// A node of level `< j`: its brick cut from [`Self::coarse_levels`] (clamp-to-edge border, as
    /// every producer's).
    fn produce_coarse(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        let levels = self.coarse_levels()?;
        let level = &levels[key.level as usize];
        let dims = level_dims(&self.info, key.level);
        let axes = BrickAxes::new(key, self.info.tree.brick_size, dims);
        let layout = BrickLayout::new(self.info.tree.brick_size);
        let e = layout.edge();
        let (dx, dy) = (dims[0] as usize, dims[1] as usize);
        for z in 0..e {
            for y in 0..e {
                for x in 0..e {
                    let p = [axes.axis(0)[x], axes.axis(1)[y], axes.axis(2)[z]].map(|v| v as usize);
                    brick[layout.index(x, y, z)] = level[(p[2] * dy + p[1]) * dx + p[0]];
                }
            }
        }
        Ok(())
    }

    /// Levels `0..j` (index = level) of the instanced volume over their dims: level `j` would be the grid
    /// of source roots (zero in the padding); each coarser level is the box filter of the next finer one
    /// by N in the source's sample type, as a dense pyramid is built.
    fn coarse_levels(&self) -> Result<Arc<Vec<Vec<Voxel>>>, ProduceError> {
        let mut cached = self.coarse.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(levels) = cached.as_ref() {
            return Ok(levels.clone());
        }
        let layout = BrickLayout::new(self.info.tree.brick_size);
        let mut root = vec![0; layout.voxels()];
        self.inner.produce_brick(NodeKey::ROOT, &mut root)?;
        let m = self.info.tree.brick_size as usize;
        let root_dims = level_dims(self.source(), 0).map(|d| d as usize);
        let dims_j = level_dims(&self.info, self.j).map(|d| d as usize);
        let mut grid = Vec::with_capacity(dims_j.iter().product());
        for z in 0..dims_j[2] {
            for y in 0..dims_j[1] {
                for x in 0..dims_j[0] {
                    let q = [x, y, z];
                    let local = q.map(|c| c % m);
                    let voxel = if (0..3).any(|a| local[a] >= root_dims[a]) {
                        0
                    } else {
                        root[layout.index(local[0] + 1, local[1] + 1, local[2] + 1)]
                    };
                    grid.push(voxel);
                }
            }
        }
        let n = self.info.tree.n as usize;
        let value_range = self.info.value_range;
        // Finest first while reducing (each from the one before), then coarsest first.
        let mut levels: Vec<Vec<Voxel>> = Vec::with_capacity(self.j as usize);
        let mut finer_dims = dims_j;
        for _ in 0..self.j {
            let finer = levels.last().unwrap_or(&grid);
            let reduced = match self.inner.sample_type().unwrap_or(DType::U16) {
                DType::U8 => reduce_as::<u8>(finer, finer_dims, n, value_range),
                DType::U16 => reduce_as::<u16>(finer, finer_dims, n, value_range),
                DType::I16 => reduce_as::<i16>(finer, finer_dims, n, value_range),
                DType::F32 => reduce_as::<f32>(finer, finer_dims, n, value_range),
            };
            finer_dims = mip::reduced_dims(finer_dims, n);
            levels.push(reduced);
        }
        levels.reverse();
        let levels = Arc::new(levels);
        *cached = Some(levels.clone());
        Ok(levels)
    }

    /// The subtree range of node `key` in stored voxels: its class in the dense volume of the tiled
    /// data, exactly (module docs).
    fn subtree_range(&self, key: NodeKey) -> Result<(Voxel, Voxel), ProduceError> {
        if key.level >= self.j {
            let (_, inner_key, faces) = self.locate(key);
            let source = voxel_range(&self.inner.classify(inner_key)?);
            if faces == 0 {
                return Ok(source);
            }
            if let Some(&range) = self.memo().get(&(inner_key, faces)) {
                return Ok(range);
            }
            // What lies across the faces is bounded by the classes of the source nodes there; where
            // those add nothing to the node's own range (a copy's root, most nodes inside the data),
            // nothing needs reading. Otherwise: this level's shell, read, and each face child's range.
            let across = self.shell(key, |li, lo, hi| self.source_bound(li, lo, hi))?;
            let range = if join(source, across) == source {
                source
            } else {
                let mut range = join(
                    source,
                    self.shell(key, |li, lo, hi| self.source_voxels(li, lo, hi))?,
                );
                if key.level + 1 < self.info.tree.depth {
                    range = join(range, self.children_range(key)?);
                }
                range
            };
            self.memo().insert((inner_key, faces), range);
            return Ok(range);
        }
        // Above the source's root: keyed by the node itself (a face pattern no face node has).
        if let Some(&range) = self.memo().get(&(key, u8::MAX)) {
            return Ok(range);
        }
        let layout = BrickLayout::new(self.info.tree.brick_size);
        let mut brick = vec![0; layout.voxels()];
        self.produce_coarse(key, &mut brick)?;
        let own = brick
            .iter()
            .fold(EMPTY_RANGE, |(lo, hi), &v| (lo.min(v), hi.max(v)));
        let range = join(own, self.children_range(key)?);
        self.memo().insert((key, u8::MAX), range);
        Ok(range)
    }

    /// The union of the subtree ranges of `key`'s children inside the volume.
    fn children_range(&self, key: NodeKey) -> Result<(Voxel, Voxel), ProduceError> {
        let n = self.info.tree.n;
        let dims = level_dims(&self.info, key.level + 1);
        let mut range = EMPTY_RANGE;
        for child in 0..n * n * n {
            let child = key.child(n, child);
            if !beyond_dims(child, self.info.tree.brick_size, dims) {
                range = join(range, self.subtree_range(child)?);
            }
        }
        Ok(range)
    }

    fn memo(&self) -> std::sync::MutexGuard<'_, HashMap<(NodeKey, u8), (Voxel, Voxel)>> {
        self.ranges.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The range of what face node `key`'s brick reads outside its copy, at its own level: the
    /// one-voxel shell around its region that lies in another copy or in the padding. `range_of(li,
    /// lo, hi)` gives the range of the source's level-`li` voxels in the box `[lo, hi)` (source
    /// coordinates: the tiled volume is periodic, clamped at its outer faces); padding adds 0.
    fn shell(
        &self,
        key: NodeKey,
        range_of: impl Fn(u32, [u64; 3], [u64; 3]) -> Result<(Voxel, Voxel), ProduceError>,
    ) -> Result<(Voxel, Voxel), ProduceError> {
        let (copy, _, _) = self.locate(key);
        let m = self.info.tree.brick_size as u64;
        let li = key.level - self.j;
        let r = self.source().tree.level_resolution(li);
        let dims = level_dims(&self.info, key.level);
        let source_dims = level_dims(self.source(), li);
        let lo: [u64; 3] = key.coords().map(|c| c as u64 * m);
        // The grown box, clamped to the volume (clamp-to-edge at its outer faces).
        let g_lo: [u64; 3] = std::array::from_fn(|a| lo[a].saturating_sub(1));
        let g_hi: [u64; 3] = std::array::from_fn(|a| (lo[a] + m + 1).min(dims[a]));
        let mut range = EMPTY_RANGE;
        // A region reaching past the source's dims before another copy holds padding (zero).
        if (0..3)
            .any(|a| copy[a] + 1 < self.grid[a] && lo[a] - copy[a] as u64 * r + m > source_dims[a])
        {
            range = join(range, (0, 0));
        }
        // Only the faces of the grown box can leave the copy: a slab one voxel thick per side, split
        // where it crosses into another copy so each piece maps to one box of the source.
        for a in 0..3 {
            for side in [g_lo[a], g_hi[a] - 1] {
                if side / r == copy[a] as u64 {
                    // This side stays in the copy. Where its slab overhangs into another copy on a
                    // second axis (the grown box's edges and corners), that part lies on the second
                    // axis's side slab, walked when that side leaves the copy.
                    continue;
                }
                let mut box_lo = g_lo;
                let mut box_hi = g_hi;
                box_lo[a] = side;
                box_hi[a] = side + 1;
                range = join(
                    range,
                    self.periodic_range(li, box_lo, box_hi, r, source_dims, &range_of)?,
                );
            }
        }
        Ok(range)
    }

    /// The range over the box `[lo, hi)` of the instanced level whose source level is `li`, split at
    /// copy boundaries (period `r`) into boxes of the source; parts beyond the source's dims are
    /// padding (0).
    fn periodic_range(
        &self,
        li: u32,
        lo: [u64; 3],
        hi: [u64; 3],
        r: u64,
        source_dims: [u64; 3],
        range_of: &impl Fn(u32, [u64; 3], [u64; 3]) -> Result<(Voxel, Voxel), ProduceError>,
    ) -> Result<(Voxel, Voxel), ProduceError> {
        let pieces = |a: usize| {
            let mut out = Vec::new();
            let mut v = lo[a];
            while v < hi[a] {
                let end = ((v / r + 1) * r).min(hi[a]);
                out.push((v % r, end - (v / r) * r));
                v = end;
            }
            out
        };
        let (px, py, pz) = (pieces(0), pieces(1), pieces(2));
        let mut range = EMPTY_RANGE;
        for &(z0, z1) in &pz {
            for &(y0, y1) in &py {
                for &(x0, x1) in &px {
                    let (l, h) = ([x0, y0, z0], [x1, y1, z1]);
                    if (0..3).any(|a| h[a] > source_dims[a]) {
                        range = join(range, (0, 0));
                    }
                    let h: [u64; 3] = std::array::from_fn(|a| h[a].min(source_dims[a]));
                    if (0..3).all(|a| l[a] < h[a]) {
                        range = join(range, range_of(li, l, h)?);
                    }
                }
            }
        }
        Ok(range)
    }

    /// A bound on the source's level-`li` voxels in `[lo, hi)`, and on every finer level's below it:
    /// the union of the classes of the source nodes that cover the box.
    fn source_bound(
        &self,
        li: u32,
        lo: [u64; 3],
        hi: [u64; 3],
    ) -> Result<(Voxel, Voxel), ProduceError> {
        let m = self.info.tree.brick_size as u64;
        let mut range = EMPTY_RANGE;
        for z in lo[2] / m..=(hi[2] - 1) / m {
            for y in lo[1] / m..=(hi[1] - 1) / m {
                for x in lo[0] / m..=(hi[0] - 1) / m {
                    let key = NodeKey::new(li, x as u32, y as u32, z as u32);
                    range = join(range, voxel_range(&self.inner.classify(key)?));
                }
            }
        }
        Ok(range)
    }

    /// The range of the source's level-`li` voxels in `[lo, hi)`, read from its bricks.
    fn source_voxels(
        &self,
        li: u32,
        lo: [u64; 3],
        hi: [u64; 3],
    ) -> Result<(Voxel, Voxel), ProduceError> {
        let mut cache = HashMap::new();
        let mut range = EMPTY_RANGE;
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    let v = self.source_voxel(li, [x, y, z], &mut cache)?;
                    range = (range.0.min(v), range.1.max(v));
                }
            }
        }
        Ok(range)
    }
}

/// The range of nothing: joining it changes nothing.
const EMPTY_RANGE: (Voxel, Voxel) = (Voxel::MAX, Voxel::MIN);

/// A class's bounds as stored voxels (`Empty` is `[0, 0]`).
fn voxel_range(class: &NodeClass) -> (Voxel, Voxel) {
    let (lo, hi) = bounds(class);
    (quantize(lo), quantize(hi))
}

fn join(a: (Voxel, Voxel), b: (Voxel, Voxel)) -> (Voxel, Voxel) {
    (a.0.min(b.0), a.1.max(b.1))
}

/// One box-filter step of stored voxels in the sample type `T` they were normalised from over
/// `value_range`: voxels back to values, [`mip::reduce`], values to voxels (exact for integer types,
/// whose values the voxels hold exactly).
fn reduce_as<T: Sample>(
    voxels: &[Voxel],
    dims: [usize; 3],
    n: usize,
    value_range: [f64; 2],
) -> Vec<Voxel> {
    let [lo, hi] = value_range;
    let values: Vec<T> = voxels
        .iter()
        .map(|&q| T::from_f64(lo + q as f64 * (hi - lo) / 65535.0))
        .collect();
    let normaliser = Normaliser::new(value_range);
    mip::reduce(&values, dims, n)
        .into_iter()
        .map(|v| normaliser.voxel(v.to_f64()))
        .collect()
}

/// The bounds of a class (`Empty` is `[0,0]`).
fn bounds(class: &NodeClass) -> (f32, f32) {
    match class.content {
        Content::Empty => (0.0, 0.0),
        Content::Constant(v) => (v, v),
        Content::Data { min, max } => (min, max),
    }
}

impl Producer for InstanceProducer {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn sample_type(&self) -> Option<DType> {
        self.inner.sample_type()
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        let m = self.info.tree.brick_size;
        if beyond_dims(key, m, level_dims(&self.info, key.level))
            || self.root.content == Content::Empty
        {
            return Ok(NodeClass::EMPTY);
        }
        if key.level >= self.j {
            let (_, inner_key, faces) = self.locate(key);
            if faces == 0 {
                return self.inner.classify(inner_key);
            }
        }
        let (lo, hi) = self.subtree_range(key)?;
        if lo == hi {
            return Ok(NodeClass::constant(dequantize(lo)));
        }
        let terminal = key.level + 1 == self.info.tree.depth;
        Ok(NodeClass::data(dequantize(lo), dequantize(hi), terminal))
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        let m = self.info.tree.brick_size;
        if beyond_dims(key, m, level_dims(&self.info, key.level)) {
            brick.fill(0);
            return Ok(());
        }
        if key.level < self.j {
            self.produce_coarse(key, brick)
        } else {
            self.produce_fine(key, brick)
        }
    }

    fn produce_normals(
        &self,
        key: NodeKey,
        brick: &[Voxel],
        normals: &mut Vec<crate::brick::Normal>,
    ) -> Result<(), ProduceError> {
        if key.level >= self.j && key.level < self.info.tree.depth {
            let (_, inner_key, faces) = self.locate(key);
            if faces == 0 {
                // The source's own brick: its own normals (exact ones for SDF sources).
                return self.inner.produce_normals(inner_key, brick, normals);
            }
        }
        crate::brick::normals(brick, BrickLayout::new(self.info.tree.brick_size), normals);
        Ok(())
    }

    /// Source key (level, coords) and face pattern, packed: 5 + 3·32 + 6 bits.
    fn brick_content(&self, key: NodeKey) -> Option<ContentKey> {
        if key.level < self.j || key.level >= self.info.tree.depth {
            return None;
        }
        let (_, k, faces) = self.locate(key);
        Some(pack_source(k, faces))
    }

    /// The same packing as `brick_content`, for the subtree below (module docs): `None` for the
    /// levels spanning several copies, the finest level and nodes beyond the volume.
    fn subtree_content(&self, key: NodeKey) -> Option<ContentKey> {
        let m = self.info.tree.brick_size;
        if key.level < self.j
            || key.level + 1 >= self.info.tree.depth
            || self.root.content == Content::Empty
            || beyond_dims(key, m, level_dims(&self.info, key.level))
        {
            return None;
        }
        let (_, k, faces) = self.locate(key);
        Some(pack_source(k, faces))
    }
}

/// A source key and face pattern packed exactly: 5 + 3·32 + 6 bits.
fn pack_source(k: NodeKey, faces: u8) -> ContentKey {
    ContentKey(
        u128::from(k.level)
            | u128::from(k.x) << 5
            | u128::from(k.y) << 37
            | u128::from(k.z) << 69
            | u128::from(faces) << 101,
    )
}

#[cfg(test)]
mod tests {
    use std::collections::{HashMap, HashSet};

    use super::*;
    use crate::producer::conformance;
    use crate::producer::dense::{DenseProducer, DenseVolume};

    /// A 3×2×1 grid of a 40×24×32 source (bricks of 4, so copies are padded to 64³ on every axis).
    fn grid() -> InstanceProducer {
        let volume = DenseVolume::from_fn([40, 24, 32], [1.0; 3], |x, y, z| {
            ((x * 7 + y * 3 + z * 5) % 11) as f32 + if x < 6 { 0.0 } else { 20.0 }
        })
        .expect("valid volume");
        let source = DenseProducer::new(volume, 2, 4).expect("valid tree");
        InstanceProducer::new(Arc::new(source), [3, 2, 1]).expect("valid grid")
    }

    #[test]
    fn equal_subtree_keys_mean_equal_subtrees_across_copies_faces_and_padding() {
        let p = grid();
        assert_eq!(p.j, 2);
        let tree = p.info().tree;
        let mut keys = Vec::new();
        for level in 0..tree.depth - 1 {
            let per = tree.nodes_per_axis(level) as u32;
            for z in 0..per {
                for y in 0..per {
                    for x in 0..per {
                        keys.push(NodeKey::new(level, x, y, z));
                    }
                }
            }
        }
        let mut nodes_per_key: HashMap<ContentKey, usize> = HashMap::new();
        for &key in &keys {
            match p.subtree_content(key) {
                Some(k) => *nodes_per_key.entry(k).or_default() += 1,
                None => assert!(
                    key.level < p.j
                        || !matches!(p.classify(key).unwrap().content, Content::Data { .. }),
                    "{key} is a data node of a level inside one copy without a key"
                ),
            }
        }
        let mut histogram = [0usize; 8];
        for &n in nodes_per_key.values() {
            histogram[n.min(7)] += 1;
        }
        eprintln!("keys by nodes sharing them (1..=6, 7+): {histogram:?}");
        // Nodes away from the faces between copies share one key across the six copies (measured: 12
        // keys, [0, 108, 230, 120, 20, 0, 12, 0]); nodes on a face between two copies or next to the
        // padding are shared by fewer.
        assert_eq!(
            histogram[7], 0,
            "no key is shared by more nodes than there are copies"
        );
        assert!(histogram[6] >= 10, "{histogram:?}");
        let pairs = conformance::check_subtree_keys(&p, &keys, 2000);
        let expected: usize = nodes_per_key.values().map(|n| n - 1).sum();
        assert_eq!(
            pairs, expected,
            "every node compared with the first of its key"
        );
        // Faces and copies tell keys apart: the first node of copy (0,0,0) at level j+1 ends before the
        // data edge and has no neighbour copy on its low sides; copy (1,0,0)'s has one on x.
        let (a, b) = (NodeKey::new(3, 0, 0, 0), NodeKey::new(3, 2, 0, 0));
        assert_ne!(p.subtree_content(a), p.subtree_content(b));
        let distinct: HashSet<_> = keys.iter().filter_map(|&k| p.subtree_content(k)).collect();
        assert_eq!(distinct.len(), nodes_per_key.len());
    }
}
