//! # gigavox
//!
//! An implementation of GigaVoxels (Crassin, Neyret, Lefebvre, Eisemann, I3D 2009): ray-guided streaming
//! of a sparse N³-tree of mipmapped bricks. This crate holds the whole algorithm without any GPU
//! dependency — tree geometry, the node encoding shared with the GPU, bricks, producers, pools, the cache
//! manager and the CPU ray caster that is both a product backend and the test oracle.
//!
//! Data flow of a frame: [`session::Session::frame`] asks the [`cache::CacheManager`] for the pool writes
//! that are ready, the [`backend::Backend`] applies them and renders, and the rays' feedback (what they
//! used, what they missed) goes back to the cache manager, which asks the [`producer::Producer`] for the
//! missing nodes and bricks.

pub mod backend;
pub mod brick;
pub mod cache;
pub mod float_index;
pub mod mip;
pub mod node;
pub mod options;
pub mod pool;
pub mod producer;
pub mod render;
pub mod session;
pub mod stats;
#[cfg(test)]
mod test_random;
pub mod tree;
pub mod volume;
