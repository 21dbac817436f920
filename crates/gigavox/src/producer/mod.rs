//! Producers: where bricks come from. The customisation point of GigaVoxels ("GigaSpace").
//!
//! A [`Producer`] answers two questions about any node of the full virtual tree, named by its
//! [`NodeKey`]: *what is there* ([`Producer::classify`]: empty, constant or data, and whether the node has
//! children in the full tree), and *the voxels* ([`Producer::produce_brick`]: the node's brick at its own
//! level of detail, border included). The cache manager calls both on worker threads, only for nodes that
//! rays asked for, so a producer never builds more of the tree than is seen.
//!
//! Contract (checked for every implementation by [`conformance::check`]):
//! - `classify` and `produce_brick` are deterministic and thread-safe.
//! - `Constant(v)`: every voxel of the node's brick, border included, is `v` within the producer's
//!   tolerance; the node is a leaf for the renderer. `Empty` is `Constant(0.0)`: no material. A producer
//!   may decide emptiness on the node's interior only and say so in its docs (the Menger sponge).
//! - A constant node stands for its whole subtree: its children, which the renderer never visits, are
//!   constant with the same value. A coarse brick that merely averages to one value is `Data`.
//! - Nodes beyond the real volume's dims (at their level) are `Empty`.
//! - `Data { min, max }`: `min ≤ voxel ≤ max` for every voxel of the node's brick *and of every brick
//!   below it* (its subtree), borders included. Bounds may be loose, never wrong: rays skip a node — and
//!   with it every finer level — whose whole range the transfer function makes transparent.
//! - Border voxels equal the neighbouring node's voxels at the same level, or the nearest voxel inside the
//!   volume at its edge, so neighbouring bricks agree where they meet ([`grid`] holds the one mapping).
//! - Levels form a mip pyramid: a voxel of level `l` is the box filter of the `N³` voxels of level `l+1`
//!   it covers (exactly for sampled data; procedural producers evaluate their prefiltered function at each
//!   level's resolution and say so in their docs).
//! - `terminal` is true for nodes at the finest level and for nodes the producer will not refine.
//! - [`ProduceError::Later`]: a producer whose data arrives asynchronously (a browser's `fetch`, which
//!   no thread may wait for) may answer `classify` or `produce_brick` with `Later` once it has started
//!   the reads that will let a later call succeed. It must not answer `Later` forever for a node whose
//!   reads completed. The root's class and brick are made when the cache manager starts, so they must
//!   be at hand then (fetched while the producer opened).
//! - [`Producer::produce_normals`] gives the brick's normal grid ([`crate::brick::normals`]): by default
//!   derived from the brick's own voxels; a producer that knows its field's gradient exactly (an SDF) may
//!   give that instead, on the same grid of corners, with the same encoding.
//! - [`Producer::brick_content`] (optional, default `None`): a [`ContentKey`] naming the brick's content.
//!   Two nodes with the same key have bit-identical bricks and normals, so the cache manager points both
//!   at one brick slot and produces the brick once (instances, a fractal's recurring brick). A key is a
//!   promise about voxels only: the nodes' classes and levels may differ.
//! - [`Producer::subtree_content`] (optional, default `None`): a [`ContentKey`] naming what lies *below*
//!   a node. Two nodes with the same key have identical subtrees: child by child (same index in the
//!   tile), their children have equal classes (content with its bounds, `terminal`), the same
//!   `brick_content` (both `None` or the same key), bit-identical bricks and normals (also where no
//!   brick content is named: the promise covers the voxels themselves), and again the same
//!   `subtree_content`, recursively. So the cache manager points both nodes at one node tile and
//!   produces it once (instances, a fractal's recurring subtree); the tile's nodes are asked for by one
//!   representative key (either node's children, which are interchangeable by the promise). A key is a
//!   promise about what is below only: the two nodes' own classes and bricks may differ. The key space
//!   is separate from `brick_content`'s (equal numbers name unrelated things), and the manager shares
//!   tiles between nodes of the same level only.

pub mod block_cache;
pub mod conformance;
pub mod dense;
pub mod fractal;
pub mod grid;
pub(crate) mod hash;
pub mod instance;
pub mod latency;
pub mod menger;
pub mod noise;
pub mod region;
pub mod scenes;
pub mod sdf;
pub mod slab;

use std::fmt;

use thiserror::Error;

use crate::brick::{BrickLayout, Normal, Voxel};
use crate::tree::NodeKey;
use crate::volume::VolumeInfo;

/// What a node's region holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Content {
    /// No material (normalised value 0); costs no brick, rays skip it in one step.
    Empty,
    /// One normalised value throughout, border included; costs no brick, integrated analytically.
    Constant(f32),
    /// Varying data: every normalised voxel of this node's brick and of its subtree's bricks (borders
    /// included) lies within `[min, max]`.
    Data { min: f32, max: f32 },
}

/// Names a brick's content within one producer: equal keys mean bit-identical bricks (voxels, border
/// and normals). Producers pack what determines the brick into the 128 bits exactly (no hashing), so
/// equal keys never come from different contents. [`Producer::subtree_content`] names subtrees with the
/// same type, in a key space of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ContentKey(pub u128);

/// A producer's answer for one node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeClass {
    pub content: Content,
    /// The node has no children in the full tree.
    pub terminal: bool,
}

impl NodeClass {
    pub const EMPTY: NodeClass = NodeClass {
        content: Content::Empty,
        terminal: true,
    };

    pub fn constant(value: f32) -> Self {
        Self {
            content: Content::Constant(value),
            terminal: true,
        }
    }

    pub fn data(min: f32, max: f32, terminal: bool) -> Self {
        Self {
            content: Content::Data { min, max },
            terminal,
        }
    }

    /// The single value of an empty or constant node.
    pub fn constant_value(&self) -> Option<f32> {
        match self.content {
            Content::Empty => Some(0.0),
            Content::Constant(v) => Some(v),
            Content::Data { .. } => None,
        }
    }
}

#[derive(Debug, Error)]
pub enum ProduceError {
    #[error("node {key} is outside the tree ({reason})")]
    OutOfTree { key: NodeKey, reason: String },
    #[error("brick buffer for node {key} has {got} voxels, expected {expected}")]
    BadBuffer {
        key: NodeKey,
        got: usize,
        expected: usize,
    },
    #[error("cannot read brick of node {key}: {source}")]
    Io {
        key: NodeKey,
        #[source]
        source: std::io::Error,
    },
    #[error("brick of node {key} is corrupt: {reason}")]
    Corrupt { key: NodeKey, reason: String },
    /// Not an error: what the node needs is on its way (a network read the producer has started), and
    /// a later call will answer. The cache manager treats it as deferred work, never as a failure: the
    /// node keeps its parent's data meanwhile and rays ask for it again.
    #[error("node {key} waits for {what}")]
    Later { key: NodeKey, what: String },
}

impl ProduceError {
    /// The producer is still fetching what the node needs (see [`ProduceError::Later`]).
    pub fn is_later(&self) -> bool {
        matches!(self, ProduceError::Later { .. })
    }
}

/// A source of bricks for one volume. See the module documentation for the contract.
pub trait Producer: Send + Sync + fmt::Debug {
    /// The volume this producer describes; constant for the producer's lifetime.
    fn info(&self) -> &VolumeInfo;

    /// What the region of `key` (border included) holds.
    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError>;

    /// Writes the `(M+2)³` voxels of `key`'s brick, border included, x fastest. Called for data nodes;
    /// for a constant node it must fill the constant.
    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError>;

    /// The normal grid of `key`'s brick, whose voxels `produce_brick` wrote into `brick`: the direction
    /// of the field's gradient at the brick's `(M+1)³` corners ([`crate::brick::normals`] documents the
    /// grid and its encoding). The default derives it from the voxels, which every producer may rely on;
    /// analytic producers override it with their exact gradient.
    fn produce_normals(
        &self,
        key: NodeKey,
        brick: &[Voxel],
        normals: &mut Vec<Normal>,
    ) -> Result<(), ProduceError> {
        let _ = key;
        crate::brick::normals(
            brick,
            BrickLayout::new(self.info().tree.brick_size),
            normals,
        );
        Ok(())
    }

    /// The content key of `key`'s brick, when the producer knows that other nodes share it (see the
    /// module docs). Called on the frame loop's thread for every brick request, so it must be cheap.
    /// The default, `None`, makes every brick its own.
    fn brick_content(&self, key: NodeKey) -> Option<ContentKey> {
        let _ = key;
        None
    }

    /// The sample type the voxels were normalised from, for sampled data whose coarse levels
    /// [`crate::mip::reduce`] built in that type (dense volumes, stores, arrays); `None` for procedural
    /// producers. Whoever builds levels above this producer's root (instancing) reduces the same way,
    /// so they equal the pyramid of the same data made dense.
    fn sample_type(&self) -> Option<crate::mip::DType> {
        None
    }

    /// The content key of the subtree below `key` (its children and everything under them), when the
    /// producer knows that other nodes have the same one (see the module docs). Called on the frame
    /// loop's thread for every subdivision request, so it must be cheap. The default, `None`, makes
    /// every node tile its own.
    fn subtree_content(&self, key: NodeKey) -> Option<ContentKey> {
        let _ = key;
        None
    }
}

/// Checks `key` lies inside `info`'s tree and `brick` has the right size: the shared preamble of
/// `produce_brick` implementations.
pub fn check_request(
    info: &VolumeInfo,
    key: NodeKey,
    brick_len: Option<usize>,
) -> Result<(), ProduceError> {
    let tree = info.tree;
    if key.level >= tree.depth {
        return Err(ProduceError::OutOfTree {
            key,
            reason: format!("tree has {} levels", tree.depth),
        });
    }
    let per_axis = tree.nodes_per_axis(key.level);
    if key.coords().iter().any(|&c| c as u64 >= per_axis) {
        return Err(ProduceError::OutOfTree {
            key,
            reason: format!("level has {per_axis} nodes per axis"),
        });
    }
    if let Some(got) = brick_len {
        let expected = crate::brick::BrickLayout::new(tree.brick_size).voxels();
        if got != expected {
            return Err(ProduceError::BadBuffer { key, got, expected });
        }
    }
    Ok(())
}
