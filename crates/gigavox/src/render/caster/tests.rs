//! The caster's internals: brick lines, the skip walk's faces, and the descents `RecentDescents` reuses.

use glam::Vec3;

use super::descend::{Descent, Located};
use super::feedback::Scratch;
use super::sample::BrickLine;
use super::skip::{CellWalk, cell_face, earliest_face};
use super::*;
use crate::brick::CELL_VOXELS;
use crate::render::recent_descents::Reach;

/// A brick line's coordinates in lanes are `c0 + dc·t` as `Vec3` arithmetic computes it, bit for bit
/// (it fails if either side fuses the multiply-add), lane 3 zero.
#[test]
fn brick_line_lanes_are_its_coordinates() {
    let mut next = crate::test_random::xorshift(0x1a7e_5eed);
    let mut float = || (next() as f32 / u32::MAX as f32 - 0.5) * 80.0;
    for _ in 0..10_000 {
        let (c0, dc) = (
            Vec3::new(float(), float(), float()),
            Vec3::new(float(), float(), float()) * 0.01,
        );
        let line = BrickLine::new(c0, dc);
        let t = float().abs() * 4.0;
        let [x, y, z, w] = line.lanes_at(t).to_array();
        assert_eq!(
            [x, y, z].map(f32::to_bits),
            (c0 + dc * t).to_array().map(f32::to_bits)
        );
        assert_eq!(w, 0.0);
    }
}

/// The skip walk's cell faces: where the ray leaves cell column `k` along an axis it rises along, its
/// coordinate is the column's upper face (capped at the node's far face M + 1); along a falling axis
/// the lower face; parallel to an axis, never. And the earliest face: the node's exit wins ties, then
/// the lowest axis.
#[test]
fn cell_faces_are_where_the_line_crosses_them() {
    let brick_size = 10.0; // three cells per axis, the last one short: its face is capped
    let mut next = crate::test_random::xorshift(0xfa_ce5);
    let mut float = || next() as f32 / u32::MAX as f32;
    for _ in 0..10_000 {
        let c0 = Vec3::new(float(), float(), float()) * brick_size + Vec3::ONE;
        let mut dc = Vec3::new(float(), float(), float()) - Vec3::splat(0.5);
        let parallel_axis = (float() * 4.0) as usize;
        if parallel_axis < 3 {
            dc[parallel_axis] = 0.0;
        }
        let line = BrickLine::new(c0, dc);
        let walk = CellWalk::new(&line, brick_size);
        for a in 0..3 {
            for k in 0..3 {
                let t = cell_face(&line, &walk, a, k);
                if dc[a] == 0.0 {
                    assert_eq!(t, f32::INFINITY);
                    continue;
                }
                let lo = 1.0 + (k * CELL_VOXELS) as f32;
                let face = if dc[a] > 0.0 {
                    (lo + CELL_VOXELS as f32).min(brick_size + 1.0)
                } else {
                    lo
                };
                let at = c0[a] + dc[a] * t;
                assert!(
                    (at - face).abs() <= 1e-4 * (1.0 + t.abs() * dc[a].abs()),
                    "{at} {face}"
                );
            }
        }
    }
    assert_eq!(earliest_face([3.0, 2.0, 2.0], 5.0), (2.0, Some(1)));
    assert_eq!(earliest_face([2.0, 3.0, 4.0], 2.0), (2.0, None));
    assert_eq!(
        earliest_face([f32::INFINITY, 7.0, 6.0], 9.0),
        (6.0, Some(2))
    );
    assert_eq!(earliest_face([f32::INFINITY; 3], 9.0), (9.0, None));
}

/// What a descent found, comparable: where it ended and what it located there.
fn summary(d: &Descent) -> (Vec3, f32, u32, [u32; 2], u32, bool, bool, Vec<u32>, String) {
    let located = match d.located {
        Located::Uniform { lo, hi, exact } => format!("uniform {lo} {hi} {exact}"),
        Located::Data { fine, coarse } => {
            format!("data {} {:?}", fine.slot, coarse.map(|c| c.slot))
        }
        Located::Nothing => "nothing".into(),
    };
    (
        d.lo,
        d.size,
        d.level,
        d.targets,
        d.node,
        d.complete(),
        d.unsubdivided,
        d.path[..d.path_len].to_vec(),
        located,
    )
}

/// The claim `RecentDescents` rests on: wherever a stored descent's reach answers a point, a new
/// descent to that point ends at the same node with the same result. Points are drawn near node
/// faces (within a few margins), where rounding could send a descent elsewhere, and anywhere; the
/// tree is a converged still's, for N = 2 and N = 3, every target level, with and without noise.
#[test]
fn a_reused_descent_is_the_descent_a_new_one_makes() {
    use crate::backend::CpuBackend;
    use crate::cache::CacheConfig;
    use crate::pool::{PoolBudget, PoolLayout};
    use crate::producer::Producer;
    use crate::producer::menger::MengerSponge;
    use crate::producer::sdf::{SdfProducer, SdfShape};
    use crate::render::camera::Camera;
    use crate::render::transfer::TransferFunction;
    use crate::session::Session;
    use std::sync::Arc;

    let sphere = SdfShape::SphereShell {
        centre: [0.5; 3],
        radius: 0.35,
        thickness: 0.05,
    };
    let producers: Vec<Arc<dyn Producer>> = vec![
        Arc::new(SdfProducer::new(sphere, 2, 8, 5).expect("sphere")),
        Arc::new(MengerSponge::new(9, 4).expect("sponge")),
    ];
    let mut checked = 0usize;
    for producer in producers {
        let info = producer.info().clone();
        let layout = PoolLayout::new(
            &info.tree,
            PoolBudget::default(),
            crate::pool::CPU_MAX_TEXTURE_EDGE,
        )
        .expect("layout");
        let tf = TransferFunction::preset("sponge", 1.0).expect("preset");
        let view = View {
            camera: Camera::framing(info.world_extent()),
            width: 48,
            height: 48,
            tf: std::sync::Arc::new(TfTables::new(&tf)),
            window: Window::IDENTITY,
            settings: RenderSettings::default(),
        };
        let mut session = Session::new(
            producer.clone(),
            CpuBackend::new(info.clone(), layout),
            CacheConfig::default(),
        )
        .expect("session");
        session.render_still(&view, 64, |_| {}).expect("still");
        let pools = session.backend().pools();
        let mut cell_entries = CellEntries::default();
        begin_cell_entries(pools, &mut cell_entries);
        let frame = FrameConstants::new(pools, &info, &view, 1, &cell_entries, None);
        let depth = info.tree.depth;
        let mut unit = crate::test_random::unit_stream(0x4f6c_dd1d);
        for _ in 0..4000 {
            let target = (unit() * depth as f32) as u32;
            let noisy = unit() < 0.25;
            let p = Vec3::new(unit(), unit(), unit()) * 0.98 + Vec3::splat(0.01);
            let mut scratch = Scratch::default();
            let first = frame.descend(p, target, noisy, &mut scratch);
            let reach = Reach::new(first.lo, first.size, first.level, first.targets, noisy);
            let m = crate::render::recent_descents::margin(first.level);
            for _ in 0..8 {
                // Near a face or a corner of the node (either side), or anywhere inside.
                let mut q = first.lo + Vec3::new(unit(), unit(), unit()) * first.size;
                for a in 0..3 {
                    let pick = unit();
                    let offset = (unit() * 2.0 - 1.0) * 3.0 * m;
                    if pick < 0.3 {
                        q[a] = first.lo[a] + offset;
                    } else if pick < 0.6 {
                        q[a] = first.lo[a] + first.size + offset;
                    }
                }
                let t = target + (unit() * 3.0) as u32;
                if !reach.answers(q, t, noisy) {
                    continue;
                }
                let again = frame.descend(q, t, noisy, &mut scratch);
                assert_eq!(summary(&again), summary(&first), "{q} at target {t}");
                checked += 1;
            }
        }
    }
    assert!(checked > 5_000, "only {checked} points answered");
}

#[test]
fn nodes_visited_counts_every_level_above_where_descents_ended() {
    let mut ends = [0u64; MAX_LEVELS];
    assert!(nodes_visited(&ends).is_empty());
    ends[0] = 2;
    ends[3] = 5;
    ends[1] = 1;
    assert_eq!(nodes_visited(&ends), vec![8, 6, 5, 5]);
}
