//! Normals that filter: the precomputed normal grids of bricks give the analytic normal of a ramp and of a
//! sphere at every level, agree between neighbouring bricks, and shade a smooth surface without terraces.

mod common;

use std::sync::Arc;

use common::{BIG, converge};
use gigavox::brick::{BrickLayout, normals, sample_normal};
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseProducer, DenseVolume};
use gigavox::producer::sdf::{SdfProducer, SdfShape};
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, Shading, View};
use gigavox::tree::NodeKey;
use glam::Vec3;

/// Every data node of `level`, with its brick and normals as the producer makes them.
fn bricks_of(p: &dyn Producer, level: u32) -> Vec<(NodeKey, Vec<u16>, Vec<[i8; 4]>)> {
    let tree = p.info().tree;
    let layout = BrickLayout::new(tree.brick_size);
    let per_axis = tree.nodes_per_axis(level) as u32;
    let mut out = Vec::new();
    for z in 0..per_axis {
        for y in 0..per_axis {
            for x in 0..per_axis {
                let key = NodeKey::new(level, x, y, z);
                if p.classify(key).unwrap().constant_value().is_some() {
                    continue;
                }
                let mut brick = vec![0u16; layout.voxels()];
                p.produce_brick(key, &mut brick).unwrap();
                let mut n = Vec::new();
                p.produce_normals(key, &brick, &mut n).unwrap();
                out.push((key, brick, n));
            }
        }
    }
    out
}

fn unit(n: [i8; 4]) -> Vec3 {
    Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32).normalize_or_zero()
}

#[test]
fn a_linear_ramp_has_its_analytic_normal_at_every_level() {
    // Non-cubic, not a multiple of the brick: edges of the volume replicate voxels, so only corners whose
    // 8 voxels are all inside the level's real dims see the pure ramp.
    let dims = [40u64, 33, 27];
    let gradient = Vec3::new(0.01, 0.02, -0.005);
    let volume = DenseVolume::from_fn(dims, [1.0, 0.5, 2.0], |x, y, z| {
        gradient.dot(Vec3::new(x as f32, y as f32, z as f32))
    })
    .unwrap();
    for n in [2u32, 3] {
        let p = DenseProducer::new(volume.clone(), n, 8).unwrap();
        let tree = p.info().tree;
        let m = tree.brick_size as u64;
        let expected = gradient.normalize();
        let mut checked = 0;
        for level in 0..tree.depth {
            let span = tree.voxel_span(level);
            for (key, _, normals) in bricks_of(&p, level) {
                let first = key.coords().map(|c| c as u64 * m);
                for k in 0..=m {
                    for j in 0..=m {
                        for i in 0..=m {
                            // Corner (i, j, k) lies between level voxels first+i−1 and first+i; both
                            // must lie wholly inside the data (beyond it the edge voxel repeats).
                            let c = [first[0] + i, first[1] + j, first[2] + k];
                            if c.contains(&0) || (0..3).any(|a| (c[a] + 1) * span > dims[a]) {
                                continue;
                            }
                            let e = BrickLayout::new(tree.brick_size);
                            let got = unit(normals[e.index(i as usize, j as usize, k as usize)]);
                            assert!(
                                got.dot(expected) > 0.9995,
                                "N={n} level {level} {key} corner {i},{j},{k}: {got} vs {expected}"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked > 1000, "N={n}: only {checked} corners checked");
    }
}

#[test]
fn a_sphere_has_the_radial_normal_at_every_level() {
    // The SDF producer gives its exact normals; this checks that they sit on the corner grid the casters
    // interpolate (corner i of a brick at brick coordinate i + 1), at every level, for N = 2 and 3.
    let shape = SdfShape::sphere_shell([0.5; 3], 0.36, 0.05).unwrap();
    for (n, m, depth) in [(2u32, 8u32, 6u32), (3, 9, 4)] {
        let p = SdfProducer::new(shape, n, m, depth).unwrap();
        let tree = p.info().tree;
        let layout = BrickLayout::new(tree.brick_size);
        let e = layout.edge();
        for level in 0..tree.depth {
            let res = tree.level_resolution(level) as f32;
            let mut worst = 1.0f32;
            let mut checked = 0;
            for (key, _, normals) in bricks_of(&p, level) {
                let first = key.coords().map(|c| (c * tree.brick_size) as f32);
                for k in 0..e - 1 {
                    for j in 0..e - 1 {
                        for i in 0..e - 1 {
                            let corner = Vec3::new(
                                first[0] + i as f32,
                                first[1] + j as f32,
                                first[2] + k as f32,
                            ) / res;
                            let offset = corner - Vec3::splat(0.5);
                            if offset.length() < 1e-3 {
                                continue; // the centre: no direction
                            }
                            let got = unit(normals[layout.index(i, j, k)]);
                            worst = worst.min(got.dot(offset.normalize()));
                            checked += 1;
                        }
                    }
                }
            }
            assert!(checked > 50, "N={n} level {level}: only {checked} corners");
            // Quantisation to snorm8 is worth 0.5° at most.
            assert!(
                worst > 0.6f32.to_radians().cos(),
                "N={n} level {level}: worst {}°",
                worst.acos().to_degrees()
            );
        }
    }
}

#[test]
fn neighbouring_bricks_have_the_same_normals_on_their_shared_face() {
    let volume = DenseVolume::from_fn([30, 30, 30], [1.0; 3], |x, y, z| {
        ((x * 7 + y * 13 + z * 29) % 17) as f32
    })
    .unwrap();
    let p = DenseProducer::new(volume, 2, 8).unwrap();
    let layout = BrickLayout::new(8);
    let e = layout.edge();
    let brick_of = |key: NodeKey| {
        let mut b = vec![0u16; layout.voxels()];
        p.produce_brick(key, &mut b).unwrap();
        let mut n = Vec::new();
        normals(&b, layout, &mut n);
        n
    };
    let level = p.info().tree.finest_level();
    let a = brick_of(NodeKey::new(level, 1, 1, 1));
    let b = brick_of(NodeKey::new(level, 2, 1, 1));
    // The face x = M+1 of `a` is x = 1 of `b`: sampled normals agree everywhere on it.
    for s in 0..=20 {
        for r in 0..=20 {
            let (y, z) = (1.0 + 8.0 * s as f32 / 20.0, 1.0 + 8.0 * r as f32 / 20.0);
            let na = sample_normal(&a, e, [9.0, y, z]);
            let nb = sample_normal(&b, e, [1.0, y, z]);
            assert_eq!(na, nb, "at y={y} z={z}");
        }
    }
}

/// Luminance along the middle row of a close Phong view of the sphere's shell.
fn sphere_row(size: u32) -> Vec<f32> {
    let shape = SdfShape::sphere_shell([0.5; 3], 0.38, 0.04).unwrap();
    let p: Arc<dyn Producer> = Arc::new(SdfProducer::new(shape, 2, 16, 7).unwrap());
    let tf = TransferFunction::preset("bone", 1.0).unwrap();
    let view = View {
        camera: Camera {
            eye: Vec3::new(0.5, -0.3, 0.9),
            target: Vec3::splat(0.5),
            up: Vec3::Y,
            projection: Projection::Perspective {
                fov_y_degrees: 20.0,
            },
        },
        width: size,
        height: size,
        tf: Arc::new(TfTables::new(&tf)),
        window: Window::IDENTITY,
        settings: RenderSettings {
            shading: Shading::Phong,
            ..Default::default()
        },
    };
    let image = converge(p, &view, BIG).image;
    let row = size as usize / 2;
    (0..size as usize)
        .map(|x| {
            let c = image.rgba[row * size as usize + x];
            0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
        })
        .collect()
}

#[test]
fn shading_is_smooth_across_voxel_boundaries_of_a_sphere() {
    // The row crosses the shell's surface over many voxel boundaries of the finest level. Smooth normals
    // give a luminance whose second differences stay small; per-sample central differences of trilinear
    // fetches (normals discontinuous at every voxel face) show terraces: spikes in the second difference.
    let row = sphere_row(160);
    let second: Vec<f32> = row
        .windows(3)
        .map(|w| (w[0] - 2.0 * w[1] + w[2]).abs())
        .collect();
    let covered = row.iter().filter(|&&l| l > 0.05).count();
    assert!(covered > 100, "the row should cross the shell: {covered}");
    let worst = second.iter().cloned().fold(0.0f32, f32::max);
    let mean = second.iter().sum::<f32>() / second.len() as f32;
    eprintln!("second differences: worst {worst:.4}, mean {mean:.5}");
    assert!(
        worst < SMOOTH_WORST && mean < SMOOTH_MEAN,
        "worst {worst}, mean {mean}"
    );
}

/// Bounds on the second differences of the row (luminance in [0,1]); see the test.
const SMOOTH_WORST: f32 = 0.05;
const SMOOTH_MEAN: f32 = 0.005;
