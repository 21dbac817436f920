//! # gigavox
//!
//! An implementation of GigaVoxels (Crassin, Neyret, Lefebvre, Eisemann, I3D 2009): ray-guided streaming
//! of a sparse N³-tree of mipmapped bricks. This crate holds the whole algorithm without any GPU
//! dependency — tree geometry, the node encoding shared with the GPU, bricks, producers, pools, the cache
//! manager and the CPU ray caster that is both a product backend and the test oracle.

pub mod brick;
pub mod mip;
pub mod node;
pub mod producer;
pub mod tree;
pub mod volume;
