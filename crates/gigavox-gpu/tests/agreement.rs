//! The GPU image equals the CPU backend's (the oracle) for the same producer, scene, camera, transfer
//! function and level of detail, both converged with `Session::render_still`: gigavox's sponge, noise
//! cloud, SDF shells and a raw integer volume, N=2 and N=3, perspective and orthographic, shading on and
//! off; noise amplification past the finest level; an instanced grid; depth of field (cones and lens
//! samples), and its aperture 0 as the pinhole image bit for bit.

mod common;

use std::sync::Arc;

use common::{Scene, assert_converged, compare, layout, producer, still, view};
use gigavox::backend::CpuBackend;
use gigavox::producer::Producer;
use gigavox::producer::instance::InstanceProducer;
use gigavox::render::amplify::Amplify;
use gigavox::render::{Shading, View};
use gigavox_gpu::GpuBackend;

fn agree(scene: Scene, n: u32, lod_bias: f32) {
    agree_with(scene, producer(scene, n), &format!("N={n}"), |view| {
        view.settings.lod_bias = lod_bias
    });
}

/// `agree` for any producer of `scene`'s kind, with `adjust` applied to every view.
fn agree_with(scene: Scene, producer: Arc<dyn Producer>, name: &str, adjust: impl Fn(&mut View)) {
    agree_shaded(
        scene,
        producer,
        name,
        &[Shading::None, Shading::Phong],
        adjust,
    );
}

/// [`agree_with`] for the shading models `shadings`.
fn agree_shaded(
    scene: Scene,
    producer: Arc<dyn Producer>,
    name: &str,
    shadings: &[Shading],
    adjust: impl Fn(&mut View),
) {
    let Some(gpu) = common::gpu() else { return };
    let info = producer.info().clone();
    let layout = layout(gpu, &info.tree, 16 << 20);
    for orthographic in [false, true] {
        for &shading in shadings {
            let mut view = view(scene, &info, orthographic, shading);
            adjust(&mut view);
            let what = format!(
                "{scene:?} {name} lod_bias={} {:?} ortho={orthographic} {shading:?} {:?}",
                view.settings.lod_bias,
                view.settings.amplify,
                view.settings.lighting.shadow_cone_degrees
            );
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

/// The scattering model: soft shadow cones that coarsen through the levels, hard ones, none; a light
/// from the side with forward scattering, through constant and data nodes.
#[test]
fn scatter_with_soft_hard_and_no_shadows() {
    for (scene, n) in [(Scene::Noise, 2), (Scene::Sponge, 3)] {
        for cone in [Some(4.0), Some(0.0), None] {
            agree_shaded(
                scene,
                producer(scene, n),
                &format!("N={n}"),
                &[Shading::Scatter],
                |view| {
                    view.settings.lighting.direction = [0.8, 0.5, -0.33];
                    view.settings.lighting.shadow_cone_degrees = cone;
                    view.settings.lighting.phase_g = 0.4;
                },
            );
        }
    }
    // With a lens, a shadow cone starts at the sample's footprint, its circle of confusion included.
    let p = producer(Scene::Noise, 2);
    let extent = p.info().world_extent().length();
    agree_shaded(Scene::Noise, p, "N=2 lens", &[Shading::Scatter], |view| {
        let to_target = (view.camera.target - view.camera.eye).length();
        view.settings.aperture = 0.03 * extent;
        view.settings.focus = Some(to_target - 0.15 * extent);
        view.settings.lighting.direction = [0.8, 0.5, -0.33];
        view.settings.lighting.shadow_cone_degrees = Some(4.0);
    });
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

/// Noise detail past the finest level: a small lod bias makes every pixel want up to 3 virtual levels.
#[test]
fn amplified_noise_n2_and_sdf_n3() {
    let amplify = Amplify {
        amplitude: 0.4,
        scale: 2.0,
        octaves: 3,
    };
    for (scene, n) in [(Scene::Noise, 2), (Scene::Sdf, 3)] {
        // The noise is there: the CPU's amplified still differs from its plain one.
        let p = producer(scene, n);
        let info = p.info().clone();
        let mut plain = view(scene, &info, false, Shading::None);
        plain.settings.lod_bias = 0.08;
        let mut amplified = plain.clone();
        amplified.settings.amplify = amplify;
        let Some(gpu) = common::gpu() else { return };
        let layout = layout(gpu, &info.tree, 16 << 20);
        let cpu = |v: &View| still(p.clone(), CpuBackend::new(info.clone(), layout), v).image;
        let (a, b) = (cpu(&plain), cpu(&amplified));
        let differ = a
            .rgba
            .iter()
            .zip(&b.rgba)
            .filter(|(x, y)| (0..4).any(|c| (x[c] - y[c]).abs() > 2.0 / 255.0))
            .count();
        let worst = a
            .rgba
            .iter()
            .zip(&b.rgba)
            .map(|(x, y)| (0..4).map(|c| (x[c] - y[c]).abs()).fold(0.0, f32::max))
            .fold(0.0, f32::max);
        println!(
            "{scene:?}: {differ} of {} pixels changed, by up to {:.1}/255",
            a.rgba.len(),
            worst * 255.0
        );
        // Measured: 6 % of the noise cloud's pixels (the rest is empty or faint), by up to 54/255.
        assert!(
            differ * 25 > a.rgba.len() && worst > 20.0 / 255.0,
            "{scene:?}: only {differ} pixels changed"
        );
        agree_with(scene, p, &format!("N={n}"), |view| {
            view.settings.lod_bias = 0.08;
            view.settings.amplify = amplify;
        });
    }
}

/// `--instance 2x2x2`: shared bricks render on the GPU as on the CPU.
#[test]
fn instanced_noise_n2() {
    let source = producer(Scene::Noise, 2);
    let instanced = InstanceProducer::new(source, [2, 2, 2]).expect("instance grid");
    agree_with(Scene::Noise, Arc::new(instanced), "N=2 ×2×2", |_| {});
}

/// Depth of field: a lens focused inside the volume, so that rays cross both the shrinking and the
/// growing branch of the cone (pieces cut at the focus), with one sample (cones alone) and with three
/// (lens samples too).
#[test]
fn depth_of_field_sponge_n3_and_noise_n2() {
    for (scene, n) in [(Scene::Sponge, 3), (Scene::Noise, 2)] {
        let p = producer(scene, n);
        let extent = p.info().world_extent().length();
        for spp in [1, 3] {
            agree_with(scene, p.clone(), &format!("N={n} lens spp={spp}"), |view| {
                let to_target = (view.camera.target - view.camera.eye).length();
                view.settings.aperture = 0.03 * extent;
                view.settings.focus = Some(to_target - 0.15 * extent);
                view.settings.spp = spp;
            });
        }
    }
}

/// Aperture 0 draws the pinhole image on the GPU too, bit for bit, wherever the focus is.
#[test]
fn aperture_zero_is_the_gpu_pinhole_image_bit_for_bit() {
    let Some(gpu) = common::gpu() else { return };
    let p = producer(Scene::Sponge, 3);
    let info = p.info().clone();
    let layout = layout(gpu, &info.tree, 16 << 20);
    for orthographic in [false, true] {
        let mut pinhole = view(Scene::Sponge, &info, orthographic, Shading::Phong);
        pinhole.settings.spp = 2;
        let render = |v: &View| {
            let backend = GpuBackend::new(info.clone(), layout, gpu).expect("gpu backend");
            still(p.clone(), backend, v).image
        };
        let reference = render(&pinhole);
        for focus in [Some(0.5), Some(40.0)] {
            let mut v = pinhole.clone();
            v.settings.aperture = 0.0;
            v.settings.focus = focus;
            assert_eq!(
                render(&v),
                reference,
                "ortho={orthographic} focus={focus:?}"
            );
        }
        // And a lens changes it.
        let mut lens = pinhole.clone();
        lens.settings.aperture = 0.05 * info.world_extent().length();
        assert_ne!(render(&lens).rgba, reference.rgba, "ortho={orthographic}");
    }
}
