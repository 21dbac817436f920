//! # gigavox-gpu
//!
//! The GigaVoxels GPU backend on wgpu: the node pool, node ranges, brick pool, timestamps and request flags
//! live on the GPU; a WGSL ray caster (a port of gigavox's CPU caster, which is its test oracle) renders
//! from them; GPU stream compaction turns the rays' stamps and request flags into compact lists, and only
//! those lists and their counts travel back to the host for the cache manager.
//!
//! A frame is a list of stages over named buffers:
//!
//! ```text
//!   apply:   tiles → node/range buffers, bricks → brick texture (partial writes), patches → node buffer
//!   render:  raycast        frame uniforms, nodes, ranges, bricks, tf → image, stamps, request flags, stats
//!            compact ×3     tile stamps == frame, slot stamps == frame, request flags ≠ 0 (taken: cleared)
//!                           = scan (per level, bottom up) → scan_add (top down) → scatter
//!            readback       image, counts and stats; then the first `count` entries of each list
//! ```
//!
//! Device acquisition ([`GpuDevice`]) is apart from GPU work: every function that records GPU work takes
//! `&wgpu::Device` and `&wgpu::Queue`. Sizes are checked against the adapter's limits before anything is
//! allocated, and device work runs inside error scopes ([`catch_device_errors`]), so a validation or
//! out-of-memory error is a [`GpuError`] rather than a panic in wgpu's default error handler.

pub mod backend;
pub mod compact;
pub mod device;
mod readback;
pub mod shaders;
pub mod uniforms;

pub use backend::{GpuBackend, UploadCounters};
pub use device::{
    AdapterPreference, BrickFormat, GpuDevice, GpuError, catch_device_errors, hardware_gpu_possible,
};
