//! [`GpuBackend`]: gigavox's [`Backend`] with the pools in GPU memory and the rays in WGSL.
//!
//! The backend is built from parts named after what they hold: the pools on the device
//! (`pool_buffers`), the ray caster's pipeline and uniforms (`raycast`), a frame's feedback compactions
//! and their staging (`feedback`), the buffers sized by the image (`targets`); `frame` is one frame's
//! submission and read-back, `upload` what [`Backend::apply`] writes.

mod feedback;
mod frame;
mod pool_buffers;
mod raycast;
mod targets;
mod upload;

use std::sync::Arc;

use gigavox::backend::{Backend, BackendError, Frame};
use gigavox::node::Node;
use gigavox::pool::{PoolLayout, PoolUpdates};
use gigavox::render::View;
use gigavox::render::transfer::TfTables;
use gigavox::volume::VolumeInfo;

use crate::device::{BrickFormat, GpuDevice, GpuError, catch_device_errors};
use crate::readback::read_buffers;
use crate::shaders::MAX_LEVELS;
use crate::uniforms::{CompactKey, FrameUniforms, RayState};
use feedback::FrameFeedback;
use frame::InFlight;
pub use pool_buffers::check_limits;
use pool_buffers::{BindingLimit, DevicePools, PoolSizes};
use raycast::Raycast;
pub(crate) use raycast::shading_code;
use targets::ImageTargets;
pub use upload::UploadCounters;

impl From<GpuError> for BackendError {
    fn from(e: GpuError) -> Self {
        BackendError::device(e)
    }
}

/// Bytes of one ray's state between the passes of a still.
const RAY_STATE_BYTES: u64 = std::mem::size_of::<RayState>() as u64;

/// The GPU backend. See the crate documentation for the stages of a frame.
#[derive(Debug)]
pub struct GpuBackend {
    device: wgpu::Device,
    queue: wgpu::Queue,
    description: String,
    info: VolumeInfo,
    layout: PoolLayout,
    brick_format: BrickFormat,
    pools: DevicePools,
    /// The tables now in the pools' `tf`; a frame with the same `Arc` skips the upload.
    tf_uploaded: Option<Arc<TfTables>>,
    frame_uniforms: wgpu::Buffer,
    compact_key: wgpu::Buffer,
    raycast: Raycast,
    feedback: FrameFeedback,
    targets: Option<ImageTargets>,
    /// The frame submitted and not yet read back (at most one).
    in_flight: Option<InFlight>,
    max_binding: BindingLimit,
    max_workgroups: u32,
    uploads: UploadCounters,
}

impl GpuBackend {
    /// Creates the pools for `layout` on `gpu`. Fails with a typed error when the layout does not fit
    /// the device (build it with [`GpuDevice::max_texture_edge`]) or the tree is deeper than
    /// [`MAX_LEVELS`].
    pub fn new(info: VolumeInfo, layout: PoolLayout, gpu: &GpuDevice) -> Result<Self, GpuError> {
        let device = gpu.device().clone();
        let limits = device.limits();
        if info.tree.depth > MAX_LEVELS {
            return Err(GpuError::TreeTooDeep {
                depth: info.tree.depth,
                max: MAX_LEVELS,
            });
        }
        let sizes = PoolSizes::checked(&layout, &limits)?;
        // Every limit is checked: what fails from here on (out of memory, a driver refusing a
        // pipeline) is the device's to report, through the error scopes.
        catch_device_errors(&device, "creating the GPU pools", || {
            Ok(Self::create(info, layout, gpu, &sizes))
        })
    }

    /// Allocates the pools, pipeline and feedback of a layout [`GpuBackend::new`] has checked against
    /// the limits.
    fn create(info: VolumeInfo, layout: PoolLayout, gpu: &GpuDevice, sizes: &PoolSizes) -> Self {
        let device = gpu.device().clone();
        let format = gpu.brick_format();
        let pools = DevicePools::new(&device, &layout, format, sizes);
        let buffer = |label: &str, size: usize, usage: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let variant = gpu.raycast_variant();
        let frame_uniforms = buffer(
            "frame uniforms",
            std::mem::size_of::<FrameUniforms>(),
            variant.frame.usage(),
        );
        let compact_key = buffer(
            "compact key",
            std::mem::size_of::<CompactKey>(),
            wgpu::BufferUsages::UNIFORM,
        );
        let raycast = Raycast::new(&device, variant);
        let feedback = FrameFeedback::new(
            &device,
            &layout,
            &pools,
            &compact_key,
            sizes.list_staging_bytes,
        );
        Self {
            description: format!("gpu: {}", gpu.description()),
            info,
            layout,
            brick_format: format,
            pools,
            tf_uploaded: None,
            frame_uniforms,
            compact_key,
            raycast,
            feedback,
            targets: None,
            in_flight: None,
            max_binding: sizes.max_binding,
            max_workgroups: device.limits().max_compute_workgroups_per_dimension,
            uploads: UploadCounters::default(),
            queue: gpu.queue().clone(),
            device,
        }
    }
}

impl GpuBackend {
    pub fn brick_format(&self) -> BrickFormat {
        self.brick_format
    }

    /// Everything `apply` has written so far.
    pub fn uploads(&self) -> UploadCounters {
        self.uploads
    }

    /// Starts an interactive frame (`still: None`) or a still pass (`Some(restart)`) without waiting for
    /// it: the non-blocking form of [`Backend::render`] and [`Backend::render_still_pass`] for a caller
    /// that must not block (a browser's event loop). Call [`Self::collect`] on later turns until it
    /// returns the frame; until then nothing else may be submitted. [`Backend::apply`] between the two
    /// is allowed (its writes land after the frame's rays).
    pub fn submit_frame(
        &mut self,
        view: &View,
        frame: u32,
        still: Option<bool>,
    ) -> Result<(), BackendError> {
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render", || {
            self.submit(view, frame, still)
        })?)
    }

    /// The frame [`Self::submit_frame`] started, once its results are mapped; `None` while they are not
    /// (the mappings' callbacks fire during `Device::poll` natively, which this calls without waiting,
    /// and from the event loop in a browser). Never waits.
    pub fn collect(&mut self) -> Result<Option<Frame>, BackendError> {
        if self.in_flight.is_none() {
            return Ok(None);
        }
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render", || {
            self.device
                .poll(wgpu::PollType::Poll)
                .map_err(|e| GpuError::Readback(e.to_string()))?;
            self.advance()
        })?)
    }

    /// A frame is submitted and not yet collected.
    pub fn in_flight(&self) -> bool {
        self.in_flight.is_some()
    }

    /// The node pool as the device holds it (a copy and a wait: for tests and diagnostics, not frames).
    pub fn read_nodes(&self) -> Result<Vec<Node>, GpuError> {
        catch_device_errors(&self.device, "reading the node pool", || {
            let bytes = self.pools.nodes.size();
            let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("node pool staging"),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut encoder = self.device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(&self.pools.nodes, 0, &staging, 0, bytes);
            self.queue.submit([encoder.finish()]);
            let data = read_buffers(&self.device, &[(&staging, bytes)])?;
            Ok(bytemuck::pod_collect_to_vec(&data[0]))
        })
    }
}

impl Backend for GpuBackend {
    fn description(&self) -> String {
        self.description.clone()
    }

    fn layout(&self) -> &PoolLayout {
        &self.layout
    }

    /// Writes only what the updates name — whole tiles, single bricks (partial texture writes into their
    /// slot), single node words — in the order tiles, bricks, patches, and submits them together: queue
    /// writes execute in call order before any later submission, so no ray sees a pointer before its
    /// target.
    fn apply(&mut self, updates: &PoolUpdates) -> Result<(), BackendError> {
        self.check_updates(updates)?;
        if updates.is_empty() {
            return Ok(());
        }
        let device = self.device.clone();
        catch_device_errors(&device, "apply", || {
            self.write_updates(updates);
            Ok(())
        })?;
        Ok(())
    }

    fn render(&mut self, view: &View, frame: u32) -> Result<Frame, BackendError> {
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render", || {
            self.render_frame(view, frame, None)
        })?)
    }

    /// A pass of a still with resumable rays (see shaders/raycast/march.wgsl and the CPU's `caster::render_pass`).
    /// `look_ahead` is ignored: the GPU files no prefetch requests, so its stills take more passes
    /// where the pools have room to spare, and converge all the same.
    fn render_still_pass(
        &mut self,
        view: &View,
        frame: u32,
        restart: bool,
        look_ahead: bool,
    ) -> Result<Frame, BackendError> {
        let _ = look_ahead;
        let device = self.device.clone();
        Ok(catch_device_errors(&device, "render still pass", || {
            self.render_frame(view, frame, Some(restart))
        })?)
    }

    fn resumes_rays(&self) -> bool {
        true
    }
}
