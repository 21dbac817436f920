//! The backend trait: where the pools live and who casts the rays. Everything else — the cache manager,
//! producers, camera, transfer function — is written once and drives any backend through it.

use crate::pool::{CpuPools, Feedback, PoolLayout, PoolUpdates};
use crate::render::caster::CasterTables;
use crate::render::caster::RayState;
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
    /// An interactive frame: every ray from the eye, the finest resident ancestor where data is missing.
    fn render(&mut self, view: &View, frame: u32) -> Result<Frame, BackendError>;
    /// One pass of a still ([`caster::render_pass`] on the CPU): `restart` begins a new still, every ray
    /// from the eye; later passes continue only the rays that stopped at data not resident, from where
    /// they stopped, and `RenderStats::rays_stopped` says how many stopped again. `look_ahead` lets
    /// stopped rays report what they will want further along as prefetch requests.
    ///
    /// Required, with no default: a wrapper (an interruptible or instrumented backend) that forgot to
    /// forward it would silently turn exact stills into interactive frames that show coarser data
    /// wherever the pools are small. A backend whose rays cannot resume renders [`Backend::render`]
    /// here and answers `false` in [`Backend::resumes_rays`].
    fn render_still_pass(
        &mut self,
        view: &View,
        frame: u32,
        restart: bool,
        look_ahead: bool,
    ) -> Result<Frame, BackendError>;

    /// Whether [`Backend::render_still_pass`] resumes rays (stills exact under any pool that passes
    /// [`crate::pool::PoolLayout::check_still_minimum`]).
    fn resumes_rays(&self) -> bool;
}

/// An error a backend reports (the CPU backend has none; GPU backends lose devices and run out of memory).
/// The backend's own error travels as the source, so a caller can still tell what failed
/// (`downcast_ref` on [`BackendError::Device`]'s error).
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The device failed: lost, out of memory, a validation error, a mapping that never came back.
    #[error(transparent)]
    Device(Box<dyn std::error::Error + Send + Sync>),
    /// The caller asked the render to stop (a front end's interrupt): not a failure of the device.
    #[error("interrupted")]
    Interrupted,
}

impl BackendError {
    /// A device error from any error type.
    pub fn device(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Device(Box::new(e))
    }
}

/// The multithreaded CPU backend: pools in host memory, rays on rayon.
#[derive(Debug)]
pub struct CpuBackend {
    pools: CpuPools,
    info: VolumeInfo,
    /// The current still's rays, one per pixel, between passes.
    still_rays: Vec<RayState>,
    /// What the caster keeps between renders: the bricks' cells as transfer-function entries and the
    /// light cache ([`CasterTables`]).
    tables: CasterTables,
}

impl CpuBackend {
    pub fn new(info: VolumeInfo, layout: PoolLayout) -> Self {
        Self {
            pools: CpuPools::new(layout),
            info,
            still_rays: Vec::new(),
            tables: CasterTables::default(),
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
        // A slot that receives another brick loses the light traced for the one before.
        for brick in &updates.bricks {
            let slot = self.pools.layout.slot_index(brick.slot) as usize;
            self.tables.light.forget(slot);
        }
        self.pools.apply(updates);
        Ok(())
    }

    fn render(&mut self, view: &View, frame: u32) -> Result<Frame, BackendError> {
        let (image, feedback, stats) =
            caster::render(&self.pools, &mut self.tables, &self.info, view, frame);
        Ok(Frame {
            image,
            feedback,
            stats,
        })
    }

    fn resumes_rays(&self) -> bool {
        true
    }

    fn render_still_pass(
        &mut self,
        view: &View,
        frame: u32,
        restart: bool,
        look_ahead: bool,
    ) -> Result<Frame, BackendError> {
        let pixels = view.width as usize * view.height as usize;
        if restart || self.still_rays.len() != pixels {
            self.still_rays.clear();
            self.still_rays.resize(pixels, RayState::default());
        }
        let (image, feedback, stats) = caster::render_pass(
            &self.pools,
            &mut self.tables,
            &self.info,
            view,
            frame,
            &mut self.still_rays,
            look_ahead,
        );
        Ok(Frame {
            image,
            feedback,
            stats,
        })
    }
}
