//! Depth of field (`render::lens`): aperture 0 is today's pinhole image bit for bit; with a lens the
//! focal plane stays sharp while what lies far from it loses its high frequencies, through coarser levels
//! of detail (cones) in every render and through the lens samples of a supersampled still.

mod common;

use std::sync::Arc;

use common::*;
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseProducer, DenseVolume};
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{ControlPoint, TransferFunction};
use gigavox::render::{Image, RenderSettings, Shading, View};
use glam::Vec3;

/// Two checkerboard slabs facing a camera on the +z axis: the left half of the image sees the near one
/// (`z` in `[0.84, 0.875]`), the right half the far one (`z` in `[0.22, 0.25]`). Their white squares are
/// matter, the others holes. Squares of 4 voxels in a 64³ volume: 3 to 4 pixels in [`checker_view`]'s
/// image, detail a pinhole render keeps. The boards are 2 voxels thin, so that rays do not see the
/// holes' walls; coarser levels see less matter there, which the single material's transfer function
/// shows as more transparent, not as another colour.
fn checkers() -> Arc<dyn Producer> {
    let volume = DenseVolume::from_fn([64, 64, 64], [1.0 / 64.0; 3], |x, y, z| {
        let near = (54..56).contains(&z) && x < 32;
        let far = (14..16).contains(&z) && x >= 32;
        if (near || far) && (x / 4 + y / 4) % 2 == 0 {
            1.0
        } else {
            0.0
        }
    })
    .unwrap();
    Arc::new(DenseProducer::new(volume, 2, 8).unwrap())
}

/// White matter, opaque within a fraction of a voxel (an optical depth of 6 per voxel), so that what a
/// ray sees of a board is its front face.
fn checker_tf() -> TransferFunction {
    let p = |value: f32, grey: f32, extinction: f32| ControlPoint {
        value,
        rgb: [grey; 3],
        extinction,
    };
    TransferFunction::new(vec![p(0.0, 1.0, 0.0), p(1.0, 1.0, 400.0)]).unwrap()
}

/// The eye at distance 2 from the near board's front, 2.625 from the far one's.
const NEAR_DISTANCE: f32 = 2.0;

/// The focus on the near board's front face.
const NEAR_FOCUS: f32 = NEAR_DISTANCE;

/// The lens radius of the tests with depth of field.
const APERTURE: f32 = 0.1;

fn checker_view(settings: RenderSettings) -> View {
    let p = checkers();
    let mut view = view_of(&*p, 96, 96, &checker_tf(), settings);
    view.camera = Camera {
        eye: Vec3::new(0.5, 0.5, 0.875 + NEAR_DISTANCE),
        target: Vec3::splat(0.5),
        up: Vec3::Y,
        projection: gigavox::render::camera::Projection::Perspective {
            fov_y_degrees: 20.0,
        },
    };
    view
}

/// The mean squared difference of neighbouring pixels' grey levels over columns `cols` of the middle
/// rows: the image's high-frequency energy there.
fn gradient_energy(image: &Image, cols: std::ops::Range<u32>) -> f64 {
    let grey = |x: u32, y: u32| {
        let p = image.rgba[(y * image.width + x) as usize];
        f64::from(p[0] + p[1] + p[2]) / 3.0
    };
    let (mut sum, mut count) = (0.0, 0u32);
    for y in 30..66 {
        for x in cols.clone() {
            let dx = grey(x + 1, y) - grey(x, y);
            let dy = grey(x, y + 1) - grey(x, y);
            sum += dx * dx + dy * dy;
            count += 1;
        }
    }
    sum / f64::from(count)
}

/// Columns that see only the near board, and only the far one.
const NEAR_COLS: std::ops::Range<u32> = 20..40;
const FAR_COLS: std::ops::Range<u32> = 58..74;

fn lens(settings: RenderSettings, aperture: f32, focus: f32) -> RenderSettings {
    RenderSettings {
        aperture,
        focus: Some(focus),
        ..settings
    }
}

#[test]
fn aperture_zero_is_the_pinhole_image_bit_for_bit() {
    let sponge: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 4).unwrap());
    let cloud: Arc<dyn Producer> = Arc::new(NoiseCloud::new(3, 2, 8, 5).unwrap());
    let scenes = [
        (sponge, TransferFunction::preset("sponge", 1.0).unwrap()),
        (cloud, TransferFunction::preset("cloud", 1.0).unwrap()),
        (checkers(), checker_tf()),
    ];
    for (p, tf) in scenes {
        for spp in [1, 3] {
            for orthographic in [false, true] {
                let mut pinhole = view_of(&*p, 40, 32, &tf, settings(1.0, Shading::Phong));
                pinhole.settings.spp = spp;
                if orthographic {
                    pinhole = ortho(pinhole);
                }
                let reference = converge(p.clone(), &pinhole, BIG);
                // The focus means nothing without a lens, wherever it is.
                for focus in [None, Some(0.3), Some(2.0), Some(1.0e6)] {
                    let mut view = pinhole.clone();
                    view.settings.aperture = 0.0;
                    view.settings.focus = focus;
                    let still = converge(p.clone(), &view, BIG);
                    assert_eq!(
                        still.image.rgba,
                        reference.image.rgba,
                        "{} spp {spp} ortho {orthographic} focus {focus:?}",
                        p.info().name
                    );
                    assert_eq!(still.image.depth, reference.image.depth);
                    assert_eq!(still.rendered.samples, reference.rendered.samples);
                }
            }
        }
    }
}

#[test]
fn the_focal_plane_stays_sharp_while_far_regions_blur_through_coarser_levels() {
    let p = checkers();
    let base = RenderSettings {
        spp: 1,
        ..settings(1.0, Shading::None)
    };
    let pinhole = converge(p.clone(), &checker_view(base), BIG);
    // Focused on the near board; the far board's circle of confusion is 2·0.1·0.625/2 = 0.0625,
    // a square's width.
    let focused = checker_view(lens(base, APERTURE, NEAR_FOCUS));
    let blurred = converge(p.clone(), &focused, BIG);
    let (near0, far0) = (
        gradient_energy(&pinhole.image, NEAR_COLS),
        gradient_energy(&pinhole.image, FAR_COLS),
    );
    let (near1, far1) = (
        gradient_energy(&blurred.image, NEAR_COLS),
        gradient_energy(&blurred.image, FAR_COLS),
    );
    assert!(
        near0 > 0.01 && far0 > 0.01,
        "the boards show: {near0} {far0}"
    );
    assert!(
        near1 > 0.9 * near0,
        "the focal plane stays sharp: {near1} vs {near0}"
    );
    assert!(
        far1 < 0.3 * far0,
        "far from it, detail is lost: {far1} vs {far0}"
    );
    // Focused on the far board instead, the near one blurs.
    let far_focus = checker_view(lens(base, APERTURE, NEAR_DISTANCE + 0.625));
    let other = converge(p.clone(), &far_focus, BIG);
    assert!(gradient_energy(&other.image, NEAR_COLS) < 0.3 * near0);
    assert!(gradient_energy(&other.image, FAR_COLS) > 0.8 * far0);

    // The blur is the coarser levels the cones read: fewer visits at the finest level, none finer.
    let finest = |r: &gigavox::session::StillResult| r.rendered.nodes_visited.clone();
    let (v0, v1) = (finest(&pinhole), finest(&blurred));
    let last = p.info().tree.finest_level() as usize;
    // Half the image is the far board.
    assert!(
        v1.get(last).copied().unwrap_or(0) < v0[last] * 9 / 10,
        "{v1:?} vs {v0:?}"
    );
    assert!(blurred.rendered.finest_level_visited() <= pinhole.rendered.finest_level_visited());
}

#[test]
fn a_wider_aperture_reads_coarser_levels() {
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(9, 5).unwrap());
    let tf = TransferFunction::preset("sponge", 1.0).unwrap();
    let base = RenderSettings {
        spp: 1,
        ..settings(1.0, Shading::Phong)
    };
    // The mean level at which descents end (each visits one node per level down to its last).
    let mean_level = |visits: &[u64]| {
        let ends: Vec<f64> = (0..visits.len())
            .map(|l| (visits[l] - visits.get(l + 1).copied().unwrap_or(0)) as f64)
            .collect();
        let total: f64 = ends.iter().sum();
        ends.iter()
            .enumerate()
            .map(|(l, e)| l as f64 * e)
            .sum::<f64>()
            / total
    };
    let mut previous: Option<(f64, u64, usize)> = None;
    for aperture in [0.0, 0.02, 0.08, 0.3] {
        let mut view = view_of(&*p, 128, 128, &tf, base);
        // Focus in front of the sponge: every part of it lies beyond the focal plane.
        let near = (view.camera.target - view.camera.eye).length() - 1.0;
        view.settings = lens(base, aperture, near);
        let r = converge(p.clone(), &view, BIG);
        let level = mean_level(&r.rendered.nodes_visited);
        let samples = r.rendered.samples;
        let finest = r.rendered.finest_level_visited().unwrap();
        if let Some((l, s, f)) = previous {
            assert!(level < l, "aperture {aperture}: mean level {level} ≥ {l}");
            assert!(samples < s, "aperture {aperture}: {samples} samples ≥ {s}");
            assert!(finest <= f, "aperture {aperture}: level {finest} visited");
        }
        previous = Some((level, samples, finest));
    }
    assert!(previous.unwrap().0 < 1.0, "a wide lens reads coarse levels");
}

#[test]
fn a_converged_still_is_blurred_by_its_lens_samples_alone() {
    // lod_bias far below 1 forces the finest level everywhere: the cones blur nothing, so whatever blur
    // there is comes from the rays' lens points.
    let p = checkers();
    let base = RenderSettings {
        spp: 32,
        ..settings(1.0e-6, Shading::None)
    };
    let pinhole = converge(p.clone(), &checker_view(base), BIG);
    let thin_lens = converge(
        p.clone(),
        &checker_view(lens(base, APERTURE, NEAR_FOCUS)),
        BIG,
    );
    assert_eq!(thin_lens.spp, 32);
    let (near0, far0) = (
        gradient_energy(&pinhole.image, NEAR_COLS),
        gradient_energy(&pinhole.image, FAR_COLS),
    );
    let (near1, far1) = (
        gradient_energy(&thin_lens.image, NEAR_COLS),
        gradient_energy(&thin_lens.image, FAR_COLS),
    );
    assert!(near1 > 0.8 * near0, "in focus: {near1} vs {near0}");
    assert!(far1 < 0.3 * far0, "out of focus: {far1} vs {far0}");
    // The cones alone (one sample, finest level forced) blur nothing.
    let one = RenderSettings { spp: 1, ..base };
    let cone_only = converge(
        p.clone(),
        &checker_view(lens(one, APERTURE, NEAR_FOCUS)),
        BIG,
    );
    let plain = converge(p, &checker_view(one), BIG);
    assert_eq!(cone_only.image.rgba, plain.image.rgba);
}
