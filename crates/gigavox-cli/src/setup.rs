//! What `gigavox render` and `gigavox view` both do before anything renders, from the flags they share
//! ([`RenderArgs`]): start the render threads, check the numbers, open the scene, open the backend and
//! size its pools, and build the view (through the one options layer, [`gigavox::options`]).

use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use gigavox::options::{self, ViewOptions};
use gigavox::pool::{PoolBudget, PoolLayout};
use gigavox::producer::latency::Delayed;
use gigavox::render::transfer::TransferFunction;
use gigavox::render::{Shading, View};
use gigavox::volume::VolumeInfo;
use gigavox_gpu::{BackendChoice, GpuDevice};

use crate::UserError;
use crate::error::user;
use crate::render::{BackendArg, EndianArg, RenderArgs, ShadingArg};
use crate::scene::{self, RawOptions, TreeOptions};

/// `--threads`: the size of rayon's global pool (the CPU caster's threads), when given.
pub fn start_render_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(threads) = threads {
        if threads == 0 {
            return Err(UserError("--threads must be at least 1".into()).into());
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .context("cannot start render threads")?;
    }
    Ok(())
}

/// The GPU `--backend` asks for (`None`: the CPU) and the pool layout for it (the GPU's 3D-texture
/// limit, or the CPU's equal one) from `--node-pool` and `--brick-pool`.
pub fn open_backend(
    a: &RenderArgs,
    info: &VolumeInfo,
) -> anyhow::Result<(Option<GpuDevice>, PoolLayout)> {
    let choice = match a.backend {
        BackendArg::Auto => BackendChoice::Auto,
        BackendArg::Gpu => BackendChoice::Gpu,
        BackendArg::Cpu => BackendChoice::Cpu,
    };
    let gpu = choice
        .open()
        .map_err(|e| user(format!("--backend gpu: {e}")))?;
    let budget = PoolBudget {
        node_pool_bytes: a.node_pool,
        brick_pool_bytes: a.brick_pool,
    };
    let layout = gigavox_gpu::pools::layout_for(gpu.as_ref(), &info.tree, budget)
        .map_err(|e| user(e.to_string()))?;
    Ok((gpu, layout))
}

/// The scene `a` names, with its raw-file and tree options: what `render` and `view` both open.
pub fn load_scene(a: &RenderArgs) -> anyhow::Result<scene::Scene> {
    let raw = RawOptions {
        dims: a.dims,
        dtype: a.dtype.clone(),
        spacing: a.spacing,
        big_endian: a.endian == EndianArg::Big,
        brick_file: a.brick_file.clone(),
        grid: a.grid.clone(),
    };
    let tree = TreeOptions {
        n: a.n,
        brick: a.brick,
        levels: a.levels,
        seed: a.seed,
    };
    let scene = scene::load(&a.source, &raw, tree)?;
    let mut scene = match a.instance {
        None => scene,
        Some(grid) => scene::instanced(scene, grid)?,
    };
    if a.producer_latency > 0 {
        scene.producer = Arc::new(Delayed::new(
            scene.producer,
            Duration::from_millis(a.producer_latency),
        ));
    }
    Ok(scene)
}

pub fn validate_numbers(a: &RenderArgs) -> anyhow::Result<()> {
    view_options(a)
        .validate()
        .map_err(|e| user(e.to_string()))?;
    if a.path.is_some() && a.out_dir.is_none() {
        return Err(user("--path needs --out-dir DIR for its frames".into()));
    }
    if !(a.zoom > 0.0 && a.zoom.is_finite()) {
        return Err(user(format!(
            "--zoom must be positive and finite (got {})",
            a.zoom
        )));
    }
    if a.frames == 0 {
        return Err(user("--frames must be at least 1".into()));
    }
    Ok(())
}

/// The view options the flags give (the shared definition: [`gigavox::options`]).
pub fn view_options(a: &RenderArgs) -> ViewOptions {
    ViewOptions {
        size: a.size,
        eye: a.eye,
        target: a.target,
        up: a.up,
        fov: a.fov,
        ortho: a.ortho,
        tf: a.tf.clone(),
        window: a.window,
        shading: match a.shading {
            ShadingArg::None => Shading::None,
            ShadingArg::Phong => Shading::Phong,
            ShadingArg::Scatter => Shading::Scatter,
        },
        lod_bias: a.lod_bias,
        step: a.step,
        termination: a.termination,
        background: a.background,
        depth_opacity: a.depth_opacity,
        spp: a.spp,
        amplify: a.amplify,
        light: a.light,
        ambient: a.ambient,
        phase: a.phase,
        emission: a.emission,
        shadow_cone: a.shadow_cone.0,
        aperture: a.aperture,
        focus: a.focus,
    }
}

pub fn build_view(a: &RenderArgs, info: &VolumeInfo, scene: &scene::Scene) -> anyhow::Result<View> {
    options::build_view(&view_options(a), info, &scene.look).map_err(|e| user(e.to_string()))
}

/// `--tf`: a preset (scaled to the volume's size) or a JSON file; `None` is the scene's own.
pub fn resolve_tf(
    spec: Option<&str>,
    info: &VolumeInfo,
    scene: &scene::Scene,
) -> anyhow::Result<TransferFunction> {
    options::resolve_tf(spec, info, &scene.look).map_err(|e| user(e.to_string()))
}
