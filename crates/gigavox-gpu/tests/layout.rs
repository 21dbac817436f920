//! The WGSL the backend compiles parses and validates (no GPU needed), and every host-filled struct has
//! the same member names, offsets and size in WGSL (as naga lays it out) as its Rust `#[repr(C)]` mirror.

use gigavox_gpu::shaders::{FrameBinding, Stage, prelude, raycast_source};
use gigavox_gpu::uniforms::{CompactKey, FrameUniforms, GatherParams, RayState, ScanParams};

fn parse(stage: Stage) -> naga::Module {
    let source = stage.source();
    naga::front::wgsl::parse_str(&source)
        .unwrap_or_else(|e| panic!("{}: {}", stage.name(), e.emit_to_string(&source)))
}

#[test]
fn every_stage_parses_and_validates() {
    for stage in Stage::ALL {
        let module = parse(stage);
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}: {e:?}", stage.name()));
    }
}

/// With the frame uniforms in a storage buffer (lavapipe's binding), the ray caster still validates and
/// binds exactly one storage buffer more, `frame` at binding 0.
#[test]
fn the_storage_bound_ray_caster_validates_with_frame_in_storage() {
    let source = raycast_source(FrameBinding::Storage);
    let module = naga::front::wgsl::parse_str(&source)
        .unwrap_or_else(|e| panic!("raycast: {}", e.emit_to_string(&source)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("raycast with storage frame: {e:?}"));
    let frame = module
        .global_variables
        .iter()
        .find(|(_, v)| v.name.as_deref() == Some("frame"))
        .map(|(_, v)| v.clone())
        .expect("a global named frame");
    assert!(matches!(frame.space, naga::AddressSpace::Storage { .. }));
    assert_eq!(frame.binding.map(|b| (b.group, b.binding)), Some((0, 0)));
    assert_eq!(
        raycast_source(FrameBinding::Uniform),
        Stage::Raycast.source()
    );
}

/// The device check (`GpuDevice::new`) asks for as many storage buffers per stage as the ray caster
/// binds.
#[test]
fn the_ray_caster_binds_as_many_storage_buffers_as_the_device_check_asks_for() {
    let module = parse(Stage::Raycast);
    let storage = module
        .global_variables
        .iter()
        .filter(|(_, v)| matches!(v.space, naga::AddressSpace::Storage { .. }))
        .count();
    assert_eq!(
        storage as u32,
        gigavox_gpu::shaders::RAYCAST_STORAGE_BUFFERS
    );
}

fn check_struct(module: &naga::Module, name: &str, rust: &[(&str, usize)], rust_size: usize) {
    let (_, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("WGSL has no struct {name}"));
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        panic!("{name} is not a struct in WGSL");
    };
    let wgsl: Vec<(String, usize)> = members
        .iter()
        .map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize))
        .collect();
    let rust: Vec<(String, usize)> = rust.iter().map(|&(n, o)| (n.to_string(), o)).collect();
    assert_eq!(
        wgsl, rust,
        "{name}: WGSL (left) and Rust (right) members differ"
    );
    assert_eq!(*span as usize, rust_size, "{name}: sizes differ");
}

#[test]
fn host_structs_match_their_wgsl_layout() {
    // Raycast declares FrameUniforms as a uniform; the compaction stages ScanParams and CompactKey.
    let raycast = parse(Stage::Raycast);
    check_struct(
        &raycast,
        "FrameUniforms",
        FrameUniforms::FIELD_OFFSETS,
        std::mem::size_of::<FrameUniforms>(),
    );
    // The host only sizes the ray-state buffer by it, but the size must be the WGSL stride.
    check_struct(
        &raycast,
        "RayState",
        RayState::FIELD_OFFSETS,
        std::mem::size_of::<RayState>(),
    );
    check_struct(
        &parse(Stage::Gather),
        "GatherParams",
        GatherParams::FIELD_OFFSETS,
        std::mem::size_of::<GatherParams>(),
    );
    let scan = parse(Stage::Scan);
    check_struct(
        &scan,
        "ScanParams",
        ScanParams::FIELD_OFFSETS,
        std::mem::size_of::<ScanParams>(),
    );
    check_struct(
        &scan,
        "CompactKey",
        CompactKey::FIELD_OFFSETS,
        std::mem::size_of::<CompactKey>(),
    );
}

#[test]
fn prelude_states_the_node_layout_version_and_shared_constants() {
    let p = prelude();
    assert!(p.contains(&format!(
        "const NODE_LAYOUT_VERSION: u32 = {}u;",
        gigavox::node::NODE_LAYOUT_VERSION
    )));
    // The constants are evaluated by naga: check a few against Rust through the parsed module.
    let module = parse(Stage::Scan);
    let value = |name: &str| {
        let (_, c) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no constant {name}"));
        match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(v)) => v as f64,
            naga::Expression::Literal(naga::Literal::F32(v)) => v as f64,
            naga::Expression::Literal(naga::Literal::I32(v)) => v as f64,
            ref other => panic!("{name}: {other:?}"),
        }
    };
    assert_eq!(
        value("NODE_CONSTANT_BIT"),
        gigavox::node::CONSTANT_BIT as f64
    );
    assert_eq!(value("NODE_CHILD_MASK"), gigavox::node::CHILD_MASK as f64);
    assert_eq!(
        value("TABLE_SIZE"),
        gigavox::render::transfer::TABLE_SIZE as f64
    );
    assert_eq!(
        value("SHININESS"),
        gigavox::render::shading::SHININESS as f64
    );
    assert_eq!(
        value("MIN_GRADIENT_SQUARED"),
        gigavox::render::shading::MIN_GRADIENT_SQUARED as f64
    );
    assert_eq!(
        value("REQUEST_BRICK"),
        gigavox::pool::RequestKind::Brick.flag() as f64
    );
    assert_eq!(value("CELL_VOXELS"), gigavox::brick::CELL_VOXELS as f64);
}
