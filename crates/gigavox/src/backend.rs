//! The backend trait: where the pools live and who casts the rays. Everything else — the cache manager,
//! producers, camera, transfer function — is written once and drives any backend through it.

use crate::pool::{CpuPools, Feedback, PoolLayout, PoolUpdates};
use crate::render::{Image, RenderStats, View, caster};
use crate::volume::VolumeInfo;

/// What a backend returns for one frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub image: Image,
    pub feedback: Feedback,
    pub stats: RenderStats,
}

/// A renderer of the pools it holds.
///
/// Protocol per frame: [`Backend::apply`] the cache manager's updates, then [`Backend::render`]. The
/// returned feedback lists every tile and slot the rays used (each once) and every request they made
/// (each once); request state is reset for the next frame.
pub trait Backend {
    /// A short description for logs (`cpu (2 threads)`, the GPU adapter's name, …).
    fn description(&self) -> String;
    fn layout(&self) -> &PoolLayout;
    fn apply(&mut self, updates: &PoolUpdates) -> Result<(), BackendError>;
    fn render(&mut self, view: &View, frame: u32) -> Result<Frame, BackendError>;
}

/// An error a backend reports (the CPU backend has none; GPU backends lose devices and run out of memory).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BackendError(pub String);

/// The multithreaded CPU backend: pools in host memory, rays on rayon.
#[derive(Debug)]
pub struct CpuBackend {
    pools: CpuPools,
    info: VolumeInfo,
}

impl CpuBackend {
    pub fn new(info: VolumeInfo, layout: PoolLayout) -> Self {
        Self {
            pools: CpuPools::new(layout),
            info,
        }
    }

    pub fn pools(&self) -> &CpuPools {
        &self.pools
    }
}

impl Backend for CpuBackend {
    fn description(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn layout(&self) -> &PoolLayout {
        &self.pools.layout
    }

    fn apply(&mut self, updates: &PoolUpdates) -> Result<(), BackendError> {
        self.pools.apply(updates);
        Ok(())
    }

    fn render(&mut self, view: &View, frame: u32) -> Result<Frame, BackendError> {
        let (image, feedback, stats) = caster::render(&self.pools, &self.info, view, frame);
        Ok(Frame {
            image,
            feedback,
            stats,
        })
    }
}
