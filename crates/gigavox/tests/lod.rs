//! Level of detail: rays descend only as far as their pixel's cone asks, so the work and the part of the
//! tree that is built follow the image, not the volume.

mod common;

use std::sync::Arc;

use common::*;
use gigavox::producer::Producer;
use gigavox::producer::menger::MengerSponge;
use gigavox::render::Shading;
use gigavox::render::transfer::TransferFunction;

fn sponge(levels: u32) -> Arc<dyn Producer> {
    Arc::new(MengerSponge::new(9, levels).unwrap())
}

#[test]
fn a_smaller_image_never_visits_finer_levels() {
    let p = sponge(6);
    let tf = TransferFunction::preset("sponge", 1.0).unwrap();
    let mut previous: Option<usize> = None;
    for size in [96u32, 48, 24, 12] {
        let view = view_of(&*p, size, size, &tf, settings(1.0, Shading::Phong));
        let r = converge(p.clone(), &view, BIG);
        let finest = r
            .last_pass
            .finest_level_visited()
            .expect("rays visit the tree");
        if let Some(prev) = previous {
            assert!(
                finest <= prev,
                "{size}px visited level {finest}, finer than the larger image's {prev}"
            );
        }
        previous = Some(finest);
    }
    assert!(previous.unwrap() < 5, "a 12-pixel image stays coarse");
}

#[test]
fn rendering_a_deep_sponge_builds_only_what_is_visible() {
    // 9·3^7 = 19683³ virtual voxels; the full tree would have 20^7 ≈ 1.3e9 data nodes.
    let p = sponge(8);
    let tf = TransferFunction::preset("sponge", 1.0).unwrap();
    let (w, h) = (64u32, 64u32);
    let view = view_of(&*p, w, h, &tf, settings(1.0, Shading::Phong));
    let r = converge(p, &view, BIG);
    assert_eq!(r.convergence, gigavox::session::Convergence::Converged);
    let nodes_built = r.cache.tiles_produced * 27;
    let bricks = r.cache.bricks_produced;
    // A pixel's cone meets O(1) nodes per level it needs; with ≤ 8 levels, 64 nodes and 16 bricks per
    // pixel is a generous bound that is still 10⁴ times smaller than the tree.
    let pixels = (w * h) as u64;
    assert!(
        nodes_built <= 64 * pixels,
        "{nodes_built} nodes for {pixels} pixels"
    );
    assert!(bricks <= 16 * pixels, "{bricks} bricks for {pixels} pixels");
    let finest = r.last_pass.finest_level_visited().unwrap();
    assert!(
        finest < 7,
        "a 64-pixel view never needs the 19683³ level (visited {finest})"
    );
}
