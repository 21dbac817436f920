//! Empty-space skipping inside bricks on the GPU (raycast/skip.wgsl's `skip_transparent_cells`, the CPU
//! caster's port): runs of transparent macro cells are jumped over only where every segment they hold
//! absorbs nothing, and the GPU skips the same space as the CPU.
//!
//! - Skipping changes no pixel beyond 1/255 against the same view with an extinction too small to show
//!   (1e-12) added everywhere, so that nothing is transparent and every sample is taken (as
//!   gigavox/tests/skipping.rs checks the CPU), and takes fewer samples. Transfer functions: a visible
//!   band between two transparent ranges, and one transparent only near zero (where the blend's coarser
//!   level shows what the finer one does not yet hold: a skip that checked only the fine brick's cells
//!   jumps over it, 9/255). Scenes: an SDF torus shell and a noise cloud, N = 2 and N = 3, with and
//!   without Phong, and with noise amplification (cell ranges widened by what the noise can add); and a
//!   sharp step between two transparent values ([`wall`]), plain with long steps (a skip that left the
//!   previous sample's value out of the union lengthens the segment across the band, 49/255) and
//!   amplified (a skip without the noise widening misses what the noise shows, 135/255).
//! - The GPU takes as many samples as the CPU for the same view, within [`SAMPLE_AGREEMENT`]: both walk
//!   the same cells by the same rule. Every broken rule above changes these counts by far more.

mod common;

use std::sync::Arc;

use common::layout;
use gigavox::backend::{Backend, CpuBackend};
use gigavox::cache::CacheConfig;
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::sdf::{SdfProducer, SdfShape};
use gigavox::render::amplify::Amplify;
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{ControlPoint, TfTables, TransferFunction, Window};
use gigavox::render::{Image, RenderSettings, Shading, View};
use gigavox::session::{Convergence, Session, StillResult};
use gigavox_gpu::{GpuBackend, GpuDevice};
use glam::Vec3;

/// How far the GPU's sample count may be from the CPU's, as a fraction of the CPU's. The casters apply
/// the same rules in the same f32 arithmetic, and on lavapipe the counts are equal on every view here,
/// with and without skipping. The margin is for drivers that fuse multiply-adds or divide less exactly,
/// which can move the odd cell exit or `floor((t_end − t)/step)` across a grid point (one sample more or
/// less in a run); it stays far below what a broken rule changes on these views: the macro-cell skip
/// saves 4–59 % of the samples on all but the walls (N = 3's three cells per brick axis save least), and
/// leaving out the coarse widening, the previous sample or the noise widening moves the count of a view
/// that shows it by 6–46 %.
const SAMPLE_AGREEMENT: f64 = 0.005;

/// Transparent up to 0.3, a narrow visible band, transparent again above 0.7 (so regions of low and of
/// high values are both skipped, and a ray between them must still pass through the band); `floor` is
/// the extinction everywhere else.
fn banded(scene_size: f32, floor: f32) -> TransferFunction {
    let k = 40.0 / scene_size;
    let point = |value: f32, extinction: f32| ControlPoint {
        value,
        rgb: [0.2 + value * 0.8, 0.6, 1.0 - value * 0.8],
        extinction: extinction.max(floor),
    };
    TransferFunction::new(vec![
        point(0.0, 0.0),
        point(0.3, 0.0),
        point(0.45, k),
        point(0.55, k),
        point(0.7, 0.0),
        point(1.0, 0.0),
    ])
    .expect("valid transfer function")
}

/// Transparent only at (nearly) zero, visible from just above: the coarser level, which spreads a
/// structure over its neighbours, shows where the finer one is still empty, so a skip inside the blend
/// must check the coarser brick's cells too.
fn near_zero(scene_size: f32, floor: f32) -> TransferFunction {
    let k = 20.0 / scene_size;
    let point = |value: f32, extinction: f32| ControlPoint {
        value,
        rgb: [1.0, 0.8 * value, 0.3],
        extinction: extinction.max(floor),
    };
    TransferFunction::new(vec![
        point(0.0, 0.0),
        point(0.01, 0.0),
        point(0.05, k),
        point(1.0, k),
    ])
    .expect("valid transfer function")
}

type Tf = fn(f32, f32) -> TransferFunction;

/// One scene of the checks and how it is viewed.
struct Case {
    name: String,
    producer: Arc<dyn Producer>,
    shading: Shading,
    lod_bias: f32,
    step_voxels: f32,
    amplify: Amplify,
    /// The transfer functions it is checked with.
    tfs: &'static [(&'static str, Tf)],
    /// The skipping view may take at most this fraction of the reference's samples.
    max_samples: f64,
}

const BOTH: &[(&str, Tf)] = &[("banded", banded), ("near zero", near_zero)];

impl Case {
    fn new(name: String, producer: Arc<dyn Producer>, shading: Shading) -> Self {
        Self {
            name,
            producer,
            shading,
            lod_bias: 1.0,
            step_voxels: RenderSettings::default().step_voxels,
            amplify: Amplify::OFF,
            tfs: BOTH,
            max_samples: 0.97,
        }
    }

    /// A 56×48 view of the whole volume, with `tf` scaled to the volume and the extinction `floor`
    /// added. At the default bias 1 (about one pixel per finest voxel) rays blend two levels.
    fn view(&self, tf: Tf, floor: f32) -> View {
        let extent = self.producer.info().world_extent();
        View {
            camera: Camera::framing_from(extent, self.direction()),
            width: 56,
            height: 48,
            tf: Arc::new(TfTables::new(&tf(extent.max_element(), floor))),
            window: Window::IDENTITY,
            settings: RenderSettings {
                lod_bias: self.lod_bias,
                step_voxels: self.step_voxels,
                shading: self.shading,
                amplify: self.amplify,
                ..Default::default()
            },
        }
    }

    /// The CPU test's direction, except for the wall, which rays must cross towards +z (from its low
    /// side to its high side, see [`wall`]).
    fn direction(&self) -> Vec3 {
        if self.name.starts_with("wall") {
            Vec3::new(0.35, 0.3, -1.0)
        } else {
            Vec3::new(0.55, 0.45, 0.7)
        }
    }
}

/// A step in z from 0.1 to 0.8 (both transparent in [`banded`], the band between them): N = 2, M = 8,
/// the step between global voxels z = 10 and 11, which are brick voxels 3 and 4 (border included) of the
/// second node along z. Its macro cell 0 (voxels 0..=5) holds the step; cell 1 (voxels 4..=9) holds only
/// 0.8, transparent on its own. With steps of 3 voxels a ray going +z takes its last sample in cell 0 at a
/// value below 0.3 and its next one in cell 1: only the union with that previous value shows that the
/// segment between them crosses the band, so a skip there would lengthen it (and so its opacity).
fn wall() -> Arc<dyn Producer> {
    let dims = [32u64, 32, 32];
    let (low, high) = (
        (0.1 * 65535.0f32).round() as u16,
        (0.8 * 65535.0f32).round() as u16,
    );
    let mut values = Vec::with_capacity(32 * 32 * 32);
    for z in 0..dims[2] {
        values.extend(std::iter::repeat_n(
            if z < 11 { low } else { high },
            32 * 32,
        ));
    }
    let volume = DenseVolume::new(DenseData::U16(values), dims, [1.0; 3]).expect("wall volume");
    Arc::new(DenseProducer::new(volume, 2, 8).expect("wall tree"))
}

/// The scenes of the checks: an SDF torus shell (empty and constant nodes, data near the surface) with
/// and without Phong, and a noise cloud (data nearly everywhere), N = 2 and N = 3; both with noise
/// amplification past the finest level (cell ranges widened by what the noise can add); and the wall.
fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    let amplify = Amplify {
        amplitude: 0.4,
        scale: 2.0,
        octaves: 3,
    };
    for (n, m, depth) in [(2, 8, 4), (3, 9, 3)] {
        let shape = SdfShape::torus_shell([0.5; 3], 0.3, 0.12, 0.05).expect("sdf shape");
        let torus: Arc<dyn Producer> =
            Arc::new(SdfProducer::new(shape, n, m, depth).expect("sdf producer"));
        let cloud: Arc<dyn Producer> =
            Arc::new(NoiseCloud::new(5, n, m, depth).expect("noise cloud"));
        cases.push(Case::new(
            format!("torus N={n}"),
            torus.clone(),
            Shading::None,
        ));
        cases.push(Case::new(
            format!("torus N={n} phong"),
            torus.clone(),
            Shading::Phong,
        ));
        cases.push(Case::new(
            format!("noise N={n}"),
            cloud.clone(),
            Shading::None,
        ));
        // A small bias makes every pixel want up to 3 levels past the finest (as in agreement.rs).
        for (name, producer) in [("torus", torus), ("noise", cloud)] {
            cases.push(Case {
                lod_bias: 0.08,
                amplify,
                ..Case::new(format!("{name} N={n} amplified"), producer, Shading::None)
            });
        }
    }
    cases.push(Case {
        step_voxels: 3.0,
        lod_bias: 0.25,
        // Both sides of the step are visible in `near_zero`: nothing to skip.
        tfs: &[("banded", banded)],
        // Uniform nodes hold most of it (skipped whole either way): the cells skipped are few.
        max_samples: 1.0,
        ..Case::new("wall".to_string(), wall(), Shading::None)
    });
    cases.push(Case {
        lod_bias: 0.08,
        amplify,
        tfs: &[("banded", banded)],
        // The noise reaches the band from both sides of the step: no cell is transparent.
        max_samples: 1.0,
        ..Case::new("wall amplified".to_string(), wall(), Shading::None)
    });
    cases
}

/// A converged still of `view`, then a second still over the converged pools: that one runs in one pass
/// with no ray stopping (so its counters hold no look-ahead's samples, which the CPU counts, and no
/// pass-to-pass differences) and must give the same image.
fn converged_twice<B: Backend>(
    producer: &Arc<dyn Producer>,
    backend: B,
    view: &View,
) -> StillResult {
    let mut session =
        Session::new(producer.clone(), backend, CacheConfig::default()).expect("session starts");
    let first = session.render_still(view, 64, |_| {}).expect("still");
    assert_eq!(first.convergence, Convergence::Converged);
    let again = session.render_still(view, 64, |_| {}).expect("still");
    assert_eq!(again.convergence, Convergence::Converged);
    assert_eq!(again.passes, 1, "nothing was missing");
    assert!(
        again.image.rgba == first.image.rgba,
        "same rays, same image"
    );
    again
}

fn gpu_still(gpu: &GpuDevice, producer: &Arc<dyn Producer>, view: &View) -> StillResult {
    let info = producer.info().clone();
    let backend =
        GpuBackend::new(info.clone(), layout(gpu, &info.tree, 64 << 20), gpu).expect("gpu backend");
    converged_twice(producer, backend, view)
}

fn cpu_still(gpu: &GpuDevice, producer: &Arc<dyn Producer>, view: &View) -> StillResult {
    let info = producer.info().clone();
    let backend = CpuBackend::new(info.clone(), layout(gpu, &info.tree, 64 << 20));
    converged_twice(producer, backend, view)
}

/// The largest difference of any premultiplied channel. Premultiplied, not the 8-bit straight colour of
/// `Image::to_rgba8`: the GPU's less exact `exp` turns the 1e-12 floor into alphas of up to 5e-6 in
/// pixels where the CPU's gives 0 (measured on lavapipe), and dividing by them would show the colour of
/// pixels nothing covers.
fn worst_channel(a: &Image, b: &Image) -> f32 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    a.rgba
        .iter()
        .zip(&b.rgba)
        .flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs()))
        .fold(0.0, f32::max)
}

#[test]
fn skipping_changes_no_pixel_n2_and_n3() {
    let Some(gpu) = common::gpu() else { return };
    for case in cases() {
        for &(tf_name, tf) in case.tfs {
            let what = format!("{} {tf_name}", case.name);
            let fast = gpu_still(gpu, &case.producer, &case.view(tf, 0.0));
            let slow = gpu_still(gpu, &case.producer, &case.view(tf, 1e-12));
            let coverage = slow.image.rgba.iter().filter(|p| p[3] > 0.05).count();
            assert!(
                coverage > 200,
                "{what}: the view shows something ({coverage} pixels)"
            );
            let worst = worst_channel(&fast.image, &slow.image);
            println!(
                "{what}: {} samples of {} without anything transparent; worst channel {:.3}/255",
                fast.last_pass.samples,
                slow.last_pass.samples,
                worst * 255.0
            );
            assert!(
                worst <= 1.0 / 255.0,
                "{what}: a channel differs by {:.3}/255",
                worst * 255.0
            );
            assert!(
                (fast.last_pass.samples as f64) <= case.max_samples * slow.last_pass.samples as f64,
                "{what}: skipping took {} samples of {}",
                fast.last_pass.samples,
                slow.last_pass.samples
            );
        }
    }
}

#[test]
fn gpu_skips_the_same_space_as_the_cpu() {
    let Some(gpu) = common::gpu() else { return };
    for case in cases() {
        for &(tf_name, tf) in case.tfs {
            for floor in [0.0, 1e-12] {
                let what = format!("{} {tf_name} floor={floor:e}", case.name);
                let view = case.view(tf, floor);
                let on_cpu = cpu_still(gpu, &case.producer, &view).last_pass.samples;
                let on_gpu = gpu_still(gpu, &case.producer, &view).last_pass.samples;
                let off = (on_gpu as f64 - on_cpu as f64).abs() / on_cpu as f64;
                println!(
                    "{what}: GPU {on_gpu} samples, CPU {on_cpu} ({:.3} %)",
                    off * 100.0
                );
                assert!(
                    off <= SAMPLE_AGREEMENT,
                    "{what}: GPU {on_gpu} samples, CPU {on_cpu}: {:.3} % apart",
                    off * 100.0
                );
            }
        }
    }
}
