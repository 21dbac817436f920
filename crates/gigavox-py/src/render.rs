//! `gigavox.Renderer`: one volume, one backend, one session (its pools persist between calls, so
//! `frame()` after `frame()` streams like the interactive viewer), and the view built from Python
//! arguments the way `gigavox render` builds it from flags.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use gigavox::backend::{Backend, BackendError, CpuBackend};
use gigavox::brick::Voxel;
use gigavox::cache::{CacheConfig, FrameBudget, ProductionMode};
use gigavox::options::{self, LightSpec, MAX_IMAGE_EDGE, MAX_SPP, Naming, ViewOptions};
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::{NodeClass, ProduceError, Producer};
use gigavox::render::camera::Camera;
use gigavox::render::transfer::{ControlPoint, TfTables, TransferFunction};
use gigavox::render::{Image, Shading, View};
use gigavox::session::{Convergence, FrameReport, Session, SessionError, StillResult};
use gigavox::stats::{StillStats as Stats, bytes_read_so_far, depth_range};
use gigavox::tree::NodeKey;
use gigavox::volume::VolumeInfo;
use gigavox_gpu::{BackendChoice, GpuBackend, GpuDevice};
use glam::Vec3;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyString};

use crate::errors::{Failure, argument};
use crate::interrupt;
use crate::session_slot::SessionSlot;
use crate::volume::Volume;

/// A producer that stops producing once `stop` is set: classification answers `Empty` and bricks are
/// zeros, so an interrupted still ends within a pass. The session is discarded afterwards.
#[derive(Debug)]
struct Stoppable {
    inner: Arc<dyn Producer>,
    stop: Arc<AtomicBool>,
}

impl Producer for Stoppable {
    fn info(&self) -> &VolumeInfo {
        self.inner.info()
    }
    fn classify(&self, key: NodeKey) -> Result<NodeClass, ProduceError> {
        if self.stop.load(Ordering::SeqCst) {
            return Ok(NodeClass::EMPTY);
        }
        self.inner.classify(key)
    }
    fn produce_brick(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<(), ProduceError> {
        if self.stop.load(Ordering::SeqCst) {
            brick.fill(0);
            return Ok(());
        }
        self.inner.produce_brick(key, brick)
    }
    fn produce_normals(
        &self,
        key: NodeKey,
        brick: &[Voxel],
        normals: &mut Vec<gigavox::brick::Normal>,
    ) -> Result<(), ProduceError> {
        self.inner.produce_normals(key, brick, normals)
    }
}

/// A backend that refuses to render once `stop` is set, so an interrupted still ends at the next pass
/// (the session then reports a backend error, which the interrupt replaces).
#[derive(Debug)]
struct Interruptible<B> {
    inner: B,
    stop: Arc<AtomicBool>,
}

impl<B> Interruptible<B> {
    fn not_stopped(&self) -> Result<(), BackendError> {
        if self.stop.load(Ordering::SeqCst) {
            return Err(BackendError::Interrupted);
        }
        Ok(())
    }
}

impl<B: Backend> Backend for Interruptible<B> {
    fn description(&self) -> String {
        self.inner.description()
    }
    fn layout(&self) -> &PoolLayout {
        self.inner.layout()
    }
    fn apply(&mut self, updates: &gigavox::pool::PoolUpdates) -> Result<(), BackendError> {
        self.inner.apply(updates)
    }
    fn render(&mut self, view: &View, frame: u32) -> Result<gigavox::backend::Frame, BackendError> {
        self.not_stopped()?;
        self.inner.render(view, frame)
    }
    fn render_still_pass(
        &mut self,
        view: &View,
        frame: u32,
        restart: bool,
        look_ahead: bool,
    ) -> Result<gigavox::backend::Frame, BackendError> {
        self.not_stopped()?;
        self.inner
            .render_still_pass(view, frame, restart, look_ahead)
    }
    fn resumes_rays(&self) -> bool {
        self.inner.resumes_rays()
    }
}

#[derive(Debug)]
enum AnySession {
    Cpu(Box<Session<Interruptible<CpuBackend>>>),
    Gpu(Box<Session<Interruptible<GpuBackend>>>),
}

macro_rules! with_session {
    ($s:expr, $v:ident => $body:expr) => {
        match $s {
            AnySession::Cpu($v) => {
                let $v = &mut **$v;
                $body
            }
            AnySession::Gpu($v) => {
                let $v = &mut **$v;
                $body
            }
        }
    };
}

/// Renders a volume on the CPU or a GPU.
#[pyclass(module = "gigavox._gigavox")]
#[derive(Debug)]
pub struct Renderer {
    volume: Volume,
    budget: PoolBudget,
    device: Option<Arc<GpuDevice>>,
    description: String,
    session: SessionSlot<AnySession>,
    stop: Arc<AtomicBool>,
    stats: Mutex<Option<String>>,
}

/// Everything `render`/`frame` take, resolved.
struct Request {
    view: View,
    max_passes: u32,
}

impl Renderer {
    /// The pools' layout for this renderer's budget and device (checked when the renderer is made).
    fn layout(&self) -> Result<PoolLayout, Failure> {
        gigavox_gpu::pools::layout_for(
            self.device.as_deref(),
            &self.volume.producer.info().tree,
            self.budget,
        )
        .map_err(|e| Failure::argument(e.to_string()))
    }

    fn new_session(&self) -> Result<AnySession, Failure> {
        let producer: Arc<dyn Producer> = Arc::new(Stoppable {
            inner: self.volume.producer.clone(),
            stop: self.stop.clone(),
        });
        let info = producer.info().clone();
        let layout = self.layout()?;
        let config = CacheConfig {
            budget: FrameBudget::UNLIMITED,
            mode: ProductionMode::Deterministic,
        };
        Ok(match &self.device {
            Some(device) => {
                let backend = GpuBackend::new(info, layout, device)
                    .map_err(|e| Failure::internal(e.to_string()))?;
                let backend = Interruptible {
                    inner: backend,
                    stop: self.stop.clone(),
                };
                AnySession::Gpu(Box::new(
                    Session::new(producer, backend, config).map_err(session_failure)?,
                ))
            }
            None => {
                let backend = Interruptible {
                    inner: CpuBackend::new(info, layout),
                    stop: self.stop.clone(),
                };
                AnySession::Cpu(Box::new(
                    Session::new(producer, backend, config).map_err(session_failure)?,
                ))
            }
        })
    }

    /// Runs `work` on this renderer's session (created on first use, discarded after an interrupt or
    /// an error) without the GIL, then re-raises a read error of a lazy volume. Calls from several
    /// threads take turns ([`SessionSlot`]).
    fn with_session<R: Send>(
        &self,
        py: Python<'_>,
        work: impl FnOnce(&mut AnySession) -> Result<R, Failure> + Send,
    ) -> PyResult<R> {
        let mut lease = self.session.take(py)?;
        let slot = &mut lease.session;
        self.stop.store(false, Ordering::SeqCst);
        let result = interrupt::run(
            py,
            &self.stop,
            || -> Result<R, Failure> {
                if slot.is_none() {
                    *slot = Some(self.new_session()?);
                }
                let session = slot
                    .as_mut()
                    .ok_or_else(|| Failure::internal("no session"))?;
                work(session)
            },
            |_| Ok(()),
        );
        let failed = !matches!(result, Ok(Ok(_)));
        if failed || self.stop.load(Ordering::SeqCst) {
            // Interrupted (classifications were cut short) or failed: start afresh next time.
            lease.session = None;
            self.stop.store(false, Ordering::SeqCst);
        }
        if let Some(lazy) = &self.volume.lazy
            && let Some(e) = lazy.take_error()
        {
            lease.session = None;
            return Err(e);
        }
        Ok(result??)
    }
}

/// A transfer function given as Python control points `[[value, r, g, b, extinction], ...]`; `None`
/// for a preset or file name (which [`options::build_view`] resolves, as for the CLI).
fn tf_points(
    spec: Option<&Bound<'_, PyAny>>,
) -> PyResult<(Option<String>, Option<TransferFunction>)> {
    let bad = |e: String| PyErr::from(Failure::argument(e));
    match spec {
        None => Ok((None, None)),
        Some(s) if s.is_instance_of::<PyString>() => Ok((Some(s.extract::<String>()?), None)),
        Some(points) => {
            let points: Vec<Vec<f32>> = points.extract().map_err(|_| {
                bad("tf must be a preset name, a JSON file or a list of [value, r, g, b, extinction] points".into())
            })?;
            let mut cps = Vec::with_capacity(points.len());
            for p in &points {
                let &[value, r, g, b, extinction] = p.as_slice() else {
                    return Err(bad(format!(
                        "a transfer function point is [value, r, g, b, extinction], got {p:?}"
                    )));
                };
                cps.push(ControlPoint {
                    value,
                    rgb: [r, g, b],
                    extinction,
                });
            }
            Ok((
                None,
                Some(TransferFunction::new(cps).map_err(|e| bad(e.to_string()))?),
            ))
        }
    }
}

/// A `(eye, target, up, fov, ortho)` tuple, or `None` for the volume's default camera.
type CameraArg = Option<([f32; 3], [f32; 3], [f32; 3], f32, Option<f32>)>;

/// The keywords of `shading="scatter"`'s light as the wrapper passes them: `light` as floats (three for
/// a direction, six with a colour; `None`: from over the viewer's shoulder), `shadow_cone` in degrees
/// (`None`: no shadows). Their ranges are [`ViewOptions::validate`]'s.
#[derive(Debug, Clone)]
struct LightArgs {
    light: Option<Vec<f32>>,
    ambient: f32,
    phase: f32,
    emission: f32,
    shadow_cone: Option<f32>,
}

impl LightArgs {
    /// Writes these into `o`; only the light's shape is checked here.
    fn apply(self, o: &mut ViewOptions) -> PyResult<()> {
        o.light = match self.light.as_deref() {
            None => None,
            Some(&[x, y, z]) => Some(LightSpec {
                direction: Vec3::new(x, y, z),
                radiance: [1.0; 3],
            }),
            Some(&[x, y, z, r, g, b]) => Some(LightSpec {
                direction: Vec3::new(x, y, z),
                radiance: [r, g, b],
            }),
            Some(other) => {
                return argument(format!(
                    "light must be (x, y, z) or (x, y, z, r, g, b): a direction towards the light, \
                     then its colour (got {} numbers)",
                    other.len()
                ));
            }
        };
        o.ambient = self.ambient;
        o.phase = self.phase;
        o.emission = self.emission;
        o.shadow_cone = self.shadow_cone;
        Ok(())
    }
}

/// The view and pass budget Python's arguments give: [`options::build_view`] of the same
/// [`ViewOptions`] the CLI's flags make (its defaults, checks and framing), with messages in Python's
/// keyword names. Only what the CLI spells differently is read here: integers that may be negative,
/// shading, background and light as Python passes them, control-point lists, and `max_passes`.
#[allow(clippy::too_many_arguments)]
fn build_request(
    volume: &Volume,
    camera: CameraArg,
    size: (i64, i64),
    tf: Option<&Bound<'_, PyAny>>,
    window: Option<(f64, f64)>,
    shading: &str,
    spp: i64,
    lod_bias: f32,
    step: f32,
    termination: f32,
    background: Option<[f32; 4]>,
    depth_opacity: f32,
    lights: LightArgs,
    lens: (f32, Option<f32>),
    max_passes: i64,
) -> PyResult<Request> {
    let edge = i64::from(MAX_IMAGE_EDGE);
    let size = match size {
        (w @ 1.., h @ 1..) if w <= edge && h <= edge => (w as u32, h as u32),
        (w, h) => {
            return argument(format!(
                "size must be between 1x1 and {edge}x{edge} (got {w}x{h})"
            ));
        }
    };
    let Ok(spp) = u32::try_from(spp) else {
        return argument(format!("spp must be between 1 and {MAX_SPP} (got {spp})"));
    };
    let max_passes = match u32::try_from(max_passes) {
        Ok(n @ 1..) => n,
        _ => {
            return argument(format!(
                "max_passes must be between 1 and {} (got {max_passes})",
                u32::MAX
            ));
        }
    };
    if !(0.0..=1.0).contains(&depth_opacity) {
        return argument(format!(
            "depth_opacity must be in [0, 1] (got {depth_opacity})"
        ));
    }
    let shading = match shading {
        "none" => Shading::None,
        "phong" => Shading::Phong,
        "scatter" => Shading::Scatter,
        other => {
            return argument(format!(
                "shading must be \"none\", \"phong\" or \"scatter\" (got {other:?})"
            ));
        }
    };
    // Straight alpha in, premultiplied for the view (as the CLI's --background parser does).
    let background = match background {
        None => None,
        Some(c) if c.iter().all(|v| (0.0..=1.0).contains(v)) => {
            Some([c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3]])
        }
        Some(c) => return argument(format!("background channels must be in [0, 1], got {c:?}")),
    };
    let (tf_name, tf_custom) = tf_points(tf)?;
    let mut o = ViewOptions {
        size,
        tf: tf_name,
        window: window.map(|(lo, hi)| [lo, hi]),
        shading,
        lod_bias,
        step,
        termination,
        background,
        depth_opacity,
        spp,
        aperture: lens.0,
        focus: lens.1,
        ..ViewOptions::default()
    };
    lights.apply(&mut o)?;
    if let Some((eye, target, up, fov, ortho)) = camera {
        o.eye = Some(Vec3::from(eye));
        o.target = Some(Vec3::from(target));
        o.up = Vec3::from(up);
        o.fov = fov;
        o.ortho = ortho;
    }
    let info = volume.producer.info();
    let mut view = options::build_view(&o, info, &volume.look)
        .map_err(|e| Failure::argument(e.message(Naming::Keywords)))?;
    if let Some(tf) = tf_custom {
        view.tf = Arc::new(TfTables::new(&tf));
    }
    Ok(Request { view, max_passes })
}

/// What one render hands back to Python: the image (RGBA8 straight or f32 premultiplied), depth, stats.
struct Rendered {
    image: Image,
    stats: Stats,
}

fn to_python<'py>(
    py: Python<'py>,
    rendered: Rendered,
    float: bool,
    depth: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = (
        rendered.image.width as usize,
        rendered.image.height as usize,
    );
    let rgba = if float {
        let v: Vec<f32> = rendered.image.rgba.iter().flatten().copied().collect();
        PyArray1::from_vec(py, v).reshape([h, w, 4])?.into_any()
    } else {
        PyArray1::from_vec(py, rendered.image.to_rgba8())
            .reshape([h, w, 4])?
            .into_any()
    };
    if depth {
        let d = PyArray1::from_vec(py, rendered.image.depth).reshape([h, w])?;
        Ok((rgba, d).into_pyobject(py)?.into_any())
    } else {
        Ok(rgba)
    }
}

#[pymethods]
impl Renderer {
    #[new]
    #[pyo3(signature = (volume, backend, node_pool, brick_pool))]
    fn new(
        py: Python<'_>,
        volume: &Bound<'_, Volume>,
        backend: &str,
        node_pool: u64,
        brick_pool: u64,
    ) -> PyResult<Self> {
        let choice = match backend {
            "auto" => BackendChoice::Auto,
            "cpu" => BackendChoice::Cpu,
            "gpu" => BackendChoice::Gpu,
            other => {
                return argument(format!(
                    "backend must be \"auto\", \"cpu\" or \"gpu\" (got {other:?})"
                ));
            }
        };
        let device = py
            .detach(|| choice.open())
            .map_err(|e| Failure::argument(format!("backend=\"gpu\": {e}")))?;
        let description = match &device {
            Some(d) => d.description(),
            None => format!("cpu ({} threads)", rayon_threads()),
        };
        let renderer = Self {
            volume: volume.get().clone(),
            budget: PoolBudget {
                node_pool_bytes: node_pool,
                brick_pool_bytes: brick_pool,
            },
            device: device.map(Arc::new),
            description,
            session: SessionSlot::new(),
            stop: Arc::new(AtomicBool::new(false)),
            stats: Mutex::new(None),
        };
        // Pool sizes are checked now, not at the first render.
        renderer.layout()?;
        Ok(renderer)
    }

    /// The device rays are cast on.
    #[getter]
    fn backend(&self) -> String {
        self.description.clone()
    }

    #[getter]
    fn volume(&self) -> Volume {
        self.volume.clone()
    }

    /// The statistics of the last `render` or `frame` as JSON (the keys of `gigavox render --stats`).
    #[getter]
    fn stats_json(&self) -> Option<String> {
        self.stats.lock().ok().and_then(|s| s.clone())
    }

    /// Calls of a lazy volume's `read` so far (None for other volumes).
    #[getter]
    fn reads(&self) -> Option<u64> {
        self.volume.lazy.as_ref().map(|l| l.calls())
    }

    /// Drops the pools: the next render starts from the root again. Waits for a render in progress on
    /// another thread.
    fn reset(&self, py: Python<'_>) -> PyResult<()> {
        self.session.take(py)?.session = None;
        Ok(())
    }

    /// A converged still (`interactive=False`) or one pass with what is resident (`interactive=True`).
    #[pyo3(signature = (camera, size, tf, window, shading, spp, lod_bias, step, termination, background, depth_opacity, light, ambient, phase, emission, shadow_cone, aperture, focus, max_passes, float, depth, interactive))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        camera: CameraArg,
        size: (i64, i64),
        tf: Option<Bound<'py, PyAny>>,
        window: Option<(f64, f64)>,
        shading: &str,
        spp: i64,
        lod_bias: f32,
        step: f32,
        termination: f32,
        background: Option<[f32; 4]>,
        depth_opacity: f32,
        light: Option<Vec<f32>>,
        ambient: f32,
        phase: f32,
        emission: f32,
        shadow_cone: Option<f32>,
        aperture: f32,
        focus: Option<f32>,
        max_passes: i64,
        float: bool,
        depth: bool,
        interactive: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let request = build_request(
            &self.volume,
            camera,
            size,
            tf.as_ref(),
            window,
            shading,
            spp,
            lod_bias,
            step,
            termination,
            background,
            depth_opacity,
            LightArgs {
                light,
                ambient,
                phase,
                emission,
                shadow_cone,
            },
            (aperture, focus),
            max_passes,
        )?;
        let info = self.volume.producer.info().clone();
        let reads_before = self.reads();
        let mut rendered = self.with_session(
            py,
            move |session| with_session!(session, s => run(s, &request, &info, interactive, depth)),
        )?;
        rendered.stats.reads = reads_before
            .zip(self.reads())
            .map(|(a, b)| b.saturating_sub(a));
        if let Ok(mut slot) = self.stats.lock() {
            *slot = serde_json::to_string(&rendered.stats).ok();
        }
        if self.stop.load(Ordering::SeqCst) {
            py.check_signals()?;
        }
        to_python(py, rendered, float, depth)
    }
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A session error as Python sees it: pools too small for a still are the caller's to fix.
fn session_failure(e: SessionError) -> Failure {
    match e {
        SessionError::Pool(e) => Failure::argument(format!(
            "{e} (pass a larger brick_pool or node_pool to Renderer)"
        )),
        e => Failure::internal(e.to_string()),
    }
}

/// One interactive frame (`interactive`) or the still `gigavox render` runs: the same
/// [`Session::render_still`], the same statistics.
fn run<B: Backend>(
    session: &mut Session<B>,
    request: &Request,
    info: &VolumeInfo,
    interactive: bool,
    depth: bool,
) -> Result<Rendered, Failure> {
    let read_before = bytes_read_so_far();
    let view = &request.view;
    let (result, bricks_per_pass) = if interactive {
        let mut view = view.clone();
        view.settings.spp = 1;
        let report: FrameReport = session.frame(&view).map_err(session_failure)?;
        let convergence = if report.decision.actionable == 0 && session.cache().pending() == 0 {
            Convergence::Converged
        } else {
            Convergence::PassLimit
        };
        let result = StillResult {
            passes: 1,
            convergence,
            spp: 1,
            last_pass: report.render.clone(),
            rendered: report.render.clone(),
            rays_finished_per_pass: vec![report.render.rays],
            cache: report.cache,
            seconds: report.wall_seconds,
            image: report.image,
        };
        (result, vec![report.cache.bricks_produced])
    } else {
        let mut per_pass = Vec::new();
        let result = session
            .render_still(view, request.max_passes, |report| {
                per_pass.push(report.cache.bricks_produced);
            })
            .map_err(session_failure)?;
        (result, per_pass)
    };
    let mut stats = Stats::of_still(info, view, &result, session, bricks_per_pass);
    stats.depth_range = depth.then(|| depth_range(view, info));
    stats.bytes_read = read_before
        .zip(bytes_read_so_far())
        .map(|(a, b)| b.saturating_sub(a));
    stats.peak_rss_bytes = gigavox_store::writer::peak_rss_bytes();
    Ok(Rendered {
        image: result.image,
        stats,
    })
}

/// `(eye, target)` of the library's framing rule ([`Camera::framing_towards`]), which the CLI and the
/// viewers use too; ArgumentError when `direction` is zero or parallel to `up`.
#[pyfunction]
pub fn framing(
    extent: [f32; 3],
    direction: [f32; 3],
    up: [f32; 3],
    fov: f32,
) -> PyResult<([f32; 3], [f32; 3])> {
    let (direction, up) = (Vec3::from(direction), Vec3::from(up));
    if !(direction.length_squared() > 0.0 && direction.is_finite()) {
        return argument("direction must be a finite, non-zero vector");
    }
    if !(up.length_squared() > 0.0 && up.is_finite()) {
        return argument("up must be a finite, non-zero vector");
    }
    let camera = Camera::framing_towards(Vec3::from(extent), direction, up, fov);
    camera
        .rays(1, 1)
        .map_err(|e| Failure::argument(format!("bad camera: {e}")))?;
    Ok((camera.eye.into(), camera.target.into()))
}

/// A byte size such as `256MiB` in the CLI's syntax ([`options::parse::bytes`]).
#[pyfunction]
pub fn parse_bytes(text: &str) -> PyResult<u64> {
    options::parse::bytes(text).map_err(|e| Failure::argument(e).into())
}

/// The control points `[value, r, g, b, extinction]` of preset `name` for a volume whose largest world
/// extent is `scene_size` (presets' extinctions scale with it).
#[pyfunction]
pub fn preset_points(name: &str, scene_size: f32) -> PyResult<Vec<[f32; 5]>> {
    let tf =
        TransferFunction::preset(name, scene_size).map_err(|e| Failure::argument(e.to_string()))?;
    Ok(tf
        .points()
        .iter()
        .map(|p| [p.value, p.rgb[0], p.rgb[1], p.rgb[2], p.extinction])
        .collect())
}

/// PNG bytes of an (h, w, 4) uint8 RGBA array (straight alpha), for `_repr_png_`.
#[pyfunction]
pub fn encode_png<'py>(
    py: Python<'py>,
    rgba: PyReadonlyArray3<'py, u8>,
) -> PyResult<Bound<'py, PyBytes>> {
    let shape = rgba.shape();
    if shape[2] != 4 {
        return argument(format!(
            "expected an (h, w, 4) RGBA array, got shape {shape:?}"
        ));
    }
    let (h, w) = (shape[0] as u32, shape[1] as u32);
    let data = rgba
        .as_slice()
        .map_err(|_| Failure::argument("the image is not C-contiguous"))?;
    let mut png = Vec::new();
    use image::ImageEncoder;
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(data, w, h, image::ExtendedColorType::Rgba8)
        .map_err(|e| Failure::internal(format!("cannot encode PNG: {e}")))?;
    Ok(PyBytes::new(py, &png))
}
