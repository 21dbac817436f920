//! Perlin-noise amplification (issue 12, `render::amplify`): off and far views are unchanged bit for
//! bit, close views gain detail above the data's Nyquist frequency, empty-space skipping never hides
//! the noise, and amplified stills converge exactly with any pool.

mod common;

use std::sync::Arc;

use common::{BIG, converge, settings, view_of};
use gigavox::pool::PoolBudget;
use gigavox::producer::Producer;
use gigavox::producer::dense::{DenseData, DenseProducer, DenseVolume};
use gigavox::render::amplify::Amplify;
use gigavox::render::camera::{Camera, Projection};
use gigavox::render::transfer::TransferFunction;
use gigavox::render::{Image, Shading, View};
use glam::Vec3;

const EDGE: u64 = 32;

fn volume(f: impl Fn(f64, f64, f64) -> f64) -> Arc<DenseProducer> {
    let mut data = Vec::with_capacity((EDGE * EDGE * EDGE) as usize);
    for z in 0..EDGE {
        for y in 0..EDGE {
            for x in 0..EDGE {
                let v = f(x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5);
                data.push((v.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
        }
    }
    let volume = DenseVolume::new(DenseData::U8(data), [EDGE; 3], [1.0; 3]).unwrap();
    Arc::new(DenseProducer::new(volume, 2, 8).unwrap())
}

/// A ball of radius 11 with a smooth shell four voxels thick: the transfer function's transition.
fn ball() -> Arc<DenseProducer> {
    volume(|x, y, z| {
        let r = ((x - 16.0).powi(2) + (y - 16.0).powi(2) + (z - 16.0).powi(2)).sqrt();
        let s = ((13.0 - r) / 4.0).clamp(0.0, 1.0);
        s * s * (3.0 - 2.0 * s)
    })
}

fn tf() -> TransferFunction {
    TransferFunction::from_json(
        r#"{"points": [[0.0, 0,0,0, 0.0], [0.2, 0.1,0.3,0.9, 0.0], [0.5, 0.9,0.6,0.2, 0.3], [1.0, 1,1,1, 2.0]]}"#,
        "test",
    )
    .unwrap()
}

/// Orthographic, looking down −z at the square of edge `width` centred on (cx, cy).
fn ortho_view(
    p: &dyn Producer,
    size: u32,
    (cx, cy): (f32, f32),
    width: f32,
    amplify: Amplify,
) -> View {
    let mut s = settings(1.0, Shading::None);
    s.amplify = amplify;
    let mut v = view_of(p, size, size, &tf(), s);
    v.camera = Camera {
        eye: Vec3::new(cx, cy, 40.0),
        target: Vec3::new(cx, cy, 0.0),
        up: Vec3::Y,
        projection: Projection::Orthographic { width },
    };
    v
}

fn amplify(amplitude: f32) -> Amplify {
    Amplify {
        amplitude,
        scale: 1.0,
        octaves: 3,
    }
}

fn still(p: Arc<DenseProducer>, view: &View, budget: PoolBudget) -> (Image, Vec<u64>) {
    let r = converge(p, view, budget);
    (r.image, r.rendered.nodes_visited.clone())
}

#[test]
fn amplitude_zero_and_far_views_are_unchanged_bit_for_bit() {
    let p = ball();
    let finest = p.info().tree.finest_level() as usize;
    // A whole-volume view whose pixel is 1.3 finest voxels: the level of detail stays at or below the
    // finest level everywhere, so the noise never enters, even at full amplitude.
    let far = |a| ortho_view(&*p, 32, (16.0, 16.0), 32.0 * 1.3, a);
    let (plain, visited) = still(p.clone(), &far(Amplify::OFF), BIG);
    assert!(visited.get(finest).is_some_and(|&v| v > 0), "{visited:?}");
    for a in [amplify(0.0), amplify(0.6)] {
        let (image, _) = still(p.clone(), &far(a), BIG);
        assert_eq!(image.rgba, plain.rgba, "{a:?}");
        assert_eq!(image.depth, plain.depth, "{a:?}");
    }
    // A close view with amplitude 0 is the plain close view too.
    let close = |a| ortho_view(&*p, 32, (27.0, 16.0), 8.0, a);
    let (plain, _) = still(p.clone(), &close(Amplify::OFF), BIG);
    let (zero, _) = still(p.clone(), &close(amplify(0.0)), BIG);
    assert_eq!(zero.rgba, plain.rgba);
}

/// Luminance of premultiplied RGB.
fn luminance(image: &Image) -> Vec<f64> {
    image
        .rgba
        .iter()
        .map(|c| 0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64)
        .collect()
}

/// Spectral energy of the square image `lum` (edge `n`, Hann-windowed, mean removed) at spatial
/// frequencies above `cutoff` cycles per image (radially), by a direct 2D DFT.
fn energy_above(lum: &[f64], n: usize, cutoff: f64) -> f64 {
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let hann =
        |i: usize| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos();
    let windowed: Vec<f64> = (0..n * n)
        .map(|i| (lum[i] - mean) * hann(i % n) * hann(i / n))
        .collect();
    // Rows, then columns: F(u, v) = Σ_y e^{-2πi v y/n} Σ_x f(x, y) e^{-2πi u x/n}.
    let tw = |k: usize| {
        let a = -2.0 * std::f64::consts::PI * k as f64 / n as f64;
        (a.cos(), a.sin())
    };
    let mut rows = vec![(0.0, 0.0); n * n];
    for y in 0..n {
        for u in 0..n {
            let (mut re, mut im) = (0.0, 0.0);
            for x in 0..n {
                let (c, s) = tw(u * x % n);
                re += windowed[y * n + x] * c;
                im += windowed[y * n + x] * s;
            }
            rows[y * n + u] = (re, im);
        }
    }
    let mut energy = 0.0;
    for v in 0..n {
        for u in 0..n {
            let (mut re, mut im) = (0.0, 0.0);
            for y in 0..n {
                let (c, s) = tw(v * y % n);
                let (a, b) = rows[y * n + u];
                re += a * c - b * s;
                im += a * s + b * c;
            }
            let fu = u.min(n - u) as f64;
            let fv = v.min(n - v) as f64;
            if (fu * fu + fv * fv).sqrt() > cutoff {
                energy += re * re + im * im;
            }
        }
    }
    energy
}

#[test]
fn a_close_view_gains_detail_above_the_datas_nyquist_frequency() {
    let p = ball();
    // 6 finest voxels across 64 pixels, inside the ball's silhouette (every ray crosses the shell into
    // the core): the data's Nyquist frequency is 3 cycles per image (a period of 2 voxels); the octaves
    // have periods of 1, ½ and ¼ voxel.
    let size = 64;
    let view = |a| ortho_view(&*p, size, (24.0, 16.0), 6.0, a);
    let (plain, _) = still(p.clone(), &view(Amplify::OFF), BIG);
    let (amplified, _) = still(p.clone(), &view(amplify(0.3)), BIG);
    let cutoff = 1.5 * 3.0;
    let e_plain = energy_above(&luminance(&plain), size as usize, cutoff);
    let e_amp = energy_above(&luminance(&amplified), size as usize, cutoff);
    eprintln!("energy above {cutoff} cycles/image: plain {e_plain:.4e}, amplified {e_amp:.4e}");
    assert!(e_amp > 10.0 * e_plain, "{e_amp} vs {e_plain}");
    // The detail is a perturbation of the data, not a different image: the low frequencies agree.
    let (lp, la) = (luminance(&plain), luminance(&amplified));
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(
        (mean(&lp) - mean(&la)).abs() < 0.1 * mean(&lp),
        "{} vs {}",
        mean(&lp),
        mean(&la)
    );
}

#[test]
fn empty_space_skipping_never_hides_the_noise() {
    // A field between 0.29 and 0.31 everywhere (data nodes, no constant ones) under a transfer function
    // transparent below 0.4: every node's range is transparent, so without amplification the image is
    // empty. With amplitude 0.5 the noise reaches past 0.4, and the skipping must widen the ranges to see it.
    let p = volume(|x, y, z| 0.3 + 0.01 * (0.7 * x + 0.3 * y + 0.5 * z).sin());
    let tf = TransferFunction::from_json(
        r#"{"points": [[0.0, 0,0,0, 0.0], [0.4, 0.2,0.5,0.9, 0.0], [0.6, 0.9,0.6,0.2, 4.0], [1.0, 1,1,1, 4.0]]}"#,
        "test",
    )
    .unwrap();
    let view = |a: Amplify| {
        let mut v = ortho_view(&*p, 32, (16.0, 16.0), 3.0, a);
        v.tf = Arc::new(gigavox::render::transfer::TfTables::new(&tf));
        v
    };
    let (plain, _) = still(p.clone(), &view(Amplify::OFF), BIG);
    assert!(plain.rgba.iter().all(|c| c[3] == 0.0));
    let (amplified, _) = still(p.clone(), &view(amplify(0.5)), BIG);
    let visible = amplified.rgba.iter().filter(|c| c[3] > 0.05).count();
    assert!(visible > 32 * 32 / 4, "{visible} of 1024 pixels visible");
}

#[test]
fn an_amplified_still_converges_to_the_same_image_with_any_pool() {
    let p = ball();
    let view = ortho_view(&*p, 48, (26.0, 17.0), 10.0, amplify(0.3));
    let (unlimited, _) = still(p.clone(), &view, BIG);
    // Three bricks: the smallest pool a still accepts.
    let mut session = common::session_with_slots(p.clone(), 3, Default::default());
    let small = session.render_still(&view, 100_000, |_| {}).unwrap();
    // The pool is smaller than the view's working set: bricks had to make room for others.
    assert!(session.cache().stats().bricks_evicted > 0);
    let small = small.image;
    assert_eq!(small.rgba, unlimited.rgba);
    assert_eq!(small.depth, unlimited.depth);
}
