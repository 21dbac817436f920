//! Instancing is exact: `--instance A×B×C` of a volume has, at every level, the bricks and the constant
//! nodes of the same volume tiled A×B×C and made dense (numpy's `np.tile`), the oracle here — not a
//! materialisation by the instancing producer's own rules. (Data nodes at the faces between copies may
//! have looser bounds than the dense volume's.)

use std::sync::Arc;

use gigavox::brick::BrickLayout;
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::producer::instance::InstanceProducer;
use gigavox::tree::NodeKey;

/// A 16³ i16 volume with negative and positive values, structure at every scale, and constant margins
/// (as a CT's outside-the-scanner value) on faces where copies meet, so face nodes are constant in the
/// tiled volume only if the neighbouring copy's layer is too.
fn cube(e: usize) -> Vec<i16> {
    let mut v = Vec::with_capacity(e * e * e);
    for z in 0..e {
        for y in 0..e {
            for x in 0..e {
                let f = ((x * 37 + y * 101 + z * 7) % 97) as f64 / 97.0;
                let g = (x as f64 * 0.7).sin() * (y as f64 * 0.3).cos();
                let margin = x < 6 || y < 5 || x >= e - 5 || z >= 10;
                v.push(if margin {
                    -2000
                } else {
                    (f * 3000.0 + g * 800.0 - 1200.0) as i16
                });
            }
        }
    }
    v
}

fn tile(v: &[i16], e: usize, grid: [usize; 3]) -> (Vec<i16>, [usize; 3]) {
    let dims = grid.map(|g| g * e);
    let mut out = Vec::with_capacity(dims.iter().product());
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                out.push(v[((z % e) * e + (y % e)) * e + (x % e)]);
            }
        }
    }
    (out, dims)
}

fn dense(v: Vec<i16>, dims: [usize; 3], m: u32) -> DenseProducer {
    let volume =
        DenseVolume::new(DenseData::I16(v), dims.map(|d| d as u64), [1.0; 3]).expect("volume");
    DenseProducer::new(volume, 2, m).expect("dense")
}

#[test]
fn every_brick_of_an_instanced_volume_is_the_tiled_volumes() {
    let (e, m) = (16usize, 4u32);
    let v = cube(e);
    for grid in [[2usize, 2, 2], [3, 1, 2]] {
        let (t, dims) = tile(&v, e, grid);
        let tiled = dense(t, dims, m);
        let source = Arc::new(dense(v.clone(), [e; 3], m));
        let inst = InstanceProducer::new(source, grid.map(|g| g as u32)).expect("instance");
        assert_eq!(inst.info().dims, tiled.info().dims.map(|d| d), "{grid:?}");
        assert_eq!(inst.info().tree, tiled.info().tree, "{grid:?}");
        let tree = tiled.info().tree;
        let layout = BrickLayout::new(m);
        let mut differ = Vec::new();
        let mut constants = 0;
        for level in 0..tree.depth {
            let per = tree.nodes_per_axis(level) as u32;
            for z in 0..per {
                for y in 0..per {
                    for x in 0..per {
                        let key = NodeKey::new(level, x, y, z);
                        let (a, b) = (
                            inst.classify(key).expect("c"),
                            tiled.classify(key).expect("c"),
                        );
                        let mut ba = vec![0; layout.voxels()];
                        let mut bb = vec![0; layout.voxels()];
                        inst.produce_brick(key, &mut ba).expect("brick");
                        tiled.produce_brick(key, &mut bb).expect("brick");
                        if ba != bb {
                            let worst = ba.iter().zip(&bb).map(|(p, q)| p.abs_diff(*q)).max();
                            differ
                                .push(format!("{key}: bricks differ by {worst:?} ({a:?} / {b:?})"));
                        } else if a.constant_value() != b.constant_value() {
                            differ.push(format!("{key}: classes {a:?} / {b:?}"));
                        }
                        constants += usize::from(b.constant_value().is_some());
                    }
                }
            }
        }
        assert!(
            constants > 10,
            "{grid:?}: only {constants} constant nodes: the test would be vacuous"
        );
        assert!(
            differ.is_empty(),
            "{grid:?}: {} nodes differ: {:#?}",
            differ.len(),
            &differ[..differ.len().min(12)]
        );
    }
}
