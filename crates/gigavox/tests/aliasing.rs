//! Aliasing: data much finer than the pixels, rendered with the default still settings (the level-of-detail
//! rule plus supersampling), must look like the same view rendered at 4× the resolution and box-filtered
//! down — the filtered image a GigaVoxels renderer promises — not like a point-sampled one.

mod common;

use std::sync::Arc;

use common::converge;
use gigavox::pool::PoolBudget;
use gigavox::producer::Producer;
use gigavox::producer::menger::MengerSponge;
use gigavox::render::camera::Camera;
use gigavox::render::subpixel::DEFAULT_STILL_SPP;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{Image, RenderSettings, View};
use glam::Vec3;

const POOLS: PoolBudget = PoolBudget {
    node_pool_bytes: 64 << 20,
    brick_pool_bytes: 1 << 30,
};

fn sponge_view(p: &dyn Producer, size: u32, spp: u32) -> View {
    let extent = p.info().world_extent();
    let tf = TransferFunction::preset("sponge", extent.max_element()).unwrap();
    View {
        camera: Camera::framing_from(extent, Vec3::new(0.42, 0.33, 1.0)),
        width: size,
        height: size,
        tf: Arc::new(TfTables::new(&tf)),
        window: Window::IDENTITY,
        settings: RenderSettings {
            spp,
            ..Default::default()
        },
    }
}

/// Premultiplied RGB of `image` box-filtered by `k × k`.
fn downsample(image: &Image, k: u32) -> Vec<[f32; 3]> {
    let (w, h) = (image.width / k, image.height / k);
    let mut out = vec![[0.0f32; 3]; (w * h) as usize];
    for y in 0..image.height {
        for x in 0..image.width {
            let p = image.rgba[(y * image.width + x) as usize];
            let o = &mut out[((y / k) * w + x / k) as usize];
            for c in 0..3 {
                o[c] += p[c] / (k * k) as f32;
            }
        }
    }
    out
}

fn luminance(rgb: &[[f32; 3]]) -> Vec<f32> {
    rgb.iter()
        .map(|c| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2])
        .collect()
}

/// Mean |discrete Laplacian| of a `size²` luminance image: its high-frequency energy.
fn high_frequency(l: &[f32], size: usize) -> f32 {
    let mut sum = 0.0;
    for y in 1..size - 1 {
        for x in 1..size - 1 {
            let i = y * size + x;
            sum += (4.0 * l[i] - l[i - 1] - l[i + 1] - l[i - size] - l[i + size]).abs();
        }
    }
    sum / ((size - 2) * (size - 2)) as f32
}

#[test]
fn a_sponge_finer_than_the_pixels_renders_like_its_supersampled_reference() {
    // 729³ voxels at 128²: about 6 voxels per pixel.
    let p: Arc<dyn Producer> = Arc::new(MengerSponge::new(27, 4).unwrap());
    let size = 128u32;
    let still = converge(p.clone(), &sponge_view(&*p, size, DEFAULT_STILL_SPP), POOLS);
    let reference = converge(p.clone(), &sponge_view(&*p, size * 4, 1), POOLS);
    let test: Vec<[f32; 3]> = downsample(&still.image, 1);
    let reference = downsample(&reference.image, 4);
    let ratio = high_frequency(&luminance(&test), size as usize)
        / high_frequency(&luminance(&reference), size as usize);
    let mean_diff = test
        .iter()
        .zip(&reference)
        .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).abs()).sum::<f32>() / 3.0)
        .sum::<f32>()
        / test.len() as f32
        * 255.0;
    eprintln!("high-frequency ratio {ratio:.3}, mean difference {mean_diff:.2}/255");
    // One ray per pixel at the old rule (the fine level down to a third of a pixel, normals differentiated
    // per sample) measured 3.2× and 17/255 on this view; the level-of-detail rule and supersampling 1.3×
    // and 12/255. The rest was shading: a coarse level's normal field shaded as one sharp surface, where
    // the reference averages the shading of its detail. With the normals' coherence
    // (render::shading) 0.80× and 5.1/255: neither sharper nor much blurrier than the reference.
    assert!(
        (0.5..1.5).contains(&ratio),
        "high-frequency energy {ratio:.2}× the reference's"
    );
    assert!(mean_diff < 6.0, "mean difference {mean_diff:.2}/255");
}
