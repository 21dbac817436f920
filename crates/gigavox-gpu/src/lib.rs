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
//!   apply:   tiles → node/range buffers, bricks → brick texture (partial writes) + their macro-cell
//!            ranges → cell buffer, patches → node buffer
//!   render:  raycast        frame uniforms, nodes, ranges, bricks, cells, tf → image, stamps, request
//!                           flags, stats
//!            compact ×3     tile stamps == frame, slot stamps == frame, request flags ≠ 0 (taken: cleared)
//!                           = scan (per level, bottom up) → scan_add (top down) → scatter
//!            readback       image, counts and stats; then the first `count` entries of each list
//!   still:   raycast        + ray states (resumed, saved), first-pixel records of the stopped rays' needs
//!            compact ×3     as above, then gather ×3: each listed entry's first pixel (record reset)
//!            readback       as above, plus the keys; the host sorts each list by them (ray order)
//! ```
//!
//! A still pass ([`gigavox::backend::Backend::render_still_pass`]) resumes each unfinished ray where it
//! stopped, as the CPU caster's still passes do: rays stop before sampling where data is not all resident
//! and never use coarser stand-ins, and filter bricks in software (slot-independent), so a converged still
//! is the same image bit for bit whatever the pools. Look-ahead (prefetch) is not implemented on the GPU.
//!
//! Device acquisition ([`GpuDevice`]) is apart from GPU work: every function that records GPU work takes
//! `&wgpu::Device` and `&wgpu::Queue`. Sizes are checked against the adapter's limits before anything is
//! allocated, and device work runs inside error scopes ([`catch_device_errors`]), so a validation or
//! out-of-memory error is a [`GpuError`] rather than a panic in wgpu's default error handler.

pub mod backend;
pub mod compact;
pub mod device;
pub mod pools;
mod readback;
pub mod shaders;
pub mod uniforms;

pub use backend::{GpuBackend, UploadCounters};
pub use device::{
    AdapterPreference, BackendChoice, BrickFormat, GpuDevice, GpuError, catch_device_errors,
    device_descriptor, hardware_gpu_possible,
};
