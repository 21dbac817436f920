//! The voxels of one level of a producer's tree inside a box, as a plain array: what a viewer that
//! shows levels as images (napari's multiscale layers, a slice view) reads from any volume gigavox
//! opens — stores, OpenVDB grids, procedural scenes — through the same producers the rays use.
//!
//! Each node of the level that overlaps the box gives its brick's interior (border excluded). A node
//! under a constant ancestor is that constant (the ancestor stands for its subtree, by the producer
//! contract); a node under a terminal data ancestor (one the producer does not refine) repeats the
//! ancestor's voxel that covers it, the nearest-neighbour upsampling of the finest data there is.

use rayon::prelude::*;

use super::grid::level_dims;
use super::{Content, ProduceError, Producer};
use crate::brick::{BrickLayout, Voxel};
use crate::tree::NodeKey;

/// A box of a level's voxel grid: `lo..hi` per axis, (x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    pub lo: [u64; 3],
    pub hi: [u64; 3],
}

impl Region {
    pub fn dims(&self) -> [usize; 3] {
        [0, 1, 2].map(|a| self.hi[a].saturating_sub(self.lo[a]) as usize)
    }

    pub fn voxels(&self) -> usize {
        self.dims().iter().product()
    }
}

/// Where one node's voxels come from.
enum Source {
    Constant(Voxel),
    /// The brick (border included) of `key`, which is the node itself or its terminal ancestor.
    Brick {
        key: NodeKey,
        voxels: Vec<Voxel>,
    },
}

/// The stored voxels (normalised, [`crate::brick::dequantize`] gives the value) of tree level `level`
/// inside `region`, clamped to the level's real dims; x fastest, then y, then z. Errors are the
/// producer's, or `OutOfTree` for a level the tree does not have.
pub fn read_region(
    producer: &dyn Producer,
    level: u32,
    region: Region,
) -> Result<(Region, Vec<Voxel>), ProduceError> {
    let info = producer.info();
    let tree = info.tree;
    if level >= tree.depth {
        return Err(ProduceError::OutOfTree {
            key: NodeKey::new(level, 0, 0, 0),
            reason: format!("tree has {} levels", tree.depth),
        });
    }
    let dims = level_dims(info, level);
    let region = Region {
        lo: [0, 1, 2].map(|a| region.lo[a].min(dims[a])),
        hi: [0, 1, 2].map(|a| region.hi[a].clamp(region.lo[a].min(dims[a]), dims[a])),
    };
    let mut out = vec![0 as Voxel; region.voxels()];
    if out.is_empty() {
        return Ok((region, out));
    }
    let m = tree.brick_size as u64;
    let first = region.lo.map(|v| v / m);
    let last = region.hi.map(|v| (v - 1) / m);
    let mut keys = Vec::new();
    for z in first[2]..=last[2] {
        for y in first[1]..=last[1] {
            for x in first[0]..=last[0] {
                keys.push(NodeKey::new(level, x as u32, y as u32, z as u32));
            }
        }
    }
    let sources: Vec<(NodeKey, Source)> = keys
        .into_par_iter()
        .map(|key| source_of(producer, key).map(|s| (key, s)))
        .collect::<Result<_, _>>()?;
    let layout = BrickLayout::new(tree.brick_size);
    let [rx, ry, _] = region.dims();
    for (key, source) in &sources {
        let node_lo = key.coords().map(|c| c as u64 * m);
        let lo = [0, 1, 2].map(|a| node_lo[a].max(region.lo[a]));
        let hi = [0, 1, 2].map(|a| (node_lo[a] + m).min(region.hi[a]));
        // In a brick of `from`'s level, voxel (x, y, z) of `level` is its voxel x / span − origin, +1
        // for the border.
        let voxel_at = |x: u64, y: u64, z: u64| match source {
            Source::Constant(v) => *v,
            Source::Brick { key: from, voxels } => {
                let span = (tree.n as u64).pow(level - from.level);
                let origin = from.coords().map(|c| c as u64 * m);
                let [bx, by, bz] =
                    [0, 1, 2].map(|a| ([x, y, z][a] / span - origin[a]) as usize + 1);
                voxels[layout.index(bx, by, bz)]
            }
        };
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                let row = ((z - region.lo[2]) as usize * ry + (y - region.lo[1]) as usize) * rx;
                for x in lo[0]..hi[0] {
                    out[row + (x - region.lo[0]) as usize] = voxel_at(x, y, z);
                }
            }
        }
    }
    Ok((region, out))
}

/// Walks from the root to `key`: the first constant ancestor's value, the first terminal data
/// ancestor's brick, or `key`'s own class and brick.
fn source_of(producer: &dyn Producer, key: NodeKey) -> Result<Source, ProduceError> {
    let tree = producer.info().tree;
    let mut path = vec![key];
    while let Some(parent) = path.last().and_then(|k| k.parent(tree.n)) {
        path.push(parent);
    }
    let layout = BrickLayout::new(tree.brick_size);
    for &node in path.iter().rev() {
        let class = producer.classify(node)?;
        match class.content {
            Content::Empty => return Ok(Source::Constant(0)),
            Content::Constant(v) => return Ok(Source::Constant(crate::brick::quantize(v))),
            Content::Data { .. } if class.terminal || node == key => {
                let mut voxels = vec![0 as Voxel; layout.voxels()];
                producer.produce_brick(node, &mut voxels)?;
                return Ok(Source::Brick { key: node, voxels });
            }
            Content::Data { .. } => {}
        }
    }
    Ok(Source::Constant(0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::producer::dense::{DenseData, DenseProducer, DenseVolume};

    /// A 37×21×13 ramp, every voxel distinct (a misplaced voxel shows), but zero where x < 24 (a node and its border), so
    /// nodes there are empty from coarse levels on and their descendants come from an ancestor.
    fn ramp() -> (DenseProducer, [usize; 3], Vec<u16>) {
        let dims = [37usize, 21, 13];
        let v: Vec<u16> = (0..dims.iter().product::<usize>())
            .map(|i| {
                if i % dims[0] < 24 {
                    0
                } else {
                    (i * 7 % 65521) as u16 + 1
                }
            })
            .collect();
        let d = dims.map(|d| d as u64);
        let volume = DenseVolume::new(DenseData::U16(v.clone()), d, [1.0; 3]).expect("volume");
        let p = DenseProducer::new(volume, 2, 8).expect("dense");
        (p, dims, v)
    }

    #[test]
    fn the_finest_level_reads_back_the_array_in_any_box() {
        let (p, dims, v) = ramp();
        let finest = p.info().tree.finest_level();
        let empty = NodeKey::new(finest - 1, 0, 0, 0);
        assert_eq!(
            p.classify(empty).expect("class").constant_value(),
            Some(0.0)
        );
        for (lo, hi) in [
            ([0, 0, 0], [37, 21, 13]),
            ([3, 5, 2], [30, 9, 12]),
            ([7, 7, 7], [8, 8, 8]),
            ([30, 0, 10], [99, 99, 99]),
        ] {
            let (region, got) = read_region(&p, finest, Region { lo, hi }).expect("read");
            let [rx, ry, rz] = region.dims();
            assert_eq!(region.hi, [0, 1, 2].map(|a| hi[a].min(dims[a] as u64)));
            for z in 0..rz {
                for y in 0..ry {
                    for x in 0..rx {
                        let [gx, gy, gz] = [0, 1, 2].map(|a| [x, y, z][a] + region.lo[a] as usize);
                        let want = v[(gz * dims[1] + gy) * dims[0] + gx];
                        let got = got[(z * ry + y) * rx + x];
                        // The dense producer stores u16 data as it is.
                        assert_eq!(got, want, "({gx},{gy},{gz}) in {lo:?}..{hi:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_coarse_level_is_the_box_filter_of_the_finer_one() {
        let (p, dims, v) = ramp();
        let finest = p.info().tree.finest_level();
        let coarse_dims = crate::mip::reduced_dims(dims, 2);
        let want = crate::mip::reduce(&v, dims, 2);
        let all = Region {
            lo: [0; 3],
            hi: [u64::MAX; 3],
        };
        let (region, got) = read_region(&p, finest - 1, all).expect("read");
        assert_eq!(region.dims(), coarse_dims);
        assert_eq!(got, want);
        assert!(read_region(&p, p.info().tree.depth, all).is_err());
    }
}
