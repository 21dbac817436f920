//! Instancing is exact: `--instance A×B×C` of a volume has, at every level, the bricks and the node
//! classes of the same volume tiled A×B×C and made dense (numpy's `np.tile`), the oracle here — not a
//! materialisation by the instancing producer's own rules — the same classes, bounds included, and so
//! the same image.

mod common;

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

/// `v` (an `e`³ cube) tiled `grid` with period `r`: copy `(a, b, c)` starts at `(a·r, b·r, c·r)` and is
/// followed by empty padding up to the next copy (none after the last): `np.tile` when `r == e`, else the
/// instancing producer's padded layout written out. Padding is normalised 0, no material: `i16::MIN`.
fn tile(v: &[i16], e: usize, r: usize, grid: [usize; 3]) -> (Vec<i16>, [usize; 3]) {
    let dims = grid.map(|g| (g - 1) * r + e);
    let mut out = Vec::with_capacity(dims.iter().product());
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let [lx, ly, lz] = [x % r, y % r, z % r];
                let inside = lx < e && ly < e && lz < e;
                out.push(if inside {
                    v[(lz * e + ly) * e + lx]
                } else {
                    i16::MIN
                });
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
    let (r, m) = (16usize, 4u32);
    // Sources that fill their tree cube, as the bunny cube does: copies abut, as in np.tile.
    // (Copies of a smaller source are padded to the cube, and each copy keeps its own pyramid, so
    // where a coarse voxel would straddle a copy's data and its padding the two layouts differ.)
    for (e, grid) in [(16usize, [2usize, 2, 2]), (16, [3, 1, 2])] {
        let v = cube(e);
        let (t, dims) = tile(&v, e, r, grid);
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
                        } else if a != b {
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

/// The same bricks and classes make the same image: renders of the instanced volume and of the tiled one
/// are byte-identical at every level of detail — also where transparent nodes are skipped whole, whose
/// bounds decide it (a transfer function transparent below the margin's value and above the data).
#[test]
fn an_instanced_volume_renders_like_the_tiled_one() {
    use gigavox::render::Shading;
    use gigavox::render::transfer::{ControlPoint, TransferFunction};
    use gigavox::session::Convergence;

    let (e, m) = (16usize, 4u32);
    let v = cube(e);
    let grid = [2usize, 2, 2];
    let (t, dims) = tile(&v, e, e, grid);
    let tiled: Arc<dyn Producer> = Arc::new(dense(t, dims, m));
    let inst: Arc<dyn Producer> = Arc::new(
        InstanceProducer::new(Arc::new(dense(v, [e; 3], m)), [2, 2, 2]).expect("instance"),
    );
    // Visible only between the data's values -1000 and 1600 (i16, normalised over its natural range):
    // the -2000 margins and whatever lies outside are transparent, so whole nodes are skipped.
    let x = |v: f32| (v + 32768.0) / 65535.0;
    let point = |value: f32, rgb: [f32; 3], extinction: f32| ControlPoint {
        value,
        rgb,
        extinction,
    };
    let tf = TransferFunction::new(vec![
        point(0.0, [0.0; 3], 0.0),
        point(x(-1000.0), [0.0; 3], 0.0),
        point(x(0.0), [1.0, 0.6, 0.3], 0.4),
        point(x(1500.0), [0.9, 0.9, 1.0], 0.8),
        point(x(1600.0), [0.0; 3], 0.0),
        point(1.0, [0.0; 3], 0.0),
    ])
    .expect("tf");
    for (lod_bias, shading) in [
        (1.0, Shading::Phong),
        (1.7, Shading::None),
        (2.5, Shading::Phong),
    ] {
        let view = common::view_of(&*tiled, 48, 40, &tf, common::settings(lod_bias, shading));
        let a = common::converge(tiled.clone(), &view, common::BIG);
        let b = common::converge(inst.clone(), &view, common::BIG);
        assert!(a.convergence == Convergence::Converged && b.convergence == Convergence::Converged);
        let lit = a.image.to_rgba8().chunks(4).filter(|p| p[3] > 32).count();
        assert!(lit > 100, "{lit} pixels lit: an empty image proves nothing");
        assert_eq!(
            a.image.to_rgba8(),
            b.image.to_rgba8(),
            "lod bias {lod_bias}, {shading:?}"
        );
    }
}
