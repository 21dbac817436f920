//! The scattering model (`--shading scatter`) against closed forms and the dense oracle: a homogeneous
//! slab lit head-on has the single-scattering closed form; lit from the side, its shadow is
//! Beer–Lambert along the light; a hard shadow cone (angle 0, finest level) matches the oracle's hard
//! shadow rays; a wider cone reads coarser levels; and a still with shadows converges to the same image
//! bit for bit under a pool far smaller than its working set.

mod common;

use std::sync::Arc;

use common::*;
use gigavox::cache::CacheConfig;
use gigavox::producer::Producer;
use gigavox::producer::noise::NoiseCloud;
use gigavox::producer::slab::SlabProducer;
use gigavox::render::dense::render_dense;
use gigavox::render::light::{Lighting, relative_phase};
use gigavox::render::transfer::{ControlPoint, TransferFunction};
use gigavox::render::{Image, RenderSettings, Shading, View};
use gigavox::session::Convergence;
use gigavox::tree::TreeShape;

fn lighting(direction: [f32; 3], phase_g: f32, shadow_cone: Option<f32>) -> Lighting {
    Lighting {
        direction,
        radiance: [1.0; 3],
        ambient: 0.0,
        phase_g,
        emission: 0.0,
        shadow_cone_degrees: shadow_cone,
    }
}

fn scatter_settings(lighting: Lighting) -> RenderSettings {
    RenderSettings {
        lod_bias: 1e-4,
        step_voxels: 0.25,
        shading: Shading::Scatter,
        termination_opacity: 1.0,
        lighting,
        ..Default::default()
    }
}

/// The slab of the physics tests (optical depth `tau` across, white albedo) seen head-on along +z.
fn slab_still(tau: f32, lighting: Lighting) -> (Image, SlabProducer) {
    let tree = TreeShape::new(2, 8, 6).unwrap();
    let slab = SlabProducer::aligned(tree, [0.5, 0.5, 0.25]);
    let view = slab.head_on_view(tau, scatter_settings(lighting));
    let still = converge(Arc::new(slab.clone()), &view, BIG);
    assert_eq!(still.convergence, Convergence::Converged);
    (still.image, slab)
}

#[test]
fn a_slab_lit_head_on_has_the_single_scattering_closed_form() {
    // Light from the eye's side: at depth s the light and the view both cross s, so the radiance is
    // ∫₀ᴰ σ·4πp(−1)·e^(−2σs) ds = 4πp(−1)·(1 − e^(−2τ))/2.
    for (tau, g) in [(1.2f32, 0.0f32), (0.6, 0.3), (2.0, -0.4)] {
        let (image, _) = slab_still(tau, lighting([0.0, 0.0, -1.0], g, Some(0.0)));
        let expected = relative_phase(g, -1.0) * (1.0 - (-2.0 * tau).exp()) / 2.0;
        for p in &image.rgba {
            let relative = (p[0] - expected).abs() / expected;
            assert!(
                relative < 0.01,
                "τ={tau} g={g}: radiance {} vs closed form {expected}",
                p[0]
            );
            assert!((p[3] - (1.0 - (-tau).exp())).abs() < 1e-3);
        }
    }
}

#[test]
fn a_shadow_through_a_homogeneous_slab_is_beer_lambert_along_the_light() {
    // Light along +x inside the slab (a layer across the whole box): a sample at x is lit through
    // X − x of the slab, so columns dx apart differ by e^(σ·dx). The camera looks along +z with +y up,
    // so its columns run towards −x.
    let tau = 0.5;
    let (image, slab) = slab_still(tau, lighting([1.0, 0.0, 0.0], 0.0, Some(0.0)));
    let sigma = tau / slab.thickness() as f32;
    let extent = slab.info().world_extent();
    let pixel = extent.x * 0.8 / image.width as f32;
    let row = image.height as usize / 2;
    let at = |x: usize| image.rgba[row * image.width as usize + x][0];
    for x in 0..image.width as usize - 1 {
        let ratio = at(x) / at(x + 1);
        let expected = (sigma * pixel).exp();
        assert!(
            (ratio / expected - 1.0).abs() < 0.01,
            "column {x}: ratio {ratio} vs e^(σ·dx) = {expected}"
        );
    }
    // With the absolute scale: the first column's light crosses its distance to the box's face.
    let x_first = extent.x * 0.5 + pixel * (image.width as f32 * 0.5 - 0.5);
    let expected = (-sigma * (extent.x - x_first)).exp() * (1.0 - (-tau).exp());
    let got = at(0);
    assert!((got / expected - 1.0).abs() < 0.02, "{got} vs {expected}");
}

fn cloud() -> Arc<dyn Producer> {
    Arc::new(NoiseCloud::new(5, 2, 8, 4).unwrap())
}

fn cloud_view(p: &dyn Producer, settings: RenderSettings) -> View {
    let size = p.info().world_extent().max_element();
    let k = 10.0 / size;
    let tf = TransferFunction::new(vec![
        ControlPoint {
            value: 0.0,
            rgb: [1.0; 3],
            extinction: 0.0,
        },
        ControlPoint {
            value: 0.35,
            rgb: [1.0; 3],
            extinction: 0.0,
        },
        ControlPoint {
            value: 1.0,
            rgb: [0.9, 0.95, 1.0],
            extinction: 2.0 * k,
        },
    ])
    .unwrap();
    view_of(p, 40, 36, &tf, settings)
}

#[test]
fn a_hard_shadow_cone_at_the_finest_level_matches_the_oracles_shadow_rays() {
    let p = cloud();
    let grid = FinestGrid::of(&*p);
    let light = lighting([0.6, 0.7, -0.4], 0.3, Some(0.0));
    let view = cloud_view(&*p, scatter_settings(light));
    let tree = converge(p, &view, BIG);
    assert_eq!(tree.convergence, Convergence::Converged);
    let (dense, _) = render_dense(&grid, &view);
    let lit = dense.rgba.iter().filter(|q| q[3] > 0.02).count();
    assert!(lit > 100, "the view shows the cloud ({lit} pixels)");
    let (within, worst) = compare(&tree.image, &dense, 2);
    assert!(
        within >= 0.99 && worst <= 8,
        "{:.2}% of channels within 2/255 (worst {worst})",
        within * 100.0
    );
    // And the shadows matter here: without them the cloud is brighter.
    let unshadowed = render_dense(
        &grid,
        &cloud_view(
            &*cloud(),
            scatter_settings(lighting([0.6, 0.7, -0.4], 0.3, None)),
        ),
    )
    .0;
    let radiance = |image: &Image| image.rgba.iter().map(|q| q[0] as f64).sum::<f64>();
    assert!(
        radiance(&dense) < 0.8 * radiance(&unshadowed),
        "shadows darken the cloud: {} vs {}",
        radiance(&dense),
        radiance(&unshadowed)
    );
}

#[test]
fn a_wider_shadow_cone_reads_coarser_levels() {
    // A deeper tree, with pixels that read its middle levels: room for cones to coarsen.
    let p: Arc<dyn Producer> = Arc::new(NoiseCloud::new(5, 2, 8, 5).unwrap());
    let visits = |cone: Option<f32>| {
        let settings = RenderSettings {
            lod_bias: 0.25,
            ..scatter_settings(lighting([0.6, 0.7, -0.4], 0.3, cone))
        };
        let still = converge(p.clone(), &cloud_view(&*p, settings), BIG);
        assert_eq!(still.convergence, Convergence::Converged);
        still.rendered.nodes_visited
    };
    let none = visits(None);
    let added = |with: &[u64]| -> Vec<u64> {
        (0..with.len())
            .map(|l| with[l].saturating_sub(none.get(l).copied().unwrap_or(0)))
            .collect()
    };
    let hard = added(&visits(Some(0.0)));
    let soft = added(&visits(Some(20.0)));
    // The deepest level hard shadow cones visit (the primary rays' own, as they start at the footprint):
    // a 20° cone reaches it far less often, having widened past it.
    let deepest = hard
        .iter()
        .rposition(|&v| v > 0)
        .expect("shadow cones descend");
    assert!(
        soft[deepest] * 2 < hard[deepest],
        "node visits shadow cones add at level {deepest}: hard {}, 20° {} (hard {hard:?}, soft {soft:?})",
        hard[deepest],
        soft[deepest]
    );
    assert!(soft.iter().sum::<u64>() < hard.iter().sum::<u64>());
}

#[test]
fn a_still_with_shadows_converges_exactly_under_a_small_pool() {
    let p = cloud();
    let settings = RenderSettings {
        lod_bias: 1.0,
        spp: 1,
        ..scatter_settings(lighting([0.6, 0.7, -0.4], 0.3, Some(3.0)))
    };
    let view = cloud_view(&*p, settings);
    let unlimited = converge(p.clone(), &view, BIG);
    assert_eq!(unlimited.convergence, Convergence::Converged);
    let used = unlimited_slots(&p, &view);
    let slots = (used / 6).max(16) as u32;
    assert!(
        slots < used as u32,
        "the pool is smaller than the working set ({used})"
    );
    let mut small = session_with_slots(p.clone(), slots, CacheConfig::default());
    let still = small.render_still(&view, 2000, |_| {}).expect("renders");
    assert_eq!(still.convergence, Convergence::Converged, "{slots} slots");
    assert_eq!(
        still.image.rgba, unlimited.image.rgba,
        "{slots} slots of {used}: the same image bit for bit"
    );
}

/// Brick slots a still of `view` uses with an unlimited pool.
fn unlimited_slots(p: &Arc<dyn Producer>, view: &View) -> usize {
    let mut s = session(p.clone(), BIG, CacheConfig::default());
    s.render_still(view, 200, |_| {}).expect("renders");
    s.cache().occupancy().0 as usize
}

/// Interactive frames until the cache manager has nothing left to produce for `view`.
fn settle(s: &mut gigavox::session::Session<gigavox::backend::CpuBackend>, view: &View) -> Image {
    let mut last = None;
    for _ in 0..60 {
        let r = s.frame(view).expect("frame");
        let idle = r.decision.actionable == 0;
        last = Some(r.image);
        if idle {
            break;
        }
    }
    last.expect("frames were rendered")
}

#[test]
fn interactive_frames_read_the_light_per_brick_once_and_stay_close_to_the_still() {
    let p = cloud();
    let settings = RenderSettings {
        lod_bias: 1.0,
        spp: 1,
        ..scatter_settings(lighting([0.6, 0.7, -0.4], 0.3, Some(3.0)))
    };
    // Large enough that shadow edges are a small part of the picture, as they are in use.
    let mut view = cloud_view(&*p, settings);
    (view.width, view.height) = (160, 144);
    let still = converge(p.clone(), &view, BIG);
    let mut s = session(p.clone(), BIG, CacheConfig::default());
    let frame = settle(&mut s, &view);
    // Light interpolated between a brick's grid points against each sample's own cone: close, not
    // equal; the differences sit on shadow edges.
    let within = pixels_within(&frame, &still.image, 6);
    assert!(
        within > 0.98,
        "{:.1}% of pixels within 6/255",
        within * 100.0
    );
    let (fa, fb) = (frame.to_rgba8(), still.image.to_rgba8());
    let mean = fa
        .iter()
        .zip(&fb)
        .map(|(a, b)| a.abs_diff(*b) as f64)
        .sum::<f64>()
        / fa.len() as f64;
    assert!(mean < 1.0, "mean difference {mean:.2}/255");
    // The same view again, and the camera turned by a degree: the light is cached, no cone is traced.
    let again = s.frame(&view).expect("frame");
    assert_eq!(
        again.render.shadow_cones, 0,
        "a settled view traces no cones"
    );
    assert_eq!(again.image.rgba, frame.rgba);
    let mut turned = view.clone();
    turned.camera = gigavox::render::camera::orbit(&view.camera, 1.0 / 360.0);
    let moved = s.frame(&turned).expect("frame");
    let fresh_cones = {
        let mut cold = session(p.clone(), BIG, CacheConfig::default());
        settle(&mut cold, &turned);
        cold.frame(&turned).expect("frame");
        // A cold session's first frame traces every entry it uses.
        let mut first = session(p.clone(), BIG, CacheConfig::default());
        first.frame(&turned).expect("frame").render.shadow_cones
    };
    assert!(
        moved.render.shadow_cones * 10 < fresh_cones.max(1),
        "a turned camera reuses the light: {} cones vs {fresh_cones} cold",
        moved.render.shadow_cones
    );
    // Another light forgets it all.
    let mut relit = view.clone();
    relit.settings.lighting.direction = [-0.6, 0.7, 0.4];
    let r = s.frame(&relit).expect("frame");
    assert!(r.render.shadow_cones > 0, "a new light is traced");
    assert!(
        pixels_within(&r.image, &frame, 2) < 0.9,
        "and lights differently"
    );
}
