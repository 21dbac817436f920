//! The Menger sponge, the fractal of the GigaVoxels paper: exact at any depth, in integer arithmetic.
//!
//! The sponge fills the unit cube of a 27-tree (N = 3) whose bricks are `M = 3^k` voxels wide, so every
//! level's voxel grid is `3^(k+l)` per axis and each base-3 digit of a voxel index is one iteration of the
//! construction. A voxel is *removed* when, at some digit position, two or more of its three coordinates
//! have the digit 1 (the centre cross of that iteration). The decision is made on integers only: each
//! index becomes a mask of its digit positions equal to 1, and a voxel is removed iff two of its three
//! masks intersect.
//!
//! Values are exact box-filtered densities: a level-`l` voxel that survives its own `k + l` iterations
//! keeps 20 of 27 sub-cells at each of the `D−1−l` iterations below it, so its density is
//! `(20/27)^(D−1−l)`; a removed voxel is 0. Each level is therefore exactly the box filter of the next
//! (up to quantization), and the finest level is solid (1) or empty (0).
//!
//! Classification: a node is `Empty` iff its own cube is a removed cell, decided from the `l` digits of
//! its coordinates. Emptiness is decided on the node's *interior*: an empty node's border may touch solid
//! neighbours, a rim half a voxel wide that the renderer treats as empty — invisible at the voxel size
//! chosen for the pixel — so the sponge's conformance runs with `constant_border_exact: false`. Every
//! other node holds both removed voxels (its centre) and surviving ones (its corner), so it is
//! `Data { min: 0, max: (20/27)^(D−1−l) }`, bounds that are exact. Beyond the unit cube the border
//! clamps to the edge like every producer's.

use thiserror::Error;

use crate::brick::{BrickLayout, Voxel, quantize};
use crate::producer::grid::{BrickAxes, clamp_to_edge, fill_rows};
use crate::producer::{NodeClass, ProduceError, Producer, check_request};
use crate::tree::{NodeKey, TreeError, TreeShape};
use crate::volume::VolumeInfo;

#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum MengerError {
    #[error("the Menger sponge needs a brick size that is a power of 3 (9, 27 or 81), got {0}")]
    BadBrickSize(u32),
    #[error("no 27-tree of depth {depth} with bricks of {brick_size}: {source}")]
    Tree {
        brick_size: u32,
        depth: u32,
        #[source]
        source: TreeError,
    },
}

/// The Menger sponge producer. See the module docs.
#[derive(Debug, Clone)]
pub struct MengerSponge {
    info: VolumeInfo,
    /// `k` with `M = 3^k`: the iterations one brick resolves.
    brick_digits: u32,
    /// Density of a surviving voxel per level, `(20/27)^(D−1−l)`.
    densities: Vec<f64>,
}

impl MengerSponge {
    /// A sponge of `depth` levels with bricks of `brick_size = 3^k` voxels (k ≥ 2, as M ≥ 4): virtual
    /// resolution `3^(k+depth−1)`, that many iterations of the construction.
    pub fn new(brick_size: u32, depth: u32) -> Result<Self, MengerError> {
        let brick_digits = exact_log3(brick_size).ok_or(MengerError::BadBrickSize(brick_size))?;
        let tree = TreeShape::new(3, brick_size, depth).map_err(|source| MengerError::Tree {
            brick_size,
            depth,
            source,
        })?;
        let densities = (0..depth)
            .map(|l| (20.0f64 / 27.0).powi((depth - 1 - l) as i32))
            .collect();
        let info = VolumeInfo::unit_cube(format!("menger sponge {brick_size}/{depth}"), tree);
        Ok(Self {
            info,
            brick_digits,
            densities,
        })
    }

    /// Exact density of voxel `p` of `level` (clamped to the level's grid): `(20/27)^(D−1−l)` where the
    /// voxel survives its `k + l` iterations, 0 where it is removed.
    ///
    /// # Panics
    /// If `level ≥ depth`, like an out-of-bounds slice index.
    pub fn density(&self, level: u32, p: [u64; 3]) -> f64 {
        let res = self.info.tree.level_resolution(level);
        let digits = self.brick_digits + level;
        let masks = p.map(|c| ones_mask(clamp_to_edge(c as i64, res), digits));
        if removed(masks[0], masks[1], masks[2]) {
            0.0
        } else {
            self.densities[level as usize]
        }
    }
}

/// `k` with `3^k = m`, for powers of 3 only.
fn exact_log3(m: u32) -> Option<u32> {
    let k = m.checked_ilog(3)?;
    (3u32.pow(k) == m).then_some(k)
}

/// Bit `i` set iff base-3 digit `i` (least significant first) of `index` is 1, over `digits` digits.
#[inline]
fn ones_mask(mut index: u64, digits: u32) -> u32 {
    let mut mask = 0;
    for i in 0..digits {
        if index % 3 == 1 {
            mask |= 1 << i;
        }
        index /= 3;
    }
    mask
}

/// A cell is removed iff some digit position has the digit 1 on two or more axes.
#[inline]
fn removed(mx: u32, my: u32, mz: u32) -> bool {
    (mx & my) | (my & mz) | (mx & mz) != 0
}

impl Producer for MengerSponge {
    fn info(&self) -> &VolumeInfo {
        &self.info
    }

    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        check_request(&self.info, key, None)?;
        let [mx, my, mz] = key.coords().map(|c| ones_mask(c as u64, key.level));
        if removed(mx, my, mz) {
            return Ok(NodeClass::EMPTY);
        }
        // Every kept cell holds solid finest voxels: the subtree's range is [0, 1] (the node's own brick
        // only reaches the box-filtered density, but rays must not skip what lies below it).
        let terminal = key.level == self.info.tree.finest_level();
        Ok(NodeClass::data(0.0, 1.0, terminal))
    }

    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        check_request(&self.info, key, Some(brick.len()))?;
        let tree = &self.info.tree;
        let res = tree.level_resolution(key.level);
        let digits = self.brick_digits + key.level;
        let axes = BrickAxes::new(key, tree.brick_size, [res; 3]);
        let masks: [Vec<u32>; 3] =
            std::array::from_fn(|a| axes.axis(a).iter().map(|&g| ones_mask(g, digits)).collect());
        let solid = quantize(self.densities[key.level as usize] as f32);
        let edge = BrickLayout::new(tree.brick_size).edge();
        fill_rows(brick, edge, |y, z, row| {
            let (my, mz) = (masks[1][y], masks[2][z]);
            if my & mz != 0 {
                row.fill(0);
                return;
            }
            let either = my | mz;
            for (out, &mx) in row.iter_mut().zip(&masks[0]) {
                *out = if mx & either != 0 { 0 } else { solid };
            }
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brick::dequantize;
    use crate::producer::Content;
    use crate::producer::conformance::{self, ConformanceOptions};

    /// The textbook test, written independently of the masks: digit by digit, count the ones.
    fn solid_by_digits(mut p: [u64; 3], digits: u32) -> bool {
        for _ in 0..digits {
            if p.iter().filter(|&&c| c % 3 == 1).count() >= 2 {
                return false;
            }
            p = p.map(|c| c / 3);
        }
        true
    }

    #[test]
    fn passes_conformance() {
        for (m, depth) in [(9, 3), (27, 2)] {
            let sponge = MengerSponge::new(m, depth).expect("valid sponge");
            let options = ConformanceOptions {
                constant_border_exact: false,
                descents: 8,
                ..ConformanceOptions::default()
            };
            let report = conformance::check(&sponge, &options);
            assert!(
                report.data_nodes >= 20 && report.constant_nodes >= 7,
                "{report:?}"
            );
            assert!(report.mip_nodes > 0, "{report:?}");
        }
    }

    #[test]
    fn voxels_are_the_analytic_densities() {
        let sponge = MengerSponge::new(9, 3).expect("valid sponge");
        let layout = BrickLayout::new(9);
        let e = layout.edge();
        let mut brick = vec![0; layout.voxels()];
        for key in [
            NodeKey::ROOT,
            NodeKey::new(1, 0, 2, 1),
            NodeKey::new(1, 1, 1, 1),
            NodeKey::new(2, 8, 0, 3),
            NodeKey::new(2, 4, 4, 0),
        ] {
            let res = 9 * 3u64.pow(key.level);
            let want_solid = quantize((20.0f64 / 27.0).powi(2 - key.level as i32) as f32);
            sponge.produce_brick(key, &mut brick).expect("in tree");
            for (i, &v) in brick.iter().enumerate() {
                let b = [i % e, (i / e) % e, i / (e * e)];
                let g = [0, 1, 2].map(|a| {
                    let c = key.coords()[a] as i64 * 9 + b[a] as i64 - 1;
                    c.clamp(0, res as i64 - 1) as u64
                });
                let solid = solid_by_digits(g, 2 + key.level);
                assert_eq!(v, if solid { want_solid } else { 0 }, "{key} voxel {b:?}");
                assert_eq!(
                    sponge.density(key.level, g),
                    if solid {
                        (20.0f64 / 27.0).powi(2 - key.level as i32)
                    } else {
                        0.0
                    }
                );
            }
        }
        // The root's mean density is that of the whole sponge after all 4 iterations: (20/27)^4.
        sponge
            .produce_brick(NodeKey::ROOT, &mut brick)
            .expect("root");
        let mut sum = 0.0;
        for z in 1..=9 {
            for y in 1..=9 {
                for x in 1..=9 {
                    sum += dequantize(brick[layout.index(x, y, z)]) as f64;
                }
            }
        }
        assert!((sum / 729.0 - (20.0f64 / 27.0).powi(4)).abs() < 1e-5);
    }

    #[test]
    fn removed_cells_are_empty_and_the_rest_count_20_per_level() {
        let sponge = MengerSponge::new(9, 4).expect("valid sponge");
        for key in [
            NodeKey::new(1, 1, 1, 1),
            NodeKey::new(1, 1, 1, 0),
            NodeKey::new(1, 1, 0, 1),
            NodeKey::new(1, 0, 1, 1),
            NodeKey::new(1, 2, 1, 1),
            NodeKey::new(2, 4, 1, 1), // the centre of the surviving level-1 cell (1,0,0)
            NodeKey::new(3, 13, 13, 5),
        ] {
            assert_eq!(
                sponge.classify(key).expect("in tree"),
                NodeClass::EMPTY,
                "{key}"
            );
        }
        for key in [
            NodeKey::ROOT,
            NodeKey::new(1, 0, 0, 0),
            NodeKey::new(1, 1, 0, 0),
        ] {
            let class = sponge.classify(key).expect("in tree");
            assert!(
                matches!(class.content, Content::Data { min: 0.0, .. }),
                "{key}"
            );
            assert!(!class.terminal);
        }
        assert!(
            sponge
                .classify(NodeKey::new(3, 0, 0, 0))
                .expect("in tree")
                .terminal
        );
        for level in 0..4u32 {
            let per_axis = 3u32.pow(level);
            let mut non_empty = 0;
            for z in 0..per_axis {
                for y in 0..per_axis {
                    for x in 0..per_axis {
                        let class = sponge.classify(NodeKey::new(level, x, y, z));
                        if class.expect("in tree") != NodeClass::EMPTY {
                            non_empty += 1;
                        }
                    }
                }
            }
            assert_eq!(non_empty, 20u32.pow(level), "level {level}");
        }
    }

    #[test]
    fn only_powers_of_three_make_bricks() {
        for m in [9, 27, 81] {
            assert!(MengerSponge::new(m, 2).is_ok(), "{m}");
        }
        for m in [3, 8, 10, 16, 18, 64, 243] {
            assert!(MengerSponge::new(m, 2).is_err(), "{m}");
        }
        assert_eq!(
            MengerSponge::new(16, 2).expect_err("not a power of 3"),
            MengerError::BadBrickSize(16)
        );
        assert!(matches!(
            MengerSponge::new(9, 30),
            Err(MengerError::Tree { depth: 30, .. })
        ));
    }
}
