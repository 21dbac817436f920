//! Finding an adapter and opening a device with the features and limits the backend needs.

use crate::shaders::{RAYCAST_STORAGE_BUFFERS, RaycastVariant};

/// Which adapters [`GpuDevice::new`] may pick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterPreference {
    /// Only a real GPU (discrete, integrated or virtual); software rasterisers such as lavapipe are refused.
    HardwareOnly,
    /// The best adapter there is, a CPU implementation (lavapipe) included.
    Any,
}

/// The texel format of the brick-pool texture, in order of preference. All three are filterable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BrickFormat {
    /// The voxels' own format (needs `TEXTURE_FORMAT_16BIT_NORM`): bricks upload unconverted.
    R16Unorm,
    /// Exact for every unorm16 value (needs `FLOAT32_FILTERABLE`); twice the memory.
    R32Float,
    /// Always available; 11-bit mantissa, so values lose precision above 1/2048.
    R16Float,
}

impl BrickFormat {
    pub fn texture_format(self) -> wgpu::TextureFormat {
        match self {
            BrickFormat::R16Unorm => wgpu::TextureFormat::R16Unorm,
            BrickFormat::R32Float => wgpu::TextureFormat::R32Float,
            BrickFormat::R16Float => wgpu::TextureFormat::R16Float,
        }
    }

    pub fn bytes_per_voxel(self) -> u32 {
        match self {
            BrickFormat::R32Float => 4,
            BrickFormat::R16Unorm | BrickFormat::R16Float => 2,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter matches {preference:?} (adapters found: {found:?})")]
    NoAdapter {
        preference: AdapterPreference,
        found: Vec<String>,
    },
    #[error("adapter {adapter} refused the device: {source}")]
    RequestDevice {
        adapter: String,
        #[source]
        source: wgpu::RequestDeviceError,
    },
    #[error("adapter {adapter} allows {have} {what}; the ray caster needs {need}")]
    MissingLimit {
        adapter: String,
        what: &'static str,
        need: u64,
        have: u64,
    },
    #[error("{what} needs {bytes} bytes but the device's {limit_name} is {limit}")]
    BufferTooLarge {
        what: &'static str,
        bytes: u64,
        /// The `wgpu::Limits` field (or format limit) that the size exceeds.
        limit_name: &'static str,
        limit: u64,
    },
    #[error(
        "brick pool texture of {extent:?} texels exceeds the device's max_texture_dimension_3d of {limit}; build the PoolLayout with GpuDevice::max_texture_edge()"
    )]
    BrickPoolTooLarge { extent: [u32; 3], limit: u32 },
    #[error(
        "a {width}x{height} image needs {workgroups} workgroups along one axis but the device's max_compute_workgroups_per_dimension is {limit}"
    )]
    ImageTooLarge {
        width: u32,
        height: u32,
        workgroups: u32,
        limit: u32,
    },
    #[error("tree of depth {depth} has more levels than the GPU ray caster's {max}")]
    TreeTooDeep { depth: u32, max: u32 },
    #[error("{0}")]
    BadView(#[from] gigavox::render::camera::CameraError),
    #[error("pool update out of range: {0}")]
    BadUpdate(String),
    #[error("reading results back from the GPU failed: {0}")]
    Readback(String),
    #[error("GPU {kind} error during {during}: {description}")]
    Device {
        /// What the backend was doing (`apply`, `render`, …).
        during: &'static str,
        /// `validation`, `out-of-memory` or `internal`.
        kind: &'static str,
        description: String,
    },
}

impl GpuError {
    fn device(during: &'static str, error: wgpu::Error) -> Self {
        let (kind, description) = match &error {
            wgpu::Error::OutOfMemory { .. } => ("out-of-memory", error.to_string()),
            wgpu::Error::Validation { description, .. } => ("validation", description.clone()),
            wgpu::Error::Internal { description, .. } => ("internal", description.clone()),
        };
        // wgpu's descriptions span several indented lines ("Caused by: …"): one line reads better in a
        // log and in a CLI's single error line.
        let description = description
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join(" ");
        GpuError::Device {
            during,
            kind,
            description,
        }
    }
}

/// Runs `work` inside validation, out-of-memory and internal error scopes and turns the first error the
/// device reports into [`GpuError::Device`]. Without the scopes wgpu hands such errors to the device's
/// uncaptured-error handler, which panics by default; with them a failed frame is an ordinary `Err`.
///
/// A device error takes precedence over `work`'s own result: work that touches an invalid resource
/// tends to fail later for a secondary reason (a map callback error, say), and the device's error is the
/// cause. Scopes are per thread in wgpu, so `work` must record and submit on the calling thread.
///
/// On the web the scopes' promises resolve only after the calling task returns, and nothing may wait for
/// them: their errors are kept and returned by the next call instead (one frame late, still an `Err`).
pub fn catch_device_errors<T>(
    device: &wgpu::Device,
    during: &'static str,
    work: impl FnOnce() -> Result<T, GpuError>,
) -> Result<T, GpuError> {
    #[cfg(target_arch = "wasm32")]
    if let Some(late) = late_errors::take() {
        return Err(late);
    }
    let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
    let out_of_memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let result = work();
    // Scopes pop innermost first; each pop takes effect at once, so the futures may resolve afterwards.
    let pending = [validation.pop(), out_of_memory.pop(), internal.pop()];
    #[cfg(target_arch = "wasm32")]
    {
        // An earlier call's device error is the likelier cause of a failure here (a map callback's).
        if result.is_err()
            && let Some(late) = late_errors::take()
        {
            return Err(late);
        }
        for future in pending {
            wasm_bindgen_futures::spawn_local(async move {
                if let Some(error) = future.await {
                    late_errors::keep(GpuError::device(during, error));
                }
            });
        }
        result
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        let mut first = None;
        for future in pending {
            if let Some(error) = pollster::block_on(future) {
                first.get_or_insert(error);
            }
        }
        match first {
            Some(error) => Err(GpuError::device(during, error)),
            None => result,
        }
    }
}

/// Device errors whose scopes resolved after their call returned (the web: one thread, no waiting).
#[cfg(target_arch = "wasm32")]
mod late_errors {
    use std::cell::RefCell;

    use super::GpuError;

    thread_local! {
        static FIRST: RefCell<Option<GpuError>> = const { RefCell::new(None) };
    }

    /// Keeps the first error until it is taken.
    pub(super) fn keep(error: GpuError) {
        FIRST.with(|f| {
            f.borrow_mut().get_or_insert(error);
        });
    }

    pub(super) fn take() -> Option<GpuError> {
        FIRST.with(|f| f.borrow_mut().take())
    }
}

/// The features and limits the backend asks of `adapter`: the adapter's own limits (the defaults cap
/// 3D textures at 2048 and storage bindings at 128 MiB) and the best filterable brick format. Shared by
/// [`GpuDevice::new`] and callers that open the device themselves (the web viewer lets eframe open it
/// with this descriptor, asynchronously, and then takes it with [`GpuDevice::from_parts`]).
pub fn device_descriptor(
    adapter: &wgpu::Adapter,
) -> Result<(wgpu::DeviceDescriptor<'static>, BrickFormat), GpuError> {
    let info = adapter.get_info();
    let (brick_format, required_features) = brick_format_for(adapter.features());
    let limits = adapter.limits();
    if limits.max_storage_buffers_per_shader_stage < RAYCAST_STORAGE_BUFFERS {
        return Err(GpuError::MissingLimit {
            adapter: info.name.clone(),
            what: "storage buffers per shader stage",
            need: RAYCAST_STORAGE_BUFFERS as u64,
            have: limits.max_storage_buffers_per_shader_stage as u64,
        });
    }
    Ok((
        wgpu::DeviceDescriptor {
            label: Some("gigavox"),
            required_features,
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        },
        brick_format,
    ))
}

/// The best filterable brick format `features` allow, and the feature it needs.
fn brick_format_for(features: wgpu::Features) -> (BrickFormat, wgpu::Features) {
    if features.contains(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM) {
        (
            BrickFormat::R16Unorm,
            wgpu::Features::TEXTURE_FORMAT_16BIT_NORM,
        )
    } else if features.contains(wgpu::Features::FLOAT32_FILTERABLE) {
        (BrickFormat::R32Float, wgpu::Features::FLOAT32_FILTERABLE)
    } else {
        (BrickFormat::R16Float, wgpu::Features::empty())
    }
}

/// An opened GPU: device, queue and what the backend learned about the adapter.
#[derive(Debug)]
pub struct GpuDevice {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    brick_format: BrickFormat,
    raycast_variant: RaycastVariant,
}

/// Best first: real GPUs, then anything else, CPU implementations last.
fn rank(info: &wgpu::AdapterInfo) -> u32 {
    match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl GpuDevice {
    /// Opens the best adapter allowed by `preference` on the primary backends (Vulkan, Metal, DX12),
    /// requesting the adapter's own limits (the defaults cap 3D textures at 2048 and storage bindings at
    /// 128 MiB) and the best filterable brick format.
    pub fn new(preference: AdapterPreference) -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::PRIMARY));
        let found: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        adapters.retain(|a| {
            preference == AdapterPreference::Any
                || a.get_info().device_type != wgpu::DeviceType::Cpu
        });
        adapters.sort_by_key(|a| rank(&a.get_info()));
        let adapter = adapters
            .into_iter()
            .next()
            .ok_or(GpuError::NoAdapter { preference, found })?;
        let info = adapter.get_info();
        let (descriptor, brick_format) = device_descriptor(&adapter)?;
        let (device, queue) =
            pollster::block_on(adapter.request_device(&descriptor)).map_err(|source| {
                GpuError::RequestDevice {
                    adapter: info.name.clone(),
                    source,
                }
            })?;
        let raycast_variant = RaycastVariant::for_adapter(&info, &device.limits());
        Ok(Self {
            device,
            queue,
            info,
            brick_format,
            raycast_variant,
        })
    }

    /// Opens the adapter `backends` offer first (the web: `Backends::BROWSER_WEBGPU`, whose only
    /// adapter is the browser's), without blocking: the web viewer awaits it before its UI starts. The
    /// device is the ray caster's own, apart from the one that draws the page (a lost canvas device,
    /// as in headless browsers, leaves it working).
    pub async fn open_async(backends: wgpu::Backends) -> Result<Self, GpuError> {
        let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        descriptor.backends = backends;
        let instance = wgpu::Instance::new(descriptor);
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::NoAdapter {
                preference: AdapterPreference::Any,
                found: vec![e.to_string()],
            })?;
        let info = adapter.get_info();
        let (descriptor, _) = device_descriptor(&adapter)?;
        let (device, queue) = adapter
            .request_device(&descriptor)
            .await
            .map_err(|source| GpuError::RequestDevice {
                adapter: info.name.clone(),
                source,
            })?;
        Ok(Self::from_parts(info, device, queue))
    }

    /// A device opened elsewhere (by eframe, say) with [`device_descriptor`]'s descriptor; the brick
    /// format is the best the device's features allow.
    /// On the web a lost device and errors outside any scope become the next call's error (see
    /// [`catch_device_errors`]).
    pub fn from_parts(info: wgpu::AdapterInfo, device: wgpu::Device, queue: wgpu::Queue) -> Self {
        let (brick_format, _) = brick_format_for(device.features());
        #[cfg(target_arch = "wasm32")]
        {
            device.set_device_lost_callback(|reason, message| {
                late_errors::keep(GpuError::Device {
                    during: "running",
                    kind: "device lost",
                    description: format!("{reason:?}: {message}"),
                })
            });
            device.on_uncaptured_error(std::sync::Arc::new(|error| {
                late_errors::keep(GpuError::device("running", error))
            }));
        }
        let raycast_variant = RaycastVariant::for_adapter(&info, &device.limits());
        Self {
            device,
            queue,
            info,
            brick_format,
            raycast_variant,
        }
    }

    pub fn adapter_name(&self) -> &str {
        &self.info.name
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    pub fn brick_format(&self) -> BrickFormat {
        self.brick_format
    }

    /// How the ray caster is built on this device.
    pub fn raycast_variant(&self) -> RaycastVariant {
        self.raycast_variant
    }

    /// The device with its backends building the ray caster as `variant` says instead (for
    /// measurements: `examples/dispatch_memory.rs` shows lavapipe's growth with a uniform buffer). A
    /// storage frame binding needs one storage buffer more than the device may allow.
    pub fn with_raycast_variant(mut self, variant: RaycastVariant) -> Self {
        self.raycast_variant = variant;
        self
    }

    /// The largest 3D texture edge in texels: pass it to `PoolLayout::new` so the brick pool fits.
    pub fn max_texture_edge(&self) -> u32 {
        self.device.limits().max_texture_dimension_3d
    }

    /// `name (backend, device type)`, for logs.
    pub fn description(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }
}

/// Where a user asks the rays to be cast (`--backend`, `Renderer(backend=...)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU if there is one, else the CPU.
    Auto,
    /// Any GPU adapter, software ones (lavapipe) included; an error if there is none.
    Gpu,
    /// The CPU ray caster.
    Cpu,
}

impl BackendChoice {
    /// The GPU this choice renders on, or `None` for the CPU. `Auto` probes only where a hardware GPU
    /// could exist ([`hardware_gpu_possible`]: elsewhere the probe would load every Vulkan driver,
    /// lavapipe included, which `Auto` refuses anyway) and falls back to the CPU when none opens; `Gpu`
    /// fails when no adapter opens.
    pub fn open(self) -> Result<Option<GpuDevice>, GpuError> {
        match self {
            BackendChoice::Cpu => Ok(None),
            BackendChoice::Auto if hardware_gpu_possible() => {
                Ok(GpuDevice::new(AdapterPreference::HardwareOnly).ok())
            }
            BackendChoice::Auto => Ok(None),
            BackendChoice::Gpu => GpuDevice::new(AdapterPreference::Any).map(Some),
        }
    }
}

/// Whether this machine may have a hardware GPU, without loading any driver: on Linux a GPU shows as a
/// device node — a DRM render node (`/dev/dri/renderD*`: AMD, Intel, virtio, Mesa's drivers), an NVIDIA
/// device (`/dev/nvidia*`) or WSL's `/dev/dxg` — so without one, `backend auto` (CLI and Python) is the
/// CPU and probing for [`AdapterPreference::HardwareOnly`] is skipped. Elsewhere only the probe can tell.
pub fn hardware_gpu_possible() -> bool {
    if !cfg!(target_os = "linux") {
        return true;
    }
    let any_named = |dir: &str, prefix: &str| {
        std::fs::read_dir(dir).is_ok_and(|entries| {
            entries
                .flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with(prefix))
        })
    };
    std::path::Path::new("/dev/dxg").exists()
        || any_named("/dev/dri", "renderD")
        || any_named("/dev", "nvidia")
}
