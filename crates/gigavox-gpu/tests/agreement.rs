//! The GPU image equals the CPU backend's (the oracle) for the same producer, scene, camera, transfer
//! function and level of detail, both converged with `Session::render_still`: gigavox's sponge, noise
//! cloud, SDF shells and a raw integer volume, N=2 and N=3, perspective and orthographic, shading on and
//! off.

mod common;

use common::{Scene, assert_converged, compare, layout, producer, still, view};
use gigavox::backend::CpuBackend;
use gigavox::render::Shading;
use gigavox_gpu::GpuBackend;

fn agree(scene: Scene, n: u32, lod_bias: f32) {
    let Some(gpu) = common::gpu() else { return };
    let producer = producer(scene, n);
    let info = producer.info().clone();
    let layout = layout(gpu, &info.tree, 16 << 20);
    for orthographic in [false, true] {
        for shading in [Shading::None, Shading::Phong] {
            let mut view = view(scene, &info, orthographic, shading);
            view.settings.lod_bias = lod_bias;
            let what =
                format!("{scene:?} N={n} lod_bias={lod_bias} ortho={orthographic} {shading:?}");
            let cpu = still(
                producer.clone(),
                CpuBackend::new(info.clone(), layout),
                &view,
            );
            let backend = GpuBackend::new(info.clone(), layout, gpu).expect("gpu backend");
            let gpu_result = still(producer.clone(), backend, &view);
            assert_converged(&cpu, &what);
            assert_converged(&gpu_result, &what);
            let opaque = cpu.image.rgba.iter().filter(|p| p[3] > 0.05).count();
            assert!(
                opaque * 20 > cpu.image.rgba.len(),
                "{what}: scene barely visible ({opaque} pixels)"
            );
            match compare(&cpu.image, &gpu_result.image) {
                Ok(worst) => println!(
                    "{what}: {} passes, worst channel difference {worst:.3}/255",
                    gpu_result.passes
                ),
                Err(e) => panic!("{what}: {e}"),
            }
        }
    }
}

#[test]
fn sponge_n3() {
    agree(Scene::Sponge, 3, 1.0);
}

#[test]
fn noise_n2() {
    agree(Scene::Noise, 2, 1.0);
}

#[test]
fn noise_n3_coarse_lod_blends_levels() {
    agree(Scene::Noise, 3, 3.0);
}

#[test]
fn sdf_torus_n2() {
    agree(Scene::Sdf, 2, 1.0);
}

#[test]
fn sdf_sphere_n3() {
    agree(Scene::Sdf, 3, 1.0);
}

#[test]
fn raw_u16_n2() {
    agree(Scene::Raw, 2, 1.0);
}

#[test]
fn raw_i16_n3() {
    agree(Scene::Raw, 3, 1.0);
}
