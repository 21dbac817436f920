//! A grid as z-slabs: the [`SlabReader`] over one scalar grid.
//!
//! The volume is the grid's active bounding box in index space (dims = its size, the voxel at its
//! minimum corner is voxel 0). A slab starts as the background; root tiles, internal-node tiles and
//! leaves that meet it are then written over it with their stored values (active or not: OpenVDB
//! keeps inactive values at the background, or at ±background in a level set, and `getValue` returns
//! them). Only the leaves that meet the slab are decoded, read from the positions the tree recorded,
//! and kept only while later planes still need them; what is held is the tree's topology, the tile
//! values, and the leaves of at most two slabs.
//!
//! Level sets (`class = level set`) are yielded as `max(0, −φ)`, the depth inside the surface in world
//! units, unless read with [`Values::AsStored`]: zero outside, rising from the surface inwards, so
//! every density transfer function shows a solid and the outside is empty space to skip.

use std::collections::HashMap;

use gigavox::mip::DType;

use super::grid::{Class, Grid};
use super::input::Input;
use super::topology::{LEAF_VALUES, ROOT_CHILD, Region};
use crate::error::Result;
use crate::samples::Samples;
use crate::source::{Header, SlabReader};

/// The largest xy plane read (16384²): a slab is whole planes, so this bounds what one plane costs
/// (and what a corrupt node position can make the reader allocate).
pub const MAX_PLANE_VOXELS: usize = 1 << 28;

/// What values a reader yields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Values {
    /// Level sets mapped to the depth inside the surface; other grids as stored.
    ForRendering,
    /// Every grid as stored (narrowed to f32).
    AsStored,
}

#[derive(Debug)]
pub struct VdbReader {
    input: Input,
    grid: Grid,
    header: Header,
    values: Values,
    /// The next plane, in index space.
    next_z: i64,
    /// Decoded leaves by index into `grid.tree.leaves`.
    leaves: HashMap<usize, Vec<f32>>,
}

impl VdbReader {
    pub fn new(input: Input, grid: Grid, values: Values) -> Result<Self> {
        let r = grid.region;
        let mut dims = [0usize; 3];
        for (d, (lo, hi)) in dims.iter_mut().zip(r.lo.iter().zip(&r.hi)) {
            *d = usize::try_from(hi - lo)
                .map_err(|_| input.bad("active bounding box does not fit in memory"))?;
        }
        let plane = dims[0].checked_mul(dims[1]);
        let total = plane.and_then(|p| p.checked_mul(dims[2]));
        if plane.is_none_or(|p| p > MAX_PLANE_VOXELS) || total.is_none() {
            return Err(input.unsupported(format!(
                "grid {:?}'s active bounding box is {} x {} x {} voxels; gigavox reads grids whose \
                 xy planes hold at most {MAX_PLANE_VOXELS} voxels",
                grid.summary.name, dims[0], dims[1], dims[2]
            )));
        }
        let p = grid.placement;
        // Voxel i's centre is at index lo + i, world (lo + i)·s + t; the volume's corner is half a
        // voxel before voxel 0's centre.
        let origin = [0, 1, 2].map(|a| (r.lo[a] as f64 - 0.5) * p.spacing[a] + p.translation[a]);
        let header = Header {
            dims,
            dtype: DType::F32,
            spacing: p.spacing,
            unit: None,
            origin,
        };
        Ok(Self {
            next_z: r.lo[2],
            input,
            grid,
            header,
            values,
            leaves: HashMap::new(),
        })
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    fn leaf(&mut self, i: usize) -> Result<&[f32]> {
        if !self.leaves.contains_key(&i) {
            let leaf = &self.grid.tree.leaves[i];
            self.input.seek(leaf.values_pos, "leaf values")?;
            let mut v = vec![0.0; LEAF_VALUES];
            self.grid.codec.read(
                &mut self.input,
                LEAF_VALUES,
                &leaf.value_mask,
                Some(&mut v),
                "leaf values",
            )?;
            self.leaves.insert(i, v);
        }
        Ok(&self.leaves[&i])
    }
}

/// Writes `value` over the part of `slab` (covering `bounds`, x fastest) that `region` covers.
fn fill(slab: &mut [f32], bounds: &Region, region: &Region, value: f32) {
    let Some(r) = bounds.intersect(region) else {
        return;
    };
    let [nx, ny, _] = [0, 1, 2].map(|a| (bounds.hi[a] - bounds.lo[a]) as usize);
    let [x0, x1] = [r.lo[0], r.hi[0]].map(|x| (x - bounds.lo[0]) as usize);
    for z in r.lo[2]..r.hi[2] {
        for y in r.lo[1]..r.hi[1] {
            let row = ((z - bounds.lo[2]) as usize * ny + (y - bounds.lo[1]) as usize) * nx;
            slab[row + x0..row + x1].fill(value);
        }
    }
}

impl SlabReader for VdbReader {
    fn header(&self) -> &Header {
        &self.header
    }

    fn read_planes(&mut self, planes: usize) -> Result<Samples> {
        let r = self.grid.region;
        let z0 = self.next_z;
        let z1 = z0 + planes as i64;
        let bounds = Region {
            lo: [r.lo[0], r.lo[1], z0],
            hi: [r.hi[0], r.hi[1], z1],
        };
        let [nx, ny] = [self.header.dims[0], self.header.dims[1]];
        let mut slab = vec![self.grid.tree.background; planes * nx * ny];
        for t in &self.grid.tree.root_tiles {
            fill(
                &mut slab,
                &bounds,
                &Region::cube(t.origin, ROOT_CHILD),
                t.value,
            );
        }
        for node in &self.grid.tree.nodes {
            let Some(hit) = bounds.intersect(&node.region()) else {
                continue;
            };
            // Only the entries whose cells meet the slab.
            let local = |a: usize| {
                let lo = ((hit.lo[a] - node.origin[a]) / node.child_size) as usize;
                let hi = ((hit.hi[a] - 1 - node.origin[a]) / node.child_size) as usize;
                lo..=hi
            };
            for x in local(0) {
                for y in local(1) {
                    for z in local(2) {
                        let n = node.entry([x, y, z]);
                        if !node.child_mask.is_on(n) {
                            let cell = Region::cube(node.entry_origin(n), node.child_size);
                            fill(&mut slab, &bounds, &cell, node.values[n]);
                        }
                    }
                }
            }
        }
        for i in 0..self.grid.tree.leaves.len() {
            let origin = self.grid.tree.leaves[i].origin;
            let Some(hit) = bounds.intersect(&Region::cube(origin, 8)) else {
                continue;
            };
            let values = self.leaf(i)?;
            for z in hit.lo[2]..hit.hi[2] {
                for y in hit.lo[1]..hit.hi[1] {
                    let row = ((z - z0) as usize * ny + (y - bounds.lo[1]) as usize) * nx;
                    for x in hit.lo[0]..hit.hi[0] {
                        let n = ((x - origin[0]) << 6 | (y - origin[1]) << 3 | (z - origin[2]))
                            as usize;
                        slab[row + (x - bounds.lo[0]) as usize] = values[n];
                    }
                }
            }
        }
        // Leaves wholly before the next slab are done.
        let leaves = &self.grid.tree.leaves;
        self.leaves.retain(|&i, _| leaves[i].origin[2] + 8 > z1);
        self.next_z = z1;
        if self.values == Values::ForRendering && self.grid.summary.class == Class::LevelSet {
            for v in &mut slab {
                *v = (-*v).max(0.0);
            }
        }
        Ok(Samples::F32(slab))
    }
}
