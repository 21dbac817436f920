//! Peer renderers, run as scripts under `crates/gigavox-bench/peers/` on the same volume, camera, size and transfer
//! function as gigavox (see `peers/README.md` for the protocol).
//!
//! The suite writes the dense grid (`volume.raw`, u16 little-endian, x fastest) and `spec.json` into a
//! folder; each script renders `runs` first frames (from the file on disk to the first image, in a fresh
//! pipeline each time) and `runs` warm frames (the same pipeline, the camera orbiting like gigavox's warm
//! frames), writes `<peer>.png` and `<peer>.json`, and exits 0; exit code 3 means "not installed here".

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use gigavox::render::View;
use gigavox::render::camera::Projection;
use gigavox::render::shading;
use gigavox::volume::VolumeInfo;
use serde::{Deserialize, Serialize};

use super::grid::DenseGrid;
use super::measure::Timing;
use super::suite::{self, SceneSpec};
use super::{Case, shading_name};

/// A peer the suite knows how to run.
#[derive(Debug, Clone)]
pub struct Peer {
    pub name: &'static str,
    pub python: String,
    pub script: PathBuf,
    pub args: Vec<&'static str>,
    /// gigavox's shading that matches this peer best (vdb_render has no Phong; gigavox has no shadows).
    pub gigavox_shading: &'static str,
}

/// This crate's `peers` folder.
pub fn default_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("peers")
}

fn python_has(python: &str, module: &str) -> bool {
    Command::new(python)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|p| p.join(program).is_file()))
}

/// The peers installed here; a note for each one that is not.
pub fn available(dir: &Path, notes: &mut Vec<String>) -> Vec<Peer> {
    let mut peers = Vec::new();
    // VTK comes from PyPI, so it lives in the user's python; OpenVDB's bindings come from Debian
    // (python3-openvdb), so in the system's.
    let vtk_python = std::env::var("GIGAVOX_VTK_PYTHON").unwrap_or_else(|_| "python3".into());
    let vdb_python =
        std::env::var("GIGAVOX_VDB_PYTHON").unwrap_or_else(|_| "/usr/bin/python3".into());
    if !dir.join("vtk_peer.py").is_file() {
        notes.push(format!("peers: no scripts in {}", dir.display()));
        return peers;
    }
    if python_has(&vtk_python, "vtk") {
        for (name, mapper) in [("vtk-fixed-point", "fixed-point"), ("vtk-gpu", "gpu")] {
            peers.push(Peer {
                name,
                python: vtk_python.clone(),
                script: dir.join("vtk_peer.py"),
                args: vec!["--mapper", mapper],
                gigavox_shading: "phong",
            });
        }
    } else {
        notes.push(format!(
            "VTK: absent ({vtk_python} cannot import vtk; pip install vtk)"
        ));
    }
    let has_openvdb = python_has(&vdb_python, "pyopenvdb") || python_has(&vdb_python, "openvdb");
    if has_openvdb && on_path("vdb_render") {
        peers.push(Peer {
            name: "vdb_render",
            python: vdb_python,
            script: dir.join("vdb_peer.py"),
            args: Vec::new(),
            gigavox_shading: "none",
        });
    } else {
        notes.push("vdb_render: absent (needs Debian libopenvdb-tools and python3-openvdb)".into());
    }
    peers
}

/// `spec.json`: everything a peer needs to render what gigavox renders.
#[derive(Debug, Clone, Serialize)]
pub struct Spec {
    pub scene: String,
    pub volume: String,
    /// `volume.raw`: u16 little-endian, x fastest; value `v/65535` is gigavox's normalised value.
    pub raw: String,
    pub dims: [u64; 3],
    /// World size of a voxel; the volume occupies `[0, dims·spacing]`.
    pub spacing: [f64; 3],
    /// Transfer-function coordinate `x = clamp(scale·v + offset, 0, 1)` of a normalised value `v`.
    pub window_scale: f32,
    pub window_offset: f32,
    /// `[x, r, g, b, extinction per world unit]`, linear between points, clamped outside.
    pub tf: Vec<[f32; 5]>,
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    pub fov_y_degrees: f32,
    pub width: u32,
    pub height: u32,
    /// World step between samples: gigavox's `step_voxels` × the finest voxel's largest side.
    pub step: f32,
    pub shading: String,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    pub termination_opacity: f32,
    pub runs: usize,
    /// Warm frame `k` (1-based) orbits the camera by `k·orbit_degrees` about `up` through the target.
    pub orbit_degrees: f32,
}

impl Spec {
    pub fn new(
        scene: &SceneSpec,
        grid: &DenseGrid,
        info: &VolumeInfo,
        view: &View,
        dir: &Path,
        runs: usize,
    ) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let extent = info.world_extent();
        let tf = scene.transfer_function(extent.max_element())?;
        let fov_y_degrees = match view.camera.projection {
            Projection::Perspective { fov_y_degrees } => fov_y_degrees,
            Projection::Orthographic { .. } => anyhow::bail!("the suite's cameras are perspective"),
        };
        let max_spacing = grid.spacing.iter().copied().fold(0.0, f64::max) as f32;
        let spec = Spec {
            scene: scene.name.into(),
            volume: scene.dense_label.clone(),
            raw: "volume.raw".into(),
            dims: grid.dims,
            spacing: grid.spacing,
            window_scale: view.window.scale,
            window_offset: view.window.offset,
            tf: tf
                .points()
                .iter()
                .map(|p| [p.value, p.rgb[0], p.rgb[1], p.rgb[2], p.extinction])
                .collect(),
            eye: view.camera.eye.to_array(),
            target: view.camera.target.to_array(),
            up: view.camera.up.to_array(),
            fov_y_degrees,
            width: view.width,
            height: view.height,
            step: view.settings.step_voxels * max_spacing,
            shading: shading_name(view.settings.shading).into(),
            ambient: shading::AMBIENT,
            diffuse: shading::DIFFUSE,
            specular: shading::SPECULAR,
            shininess: shading::SHININESS as f32,
            termination_opacity: view.settings.termination_opacity,
            runs,
            orbit_degrees: 360.0 * suite::ORBIT_FRACTION,
        };
        gigavox_viewer::files::write_json(&dir.join("spec.json"), &spec)?;
        Ok(spec)
    }
}

/// What a peer script reports (`<peer>.json`).
#[derive(Debug, Clone, Deserialize)]
struct ScriptReport {
    renderer: String,
    settings: String,
    first_frame_ms: Vec<f64>,
    #[serde(default)]
    warm_ms: Vec<f64>,
    image: String,
    /// The same view with 4×4 samples per pixel (4× the size), beside `image`.
    #[serde(default)]
    reference: Option<String>,
    #[serde(default)]
    notes: String,
}

/// One peer on one scene, with gigavox's ratios against it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PeerResult {
    pub peer: String,
    pub scene: String,
    pub volume: String,
    pub width: u32,
    pub height: u32,
    /// `ok`, or `failed: …`.
    pub status: String,
    /// The renderer and its version, as the script reports it.
    pub renderer: String,
    /// The settings the script used and where they differ from gigavox's.
    pub settings: String,
    pub first_frame: Option<Timing>,
    pub warm: Option<Timing>,
    /// The image, relative to the output folder.
    pub image: Option<String>,
    /// The gigavox shading compared against, and gigavox's CPU median cold/warm ms for it.
    pub gigavox_shading: String,
    pub gigavox_cold_ms: Option<f64>,
    pub gigavox_warm_ms: Option<f64>,
    /// Peer ms ÷ gigavox ms (> 1: gigavox is faster).
    pub speedup_first: Option<f64>,
    pub speedup_warm: Option<f64>,
    /// Mean |difference| (8-bit RGB over black) of `image` from the peer's own render of the view with
    /// 4×4 samples per pixel ([`crate::quality`]), when the script made one.
    #[serde(default)]
    pub error_vs_reference: Option<f64>,
    pub notes: String,
}

impl PeerResult {
    /// Fills gigavox's CPU times for the same scene, size and matching shading, and the ratios.
    pub fn compare_with(&mut self, cases: &[Case]) {
        let find = |cache: &str| {
            cases
                .iter()
                .find(|c| {
                    c.scene == self.scene
                        && c.backend == "cpu"
                        && c.cache == cache
                        && c.shading == self.gigavox_shading
                        && (c.width, c.height) == (self.width, self.height)
                })
                .map(|c| c.ms_per_frame.median_ms)
        };
        self.gigavox_cold_ms = find("cold");
        self.gigavox_warm_ms = find("warm");
        self.speedup_first = self
            .first_frame
            .as_ref()
            .zip(self.gigavox_cold_ms)
            .map(|(t, g)| t.median_ms / g);
        self.speedup_warm = self
            .warm
            .as_ref()
            .zip(self.gigavox_warm_ms)
            .map(|(t, g)| t.median_ms / g);
    }
}

/// Runs `peer` on the spec in `dir`; a failure is recorded, never fatal (peers are not the product).
pub fn run(peer: &Peer, spec: &Spec, dir: &Path) -> PeerResult {
    let mut result = PeerResult {
        peer: peer.name.into(),
        scene: spec.scene.clone(),
        volume: spec.volume.clone(),
        width: spec.width,
        height: spec.height,
        status: "ok".into(),
        renderer: String::new(),
        settings: String::new(),
        first_frame: None,
        warm: None,
        image: None,
        gigavox_shading: peer.gigavox_shading.into(),
        gigavox_cold_ms: None,
        gigavox_warm_ms: None,
        speedup_first: None,
        speedup_warm: None,
        error_vs_reference: None,
        notes: String::new(),
    };
    let report_path = dir.join(format!("{}.json", peer.name));
    let _ = std::fs::remove_file(&report_path);
    let output = Command::new(&peer.python)
        .arg(&peer.script)
        .args(&peer.args)
        .arg("--spec")
        .arg(dir.join("spec.json"))
        .arg("--name")
        .arg(peer.name)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output();
    let failed = |why: String| format!("failed: {}", why.lines().last().unwrap_or("").trim());
    match output {
        Err(e) => result.status = failed(format!("cannot start {}: {e}", peer.python)),
        Ok(o) if !o.status.success() => {
            result.status = failed(String::from_utf8_lossy(&o.stderr).into_owned())
        }
        Ok(_) => match std::fs::read_to_string(&report_path)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str::<ScriptReport>(&t).map_err(|e| e.to_string()))
        {
            Err(e) => result.status = failed(format!("{}: {e}", report_path.display())),
            Ok(r) => {
                result.renderer = r.renderer;
                result.settings = r.settings;
                result.first_frame = Some(Timing::of(r.first_frame_ms));
                result.warm = (!r.warm_ms.is_empty()).then(|| Timing::of(r.warm_ms));
                result.image = Some(format!("peers/{}/{}", spec.scene, r.image));
                result.error_vs_reference = r
                    .reference
                    .as_ref()
                    .and_then(|reference| png_error(&dir.join(&r.image), &dir.join(reference)));
                result.notes = r.notes;
            }
        },
    }
    result
}

/// [`crate::quality::error_vs_reference`] of two PNG files; `None` when either is unreadable or their
/// sizes do not match.
fn png_error(image: &Path, reference: &Path) -> Option<f64> {
    let image = image::open(image).ok()?.to_rgba8();
    let reference = image::open(reference).ok()?.to_rgba8();
    crate::quality::error_vs_reference(
        image.as_raw(),
        image.width(),
        image.height(),
        reference.as_raw(),
    )
}
