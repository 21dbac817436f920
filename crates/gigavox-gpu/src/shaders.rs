//! The WGSL sources and the constants they share with Rust.
//!
//! Each stage is compiled from plain WGSL texts concatenated: [`prelude`], generated here from the Rust
//! constants (the node bits from `gigavox::node`, the macro-cell edge from `gigavox::brick`, the table
//! size, the shading constants, the request bits, workgroup sizes) so that there is one source of truth
//! for every number; `shaders/common.wgsl`, the structs the host fills (layout checked by
//! `tests/layout.rs`); and the stage's own text. The ray caster's is `shaders/raycast/`, one file per
//! step named as the CPU caster's modules ([`RAYCAST_FILES`]); WGSL resolves names across a module in
//! any order, so the files only have to be concatenated.

use gigavox::brick::{CELL_VOXELS, FOOTPRINT_MARGIN};
use gigavox::node::{
    CHILD_MASK, CONSTANT_BIT, MAX_SLOT_COORD, NO_BRICK, NODE_LAYOUT_VERSION, TERMINAL_BIT,
};
use gigavox::pool::RequestKind;
use gigavox::render::Shading;
use gigavox::render::amplify::{GAIN, OCTAVE_SEED};
use gigavox::render::light::SHADOW_CUTOFF;
use gigavox::render::lod::MAX_FOOTPRINT_EXPONENT;
use gigavox::render::shading::{
    AMBIENT, COHERENCE_EXPONENT, COHERENT_NORMAL_LENGTH, DIFFUSE, MIN_GRADIENT_SQUARED, SHININESS,
    SPECULAR,
};
use gigavox::render::transfer::TABLE_SIZE;

use crate::backend::shading_code;

/// Ray-caster workgroup: 8×8 pixels.
pub const RAYCAST_WORKGROUP: [u32; 2] = [8, 8];
/// Invocations per compaction workgroup, and so the block size of each scan level.
pub const SCAN_WORKGROUP_SIZE: u32 = 256;
/// Source elements per invocation at a compaction's first level: each counts its chunk serially, so the
/// workgroup scans (and their barriers, costly on CPU implementations) cover 16× fewer values and the
/// scratch holds one prefix per chunk, not per element.
pub const SCAN_CHUNK: u32 = 16;
/// Levels the ray caster supports (per-level step lengths and visit counters): the core's
/// [`gigavox::render::lod::MAX_LEVELS`].
pub const MAX_LEVELS: u32 = gigavox::render::lod::MAX_LEVELS as u32;
pub const LEVEL_STEP_VEC4S: usize = MAX_LEVELS as usize / 4;
/// Bits per node in the request-flag array (RequestKind::flag values); compacted request entries are
/// `node << REQUEST_FLAG_BITS | flags`.
pub const REQUEST_FLAG_BITS: u32 = 2;
/// Layout of the ray caster's counters: rays, samples, descents, rays stopped (still passes), shadow
/// cones, then node visits per level.
pub const STAT_RAYS: u32 = 0;
pub const STAT_SAMPLES: u32 = 1;
pub const STAT_DESCENTS: u32 = 2;
pub const STAT_STOPPED: u32 = 3;
pub const STAT_SHADOW_CONES: u32 = 4;
pub const STAT_LEVELS: u32 = 5;
pub const STATS_LEN: u32 = STAT_LEVELS + MAX_LEVELS;
/// Depth written for rays that never reached `depth_opacity` (the host turns it into `f32::INFINITY`).
pub const NO_DEPTH: f32 = -1.0;
/// Loop iterations (descents plus samples) one ray may take before it gives up.
pub const MAX_RAY_ITERATIONS: u32 = 1 << 22;
/// Stand-in for 1/0 in ray–box tests (see `safe_recip` in raycast/camera.wgsl).
pub const HUGE_RECIPROCAL: f32 = 1e30;
/// Storage buffers bound by the ray caster: a device must allow this many per stage. Kept at 10, the
/// most WebGPU adapters offer (Chromium on SwiftShader among them; the default limit is 8).
pub const RAYCAST_STORAGE_BUFFERS: u32 = 10;
/// `RayState::status` of a still's ray (WGSL `RayState`, the CPU caster's `RayStatus`). Fresh is 0 so
/// that a zeroed ray-state buffer is a still that has not started.
pub const RAY_FRESH: u32 = 0;
pub const RAY_STOPPED: u32 = 1;
pub const RAY_DONE: u32 = 2;
/// `RayState::flags` bits: the ray reached `depth_opacity`; it has a previous sample; that sample's
/// value was estimated (the end of a skipped transparent node); `border_x` holds the value the last data
/// region gave where the ray stopped (the CPU's `LastData::Value`); the previous sample absorbs nothing
/// (the CPU's `RayState::prev_transparent`, which lets the next sample try to skip transparent macro
/// cells: a resumed ray must skip where an uninterrupted one does).
pub const RAY_HAS_DEPTH: u32 = 1;
pub const RAY_HAS_PREV: u32 = 2;
pub const RAY_PREV_ESTIMATED: u32 = 4;
pub const RAY_HAS_BORDER: u32 = 8;
pub const RAY_PREV_TRANSPARENT: u32 = 16;

/// "No macro cell" for the ray caster's last visible cell (the CPU's `usize::MAX`).
pub const NO_CELL: u32 = u32::MAX;

/// "No pixel" in the first-pixel records of a still's feedback (raycast/feedback.wgsl, gather.wgsl).
pub const NO_PIXEL: u32 = u32::MAX;

/// `predicate` of compaction: `value == key` (timestamps), or `value != 0` taking and clearing it (flags).
pub const PREDICATE_EQUALS_KEY: u32 = 0;
pub const PREDICATE_TAKE_NONZERO: u32 = 1;

/// Where the ray caster reads its [`FrameUniforms`](crate::uniforms::FrameUniforms) from: binding 0,
/// declared `var<uniform> frame` in `shaders/raycast/main.wgsl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameBinding {
    /// A uniform buffer: GPUs read it through their constant caches. Everywhere but lavapipe.
    Uniform,
    /// A read-only storage buffer, for Mesa's lavapipe: it inlines the values of uniforms that feed
    /// branches into a new variant of the shader, compiled at each dispatch after the buffer was written
    /// and never freed: the ray caster grew by ~6 MB per frame at 64×64 (`examples/dispatch_memory.rs`
    /// reproduces it; storage buffers are not inlined, and with them memory stays flat).
    Storage,
}

impl FrameBinding {
    /// The buffer binding type of binding 0.
    pub(crate) fn binding_type(self) -> wgpu::BufferBindingType {
        match self {
            FrameBinding::Uniform => wgpu::BufferBindingType::Uniform,
            FrameBinding::Storage => wgpu::BufferBindingType::Storage { read_only: true },
        }
    }

    /// The usage the frame-uniform buffer needs besides `COPY_DST`.
    pub(crate) fn usage(self) -> wgpu::BufferUsages {
        match self {
            FrameBinding::Uniform => wgpu::BufferUsages::UNIFORM,
            FrameBinding::Storage => wgpu::BufferUsages::STORAGE,
        }
    }
}

/// How the ray caster is built for one adapter: GPUs and CPU implementations of Vulkan (lavapipe) want
/// different things of two details, chosen once per device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RaycastVariant {
    pub frame: FrameBinding,
    /// WGSL `WORKGROUP_COUNTERS`: the frame's counters summed per workgroup before the global atomics
    /// (GPUs), or added straight to them without workgroup barriers (CPU implementations, which turn a
    /// shader with barriers into coroutines: 19% of a lavapipe frame).
    pub workgroup_counters: bool,
}

impl RaycastVariant {
    /// The variant for real GPUs.
    pub const GPU: Self = RaycastVariant {
        frame: FrameBinding::Uniform,
        workgroup_counters: true,
    };

    /// [`Self::GPU`] on GPUs; on CPU implementations no workgroup counters, and the frame uniforms in
    /// storage where the device allows the one more storage buffer.
    pub fn for_adapter(info: &wgpu::AdapterInfo, limits: &wgpu::Limits) -> Self {
        if info.device_type != wgpu::DeviceType::Cpu {
            return Self::GPU;
        }
        let frame = if limits.max_storage_buffers_per_shader_stage > RAYCAST_STORAGE_BUFFERS {
            FrameBinding::Storage
        } else {
            FrameBinding::Uniform
        };
        RaycastVariant {
            frame,
            workgroup_counters: false,
        }
    }
}

/// `main.wgsl`'s declaration of the frame uniforms; [`raycast_source`] swaps its address space.
const FRAME_DECLARATION: &str = "var<uniform> frame: FrameUniforms;";

/// The ray caster's complete WGSL with its frame uniforms bound as `binding` says.
pub fn raycast_source(binding: FrameBinding) -> String {
    let source = Stage::Raycast.source();
    debug_assert_eq!(source.matches(FRAME_DECLARATION).count(), 1);
    match binding {
        FrameBinding::Uniform => source,
        FrameBinding::Storage => source.replace(
            FRAME_DECLARATION,
            "var<storage, read> frame: FrameUniforms;",
        ),
    }
}

/// The ray caster's shader module with its frame uniforms bound as `binding` says.
pub(crate) fn raycast_module(device: &wgpu::Device, binding: FrameBinding) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(Stage::Raycast.name()),
        source: wgpu::ShaderSource::Wgsl(raycast_source(binding).into()),
    })
}

/// The stages, one WGSL file each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Raycast,
    Scan,
    ScanAdd,
    Scatter,
    Gather,
}

impl Stage {
    pub const ALL: [Stage; 5] = [
        Stage::Raycast,
        Stage::Scan,
        Stage::ScanAdd,
        Stage::Scatter,
        Stage::Gather,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Raycast => "raycast",
            Stage::Scan => "scan",
            Stage::ScanAdd => "scan_add",
            Stage::Scatter => "scatter",
            Stage::Gather => "gather",
        }
    }

    fn body(self) -> &'static str {
        match self {
            Stage::Raycast => RAYCAST,
            Stage::Scan => include_str!("../shaders/scan.wgsl"),
            Stage::ScanAdd => include_str!("../shaders/scan_add.wgsl"),
            Stage::Scatter => include_str!("../shaders/scatter.wgsl"),
            Stage::Gather => include_str!("../shaders/gather.wgsl"),
        }
    }

    /// The complete WGSL of this stage: prelude, common structs, the stage.
    pub fn source(self) -> String {
        format!("{}\n{}\n{}", prelude(), COMMON, self.body())
    }

    pub(crate) fn module(self, device: &wgpu::Device) -> wgpu::ShaderModule {
        device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(self.name()),
            source: wgpu::ShaderSource::Wgsl(self.source().into()),
        })
    }
}

/// The ray caster's stage from one list of its files in `shaders/raycast/`: [`RAYCAST_FILES`] and their
/// texts concatenated in that order, each followed by a newline ([`RAYCAST`]).
macro_rules! raycast_files {
    ($($file:literal),+ $(,)?) => {
        /// The ray caster's files in `shaders/raycast/`: the bindings and entry point, the caster's steps
        /// (as the CPU's `render/caster/` modules), and the rules shared with the core, function for
        /// function (as `gigavox::render::{camera, lod, amplify, transfer, shading}`).
        pub const RAYCAST_FILES: &[&str] = &[$($file),+];
        /// The ray caster's stage text.
        const RAYCAST: &str =
            concat!($(include_str!(concat!("../shaders/raycast/", $file, ".wgsl")), "\n"),+);
    };
}

raycast_files!(
    "main",
    "march",
    "descend",
    "segment",
    "sample",
    "shadow",
    "skip",
    "composite",
    "feedback",
    "camera",
    "lod",
    "amplify",
    "transfer",
    "shading",
);

/// `shaders/common.wgsl`: the host-filled structs and helpers every stage shares.
pub const COMMON: &str = include_str!("../shaders/common.wgsl");

/// WGSL `const` declarations generated from the Rust constants.
pub fn prelude() -> String {
    // `{:?}` prints f32 values with enough digits to round-trip and always with a decimal point or
    // exponent, which WGSL parses as an f32 literal.
    format!(
        "// Generated by gigavox-gpu (src/shaders.rs) from the Rust constants.
const NODE_LAYOUT_VERSION: u32 = {NODE_LAYOUT_VERSION}u;
const NODE_CHILD_MASK: u32 = {CHILD_MASK:#x}u;
const NODE_TERMINAL_BIT: u32 = {TERMINAL_BIT:#x}u;
const NODE_CONSTANT_BIT: u32 = {CONSTANT_BIT:#x}u;
const NODE_NO_BRICK: u32 = {NO_BRICK:#x}u;
const SLOT_COORD_BITS: u32 = {slot_bits}u;
const SLOT_COORD_MASK: u32 = {MAX_SLOT_COORD:#x}u;
const REQUEST_SUBDIVIDE: u32 = {subdivide}u;
const REQUEST_BRICK: u32 = {brick}u;
const REQUEST_FLAG_BITS: u32 = {REQUEST_FLAG_BITS}u;
const TABLE_SIZE: u32 = {TABLE_SIZE}u;
const AMBIENT: f32 = {AMBIENT:?};
const DIFFUSE: f32 = {DIFFUSE:?};
const SPECULAR: f32 = {SPECULAR:?};
const SHININESS: i32 = {SHININESS}i;
const MIN_GRADIENT_SQUARED: f32 = {MIN_GRADIENT_SQUARED:?};
const COHERENT_NORMAL_LENGTH: f32 = {COHERENT_NORMAL_LENGTH:?};
const COHERENCE_EXPONENT: i32 = {COHERENCE_EXPONENT}i;
const F32_MIN_POSITIVE: f32 = {min_positive:?};
const HUGE_RECIPROCAL: f32 = {HUGE_RECIPROCAL:?};
const NO_DEPTH: f32 = {NO_DEPTH:?};
const NO_PIXEL: u32 = {NO_PIXEL:#x}u;
const MAX_RAY_ITERATIONS: u32 = {MAX_RAY_ITERATIONS}u;
const MAX_LEVELS: u32 = {MAX_LEVELS}u;
const MAX_FOOTPRINT_EXPONENT: f32 = {MAX_FOOTPRINT_EXPONENT:?};
const LEVEL_STEP_VEC4S: u32 = {LEVEL_STEP_VEC4S}u;
const STAT_RAYS: u32 = {STAT_RAYS}u;
const STAT_SAMPLES: u32 = {STAT_SAMPLES}u;
const STAT_DESCENTS: u32 = {STAT_DESCENTS}u;
const STAT_STOPPED: u32 = {STAT_STOPPED}u;
const STAT_SHADOW_CONES: u32 = {STAT_SHADOW_CONES}u;
const STAT_LEVELS: u32 = {STAT_LEVELS}u;
const RAY_FRESH: u32 = {RAY_FRESH}u;
const RAY_STOPPED: u32 = {RAY_STOPPED}u;
const RAY_DONE: u32 = {RAY_DONE}u;
const RAY_HAS_DEPTH: u32 = {RAY_HAS_DEPTH}u;
const RAY_HAS_PREV: u32 = {RAY_HAS_PREV}u;
const RAY_PREV_ESTIMATED: u32 = {RAY_PREV_ESTIMATED}u;
const RAY_HAS_BORDER: u32 = {RAY_HAS_BORDER}u;
const RAY_PREV_TRANSPARENT: u32 = {RAY_PREV_TRANSPARENT}u;
const CELL_VOXELS: u32 = {CELL_VOXELS}u;
const FOOTPRINT_MARGIN: f32 = {FOOTPRINT_MARGIN:?};
const NO_CELL: u32 = {NO_CELL:#x}u;
const STATS_LEN: u32 = {STATS_LEN}u;
const RAYCAST_WORKGROUP_X: u32 = {wx}u;
const RAYCAST_WORKGROUP_Y: u32 = {wy}u;
const RAYCAST_INVOCATIONS: u32 = {invocations}u;
const SCAN_WORKGROUP_SIZE: u32 = {SCAN_WORKGROUP_SIZE}u;
const SCAN_CHUNK: u32 = {SCAN_CHUNK}u;
const PREDICATE_EQUALS_KEY: u32 = {PREDICATE_EQUALS_KEY}u;
const PREDICATE_TAKE_NONZERO: u32 = {PREDICATE_TAKE_NONZERO}u;
const AMPLIFY_GAIN: f32 = {GAIN:?};
const AMPLIFY_OCTAVE_SEED: u32 = {OCTAVE_SEED:#x}u;
const SHADING_NONE: u32 = {shading_none}u;
const SHADING_PHONG: u32 = {shading_phong}u;
const SHADING_SCATTER: u32 = {shading_scatter}u;
const SHADOW_CUTOFF: f32 = {SHADOW_CUTOFF:?};
",
        shading_none = shading_code(Shading::None),
        shading_phong = shading_code(Shading::Phong),
        shading_scatter = shading_code(Shading::Scatter),
        slot_bits = MAX_SLOT_COORD.count_ones(),
        subdivide = RequestKind::Subdivide.flag(),
        brick = RequestKind::Brick.flag(),
        min_positive = f32::MIN_POSITIVE,
        wx = RAYCAST_WORKGROUP[0],
        wy = RAYCAST_WORKGROUP[1],
        invocations = RAYCAST_WORKGROUP[0] * RAYCAST_WORKGROUP[1],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ray caster's stage is every file of `shaders/raycast/`, each once, in [`RAYCAST_FILES`]'
    /// order: a file added to the folder but not to the stage (or the other way round) fails here.
    #[test]
    fn the_raycast_stage_is_every_file_of_its_folder_in_order() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders/raycast");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .expect("shaders/raycast")
            .map(|e| e.expect("entry").path())
            .filter(|p| p.extension().is_some_and(|x| x == "wgsl"))
            .map(|p| p.file_stem().expect("stem").to_string_lossy().into_owned())
            .collect();
        on_disk.sort();
        let mut listed: Vec<String> = RAYCAST_FILES.iter().map(|f| f.to_string()).collect();
        listed.sort();
        assert_eq!(on_disk, listed);
        let joined: Vec<String> = RAYCAST_FILES
            .iter()
            .map(|f| std::fs::read_to_string(dir.join(format!("{f}.wgsl"))).expect("file") + "\n")
            .collect();
        assert_eq!(RAYCAST, joined.concat());
    }
}
