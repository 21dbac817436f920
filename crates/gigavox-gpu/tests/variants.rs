//! The ray caster's two builds (`RaycastVariant`) render the same: the GPUs' one (frame uniforms in a
//! uniform buffer, counters summed per workgroup behind barriers) and the one CPU implementations get
//! (frame uniforms in storage, counters straight to the global atomics). On the CI's lavapipe the GPUs'
//! build runs only here: a still of each scene is bit for bit the same image with the same counters, and
//! so is a run of interactive frames.

mod common;

use common::{Scene, layout, producer, view};
use gigavox::cache::CacheConfig;
use gigavox::render::{RenderStats, Shading};
use gigavox::session::Session;
use gigavox_gpu::shaders::RaycastVariant;
use gigavox_gpu::{GpuBackend, GpuDevice};

fn counters(s: &RenderStats) -> (u64, u64, u64, Vec<u64>, u64, u64) {
    (
        s.rays,
        s.samples,
        s.descents,
        s.nodes_visited.clone(),
        s.rays_stopped,
        s.shadow_cones,
    )
}

#[test]
fn both_builds_of_the_ray_caster_give_the_same_images_and_counters() {
    let Some(default) = common::own_gpu() else {
        return;
    };
    let Some(gpu_build) = common::own_gpu() else {
        return;
    };
    let gpu_build = gpu_build.with_raycast_variant(RaycastVariant::GPU);
    let devices: [&GpuDevice; 2] = [&default, &gpu_build];
    for (scene, shading) in [
        (Scene::Sponge, Shading::Phong),
        (Scene::Noise, Shading::Scatter),
    ] {
        let producer = producer(scene, 3);
        let info = producer.info().clone();
        let v = view(scene, &info, false, shading);
        let mut results = Vec::new();
        for gpu in devices {
            let backend = GpuBackend::new(info.clone(), layout(gpu, &info.tree, 64 << 20), gpu)
                .expect("gpu backend");
            let mut session =
                Session::new(producer.clone(), backend, CacheConfig::default()).expect("session");
            let frames: Vec<_> = (0..4)
                .map(|_| {
                    let r = session.frame(&v).expect("frame");
                    (r.image, counters(&r.render))
                })
                .collect();
            let still = session.render_still(&v, 64, |_| {}).expect("still");
            results.push((frames, still.image, counters(&still.rendered)));
        }
        let (a, b) = (&results[0], &results[1]);
        assert!(
            a.2.0 > 0 && a.2.1 > 0,
            "{scene:?}: the still counted its rays"
        );
        for (i, (fa, fb)) in a.0.iter().zip(&b.0).enumerate() {
            assert_eq!(fa.1, fb.1, "{scene:?}: frame {i}'s counters");
            assert!(fa.0.rgba == fb.0.rgba, "{scene:?}: frame {i}'s image");
        }
        assert!(a.1.rgba == b.1.rgba, "{scene:?}: the stills differ");
        assert_eq!(a.2, b.2, "{scene:?}: the stills' counters");
        println!(
            "{scene:?}: the variants agree ({:?} vs {:?})",
            default.raycast_variant(),
            gpu_build.raycast_variant()
        );
    }
}
