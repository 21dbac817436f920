//! Pools that fit the adapter, for callers that choose pool sizes on the user's behalf (the web viewer,
//! whose adapter is whatever the browser gives).
//!
//! A pool the user sized is kept as asked: if it does not fit, the error names the limit. A default pool
//! is halved until the layout passes every limit the backend checks ([`crate::backend::check_limits`]:
//! the 3D texture edge, the buffer and binding sizes). The default node pool follows the brick pool:
//! [`TILES_PER_SLOT`] node tiles per brick slot. Every frame scans every node (usage stamps and
//! request flags are compacted on the GPU), a cost proportional to the node pool that a software
//! adapter pays in full: on SwiftShader a 96×64 frame of a small store took 3.6 s with the CLI's
//! 16 MiB node pool (1.4 M nodes) and 0.5 s with a node pool matched to a 4 MiB brick pool. A view
//! needs far fewer tiles than bricks (`gigavox render --stats` of stores and scenes here: 37 tiles for
//! 143 bricks), so four per slot leave ample room.

use gigavox::brick::BrickLayout;
use gigavox::pool::{NODE_BYTES, PoolBudget, PoolLayout};
use gigavox::tree::TreeShape;

use crate::backend::check_limits;

/// The layout of `budget` for `tree` on the backend `device` chooses (`None`: the CPU, whose 3D-texture
/// limit equals a typical GPU's so that layouts agree): what the CLI and the Python package run with
/// pools the user sized.
pub fn layout_for(
    device: Option<&crate::GpuDevice>,
    tree: &TreeShape,
    budget: PoolBudget,
) -> Result<PoolLayout, gigavox::pool::PoolError> {
    let max_edge = device.map_or(
        gigavox::pool::CPU_MAX_TEXTURE_EDGE,
        crate::GpuDevice::max_texture_edge,
    );
    PoolLayout::new(tree, budget, max_edge)
}

/// Node tiles per brick slot of a default node pool.
pub const TILES_PER_SLOT: u64 = 4;

/// Pool sizes the user asked for; `None`: choose one that fits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RequestedPools {
    pub node_pool_bytes: Option<u64>,
    pub brick_pool_bytes: Option<u64>,
}

/// The node pool that gives `brick_pool_bytes` of bricks [`TILES_PER_SLOT`] tiles per slot.
pub fn node_pool_for(tree: &TreeShape, brick_pool_bytes: u64) -> u64 {
    let slots = brick_pool_bytes / BrickLayout::new(tree.brick_size).bytes() as u64;
    slots.max(1) * TILES_PER_SLOT * tree.tile_nodes() as u64 * NODE_BYTES
}

/// The layout of `requested` pools for `tree` on a device with `limits`, a missing brick pool being
/// `default_brick_bytes`. See the module documentation; the error is one line.
pub fn fit_layout(
    tree: &TreeShape,
    requested: RequestedPools,
    default_brick_bytes: u64,
    limits: &wgpu::Limits,
) -> Result<PoolLayout, String> {
    let tile_bytes = tree.tile_nodes() as u64 * NODE_BYTES;
    let brick_bytes = BrickLayout::new(tree.brick_size).bytes() as u64;
    let layout = |node_pool_bytes: u64, brick_pool_bytes: u64| -> Result<PoolLayout, String> {
        let budget = PoolBudget {
            node_pool_bytes,
            brick_pool_bytes,
        };
        let layout = PoolLayout::new(tree, budget, limits.max_texture_dimension_3d)
            .map_err(|e| e.to_string())?;
        check_limits(&layout, limits).map_err(|e| e.to_string())?;
        Ok(layout)
    };
    let refuse = |node: u64, brick: u64, problem: String| {
        format!(
            "pools of {} (nodes) and {} (bricks) do not fit this adapter: {problem}",
            mib(node),
            mib(brick)
        )
    };
    // The brick pool first, beside the smallest node pool; then the node pool beside it (the two
    // share bindings).
    let mut brick = requested.brick_pool_bytes.unwrap_or(default_brick_bytes);
    while let Err(problem) = layout(2 * tile_bytes, brick) {
        if requested.brick_pool_bytes.is_some() || brick < 4 * brick_bytes {
            return Err(refuse(2 * tile_bytes, brick, problem));
        }
        brick /= 2;
    }
    let mut node = requested
        .node_pool_bytes
        .unwrap_or_else(|| node_pool_for(tree, brick));
    loop {
        match layout(node, brick) {
            Ok(layout) => return Ok(layout),
            Err(problem) if requested.node_pool_bytes.is_some() || node < 4 * tile_bytes => {
                return Err(refuse(node, brick, problem));
            }
            Err(_) => node /= 2,
        }
    }
}

fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / (1 << 20) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree() -> TreeShape {
        TreeShape::covering(2, 16, 128).unwrap()
    }

    #[test]
    fn default_pools_match_the_brick_pool_and_fit() {
        let limits = wgpu::Limits::default();
        let layout = fit_layout(&tree(), RequestedPools::default(), 64 << 20, &limits).unwrap();
        assert!(check_limits(&layout, &limits).is_ok());
        let bricks = (64u64 << 20) / BrickLayout::new(16).bytes() as u64;
        assert!(layout.slots() as u64 <= bricks && layout.slots() as u64 * 10 >= bricks * 9);
        assert_eq!(layout.tiles as u64, TILES_PER_SLOT * bricks);
    }

    #[test]
    fn default_pools_shrink_to_a_small_adapter() {
        let limits = wgpu::Limits {
            max_texture_dimension_3d: 128,
            max_storage_buffer_binding_size: 256 << 10,
            ..wgpu::Limits::default()
        };
        // 64 MiB of 18³ bricks (with their normals) needs a 3D texture of over 200 texels on a side,
        // and its node pool more than the 256 KiB binding.
        let tree = tree();
        let asked = PoolLayout::new(
            &tree,
            PoolBudget {
                node_pool_bytes: node_pool_for(&tree, 64 << 20),
                brick_pool_bytes: 64 << 20,
            },
            4096,
        )
        .unwrap();
        assert!(check_limits(&asked, &limits).is_err());
        let layout = fit_layout(&tree, RequestedPools::default(), 64 << 20, &limits).unwrap();
        assert!(check_limits(&layout, &limits).is_ok());
        assert!(layout.texture_extent().iter().all(|&e| e <= 256));
        assert!(
            layout.slots() > 100,
            "{} slots: shrunk by halves, not to nothing",
            layout.slots()
        );
    }

    #[test]
    fn a_pool_the_user_sized_is_kept_or_refused_naming_the_limit() {
        let limits = wgpu::Limits {
            max_storage_buffer_binding_size: 1 << 20,
            ..wgpu::Limits::default()
        };
        let asked = RequestedPools {
            node_pool_bytes: Some(8 << 20),
            brick_pool_bytes: Some(4 << 20),
        };
        let e = fit_layout(&tree(), asked, 64 << 20, &limits).unwrap_err();
        assert!(
            e.contains("max_storage_buffer_binding_size") && !e.contains('\n'),
            "{e}"
        );
        let kept = RequestedPools {
            node_pool_bytes: Some(256 << 10),
            brick_pool_bytes: None,
        };
        // A brick pool too large is refused for what it is, not for a node pool shrunk to nothing.
        let big = RequestedPools {
            node_pool_bytes: None,
            brick_pool_bytes: Some(8 << 30),
        };
        let e = fit_layout(&tree(), big, 64 << 20, &wgpu::Limits::default()).unwrap_err();
        assert!(
            e.contains("8192.0 MiB (bricks)") && e.contains("max_buffer_size"),
            "{e}"
        );
        let layout = fit_layout(&tree(), kept, 4 << 20, &limits).unwrap();
        assert_eq!(
            layout.node_pool_bytes(),
            (256 << 10) / 96 * 96,
            "as asked (whole tiles)"
        );
    }
}
