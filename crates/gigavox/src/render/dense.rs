//! The brute-force dense ray marcher: no tree, no bricks, no level of detail — every ray samples the
//! full-resolution grid with trilinear filtering every `step_voxels` voxels from where it enters the volume.
//!
//! It is the oracle the tree renderer is tested against (with the level of detail forced to the finest
//! level both take the same samples at the same positions) and the dense baseline of the benchmarks. It
//! shares only the conventions — camera, transfer function tables, compositing — and none of the
//! traversal or brick code.
//!
//! Lit by a light ([`Shading::Scatter`]) it traces every sample's shadow as a hard shadow ray at full
//! resolution: midpoint samples of the grid at the same step towards the light, the last step cut at
//! the volume's edge ([`super::light`]). A shadow cone of angle 0 at the finest level must match it.

use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::camera::{Ray, intersect_box};
use super::light::{LightConstants, SHADOW_CUTOFF};
use super::shading::phong;
use super::{Image, RenderStats, Shading, View};
use crate::brick::encode_normal;

/// A full-resolution grid of normalised values, x fastest, voxel `(i,j,k)` centred at `(i+½)·spacing`.
pub trait VoxelGrid: Sync {
    fn dims(&self) -> [u64; 3];
    fn spacing(&self) -> [f64; 3];
    /// Normalised value of voxel `(x, y, z)`, each inside `dims`.
    fn voxel(&self, x: u64, y: u64, z: u64) -> f32;
    /// The normal at voxel corner `c` (each coordinate in `0..=dims`, corner `c` between voxels `c−1`
    /// and `c`), where the grid knows it (a producer's own normals, [`crate::producer::Producer::
    /// produce_normals`]). `None`: derived from the voxels, as [`crate::brick::normals`] defines it.
    fn corner_normal(&self, c: [u64; 3]) -> Option<crate::brick::Normal> {
        let _ = c;
        None
    }
}

/// Renders `view` by brute force over `grid`.
pub fn render_dense(grid: &dyn VoxelGrid, view: &View) -> (Image, RenderStats) {
    let start = std::time::Instant::now();
    let rays = view
        .camera
        .rays(view.width, view.height)
        .expect("View cameras are validated when built");
    let dims = grid.dims();
    let spacing = grid.spacing();
    let spacing_v = Vec3::new(spacing[0] as f32, spacing[1] as f32, spacing[2] as f32);
    let world_hi = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) * spacing_v;
    let step = view.settings.step_voxels * spacing_v.max_element();
    let max_index = [dims[0] as i64 - 1, dims[1] as i64 - 1, dims[2] as i64 - 1];
    let gradient_scale = spacing_v.recip() * spacing_v.max_element();
    let s = &view.settings;

    // Trilinear interpolation in voxel-index space with clamp-to-edge.
    let sample = |q: Vec3| -> f32 {
        let u = [q.x - 0.5, q.y - 0.5, q.z - 0.5];
        let mut i0 = [0i64; 3];
        let mut i1 = [0i64; 3];
        let mut f = [0f32; 3];
        for a in 0..3 {
            let fl = u[a].floor();
            f[a] = u[a] - fl;
            i0[a] = (fl as i64).clamp(0, max_index[a]);
            i1[a] = (fl as i64 + 1).clamp(0, max_index[a]);
        }
        let v = |x: i64, y: i64, z: i64| grid.voxel(x as u64, y as u64, z as u64);
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let c00 = lerp(v(i0[0], i0[1], i0[2]), v(i1[0], i0[1], i0[2]), f[0]);
        let c10 = lerp(v(i0[0], i1[1], i0[2]), v(i1[0], i1[1], i0[2]), f[0]);
        let c01 = lerp(v(i0[0], i0[1], i1[2]), v(i1[0], i0[1], i1[2]), f[0]);
        let c11 = lerp(v(i0[0], i1[1], i1[2]), v(i1[0], i1[1], i1[2]), f[0]);
        lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2])
    };

    // The normal field the casters shade with (crate::brick::normals), computed here independently on the
    // whole grid: a normal at every voxel corner (integer index-space position), the gradient of the
    // trilinear field of the 8 voxels around it (clamp-to-edge), interpolated trilinearly between corners.
    let corner_normal = |c: [i64; 3]| -> Vec3 {
        if let Some(n) = grid.corner_normal(c.map(|x| x as u64)) {
            return Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32) / 127.0;
        }
        let v = |dx: i64, dy: i64, dz: i64| {
            let at = |i: i64, a: usize| (i).clamp(0, max_index[a]) as u64;
            grid.voxel(
                at(c[0] - 1 + dx, 0),
                at(c[1] - 1 + dy, 1),
                at(c[2] - 1 + dz, 2),
            )
        };
        let mut g = [0.0f32; 3];
        for dz in 0..2 {
            for dy in 0..2 {
                g[0] += v(1, dy, dz) - v(0, dy, dz);
            }
            for dx in 0..2 {
                g[1] += v(dx, 1, dz) - v(dx, 0, dz);
            }
        }
        for dy in 0..2 {
            for dx in 0..2 {
                g[2] += v(dx, dy, 1) - v(dx, dy, 0);
            }
        }
        let n = encode_normal(g.map(|d| d * 0.25));
        Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32) / 127.0
    };
    let normal = |q: Vec3| -> Vec3 {
        let mut c0 = [0i64; 3];
        let mut f = [0f32; 3];
        for a in 0..3 {
            let u = q[a].clamp(0.0, (max_index[a] + 1) as f32);
            let fl = u.floor().min(max_index[a] as f32);
            c0[a] = fl as i64;
            f[a] = u - fl;
        }
        let n = |dx: i64, dy: i64, dz: i64| corner_normal([c0[0] + dx, c0[1] + dy, c0[2] + dz]);
        let lerp = |a: Vec3, b: Vec3, t: f32| a + (b - a) * t;
        let c00 = lerp(n(0, 0, 0), n(1, 0, 0), f[0]);
        let c10 = lerp(n(0, 1, 0), n(1, 1, 0), f[0]);
        let c01 = lerp(n(0, 0, 1), n(1, 0, 1), f[0]);
        let c11 = lerp(n(0, 1, 1), n(1, 1, 1), f[0]);
        lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2])
    };

    let light = LightConstants::new(&s.lighting);
    // The light's transmittance at world point `p`: the optical depth to the volume's edge.
    let light_transmittance = |p: Vec3| -> f32 {
        if !light.shadows {
            return 1.0;
        }
        let towards = Ray {
            origin: p,
            direction: light.direction,
        };
        let Some((_, s_far)) = intersect_box(&towards, Vec3::ZERO, world_hi) else {
            return 1.0;
        };
        let (mut at, mut tau) = (0.0f32, 0.0f32);
        while at < s_far && tau < -SHADOW_CUTOFF.ln() {
            let h = step.min(s_far - at);
            let mid = p + light.direction * (at + 0.5 * h);
            tau += view
                .tf
                .point_at(view.window.apply(sample(mid / spacing_v)))
                .w
                * h;
            at += h;
        }
        (-tau).exp()
    };
    let width = view.width as usize;
    let results: Vec<([f32; 4], f32, u64)> = (0..width * view.height as usize)
        .into_par_iter()
        .map(|i| {
            // The lens point too (the finest level everywhere: no circle of confusion to widen).
            let ray = rays.ray_through_lens(
                (i % width) as u32,
                (i / width) as u32,
                s.subpixel,
                s.lens,
                s.focus_distance(&rays),
            );
            let bg = s.background;
            let Some((t_near, t_far)) = intersect_box(&ray, Vec3::ZERO, world_hi) else {
                return (bg, f32::INFINITY, 0);
            };
            let mut colour = Vec3::ZERO;
            let mut transmittance = 1.0f32;
            let mut depth = f32::INFINITY;
            let mut prev: Option<(f32, f32, Vec4)> = None;
            let mut samples = 0u64;
            let mut k = 0u32;
            loop {
                let t = t_near + k as f32 * step;
                if t > t_far || 1.0 - transmittance >= s.termination_opacity {
                    break;
                }
                let q = (ray.origin + ray.direction * t) / spacing_v;
                let x = view.window.apply(sample(q));
                samples += 1;
                let i_x = view.tf.integral_at(x);
                if let Some((t_prev, x_prev, i_prev)) = prev {
                    let mut seg = view.tf.segment(x_prev, i_prev, x, i_x, t - t_prev);
                    match s.shading {
                        Shading::Phong if seg.alpha > 1e-4 => {
                            seg.rgb = phong(seg.rgb, normal(q), gradient_scale, ray.direction);
                        }
                        Shading::Scatter if seg.alpha > 0.0 => {
                            let lit = light_transmittance(ray.origin + ray.direction * t);
                            seg.rgb =
                                light.scatter(seg.rgb, light.phase_towards(ray.direction), lit);
                        }
                        _ => {}
                    }
                    if seg.alpha > 0.0 {
                        colour += Vec3::from(seg.rgb) * (transmittance * seg.alpha);
                        transmittance *= 1.0 - seg.alpha;
                        if depth.is_infinite() && 1.0 - transmittance >= s.depth_opacity {
                            depth = t;
                        }
                    }
                }
                prev = Some((t, x, i_x));
                k += 1;
            }
            let rgba = [
                colour.x + transmittance * bg[0],
                colour.y + transmittance * bg[1],
                colour.z + transmittance * bg[2],
                (1.0 - transmittance) + transmittance * bg[3],
            ];
            (rgba, depth, samples)
        })
        .collect();
    let mut stats = RenderStats {
        rays: results.len() as u64,
        ..Default::default()
    };
    let mut rgba = Vec::with_capacity(results.len());
    let mut depth = Vec::with_capacity(results.len());
    for (c, d, n) in results {
        rgba.push(c);
        depth.push(d);
        stats.samples += n;
    }
    stats.seconds = start.elapsed().as_secs_f64();
    (
        Image {
            width: view.width,
            height: view.height,
            rgba,
            depth,
        },
        stats,
    )
}
