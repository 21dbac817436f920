//! Nothing the device does panics: pool sizes beyond the adapter's limits are typed errors before any
//! allocation, and validation or out-of-memory errors during device work come back as `GpuError` (and
//! through the backend trait as `BackendError`) instead of reaching wgpu's panicking default handler.

mod common;

use common::{Scene, layout, producer, view};
use gigavox::backend::Backend;
use gigavox::cache::CacheConfig;
use gigavox::render::Shading;
use gigavox::session::Session;
use gigavox_gpu::backend::check_limits;
use gigavox_gpu::{GpuBackend, GpuError, catch_device_errors};

#[test]
fn a_brick_pool_beyond_max_texture_dimension_3d_is_refused_up_front() {
    let Some(gpu) = common::gpu() else { return };
    let info = producer(Scene::Noise, 2).info().clone();
    let mut layout = layout(gpu, &info.tree, 1 << 20);
    let limit = gpu.device().limits().max_texture_dimension_3d;
    layout.slot_grid = [limit / layout.brick_edge + 1, 1, 1];
    let error = GpuBackend::new(info, layout, gpu).expect_err("pool too large");
    assert!(
        matches!(error, GpuError::BrickPoolTooLarge { limit: l, .. } if l == limit),
        "{error:?}"
    );
    let message = error.to_string();
    assert!(
        message.contains("max_texture_dimension_3d") && message.contains(&limit.to_string()),
        "{message}"
    );
}

/// The smaller of the two limits that bound one storage buffer binding, with its name.
fn storage_binding_limit(limits: &wgpu::Limits) -> (u64, &'static str) {
    if limits.max_storage_buffer_binding_size <= limits.max_buffer_size {
        (
            limits.max_storage_buffer_binding_size,
            "max_storage_buffer_binding_size",
        )
    } else {
        (limits.max_buffer_size, "max_buffer_size")
    }
}

#[test]
fn a_node_pool_beyond_the_storage_binding_limit_is_refused_up_front() {
    let Some(gpu) = common::gpu() else { return };
    let info = producer(Scene::Sponge, 3).info().clone();
    let mut layout = layout(gpu, &info.tree, 1 << 20);
    let limits = gpu.device().limits();
    let (limit, name) = storage_binding_limit(&limits);
    let tile_bytes = layout.tile_nodes as u64 * 8;
    let Ok(tiles) = u32::try_from(limit / tile_bytes + 1) else {
        println!("skipping: {name} {limit} is beyond any node pool a PoolLayout can describe");
        return;
    };
    layout.tiles = tiles;
    let error = GpuBackend::new(info, layout, gpu).expect_err("node pool too large");
    assert!(
        matches!(
            error,
            GpuError::BufferTooLarge { what: "node pool", limit_name, limit: l, .. }
                if limit_name == name && l == limit
        ),
        "{error:?}"
    );
    assert!(error.to_string().contains(name), "{error}");
}

/// The macro-cell ranges (4 bytes per cell, `cells_per_brick` cells per slot) are the largest per-slot
/// storage buffer: on an adapter whose storage bindings are smaller than its buffers (128 MiB against
/// 256 MiB and more is common), a brick pool whose textures and slot stamps fit but whose cell ranges
/// do not fit one binding is refused by name, by the check `GpuBackend::new` makes before it allocates.
/// The device's own limits, with such a binding limit: lavapipe's are equal.
#[test]
fn macro_cell_ranges_beyond_the_storage_binding_limit_are_refused_up_front() {
    let Some(gpu) = common::gpu() else { return };
    let info = producer(Scene::Sponge, 3).info().clone();
    let layout = layout(gpu, &info.tree, 64 << 20);
    let cell_bytes = layout.slots() as u64 * layout.cells_per_brick() as u64 * 4;
    let limits = wgpu::Limits {
        max_storage_buffer_binding_size: cell_bytes - 4,
        max_buffer_size: 1 << 30,
        ..gpu.device().limits()
    };
    assert!(
        layout.slots() as u64 * 4 <= limits.max_storage_buffer_binding_size
            && layout.nodes() as u64 * 8 <= limits.max_storage_buffer_binding_size,
        "the slot stamps and nodes fit: only the cell ranges are too large"
    );
    let error = check_limits(&layout, &limits).expect_err("cell ranges too large");
    assert!(
        matches!(
            error,
            GpuError::BufferTooLarge { what: "macro-cell ranges", limit_name, limit, .. }
                if limit_name == "max_storage_buffer_binding_size" && limit == cell_bytes - 4
        ),
        "{error:?}"
    );
    assert!(
        check_limits(&layout, &gpu.device().limits()).is_ok(),
        "fits the device itself"
    );
}

/// No pool texture is larger than the largest resource the adapter promises (max_buffer_size): a
/// browser's adapter refuses a texture of gigabytes only with an opaque validation error.
#[test]
fn a_brick_pool_texture_beyond_max_buffer_size_is_refused_by_name() {
    let Some(gpu) = common::gpu() else { return };
    let info = producer(Scene::Sponge, 3).info().clone();
    let layout = layout(gpu, &info.tree, 64 << 20);
    let texels: u64 = layout.texture_extent().iter().map(|&e| e as u64).product();
    let limits = wgpu::Limits {
        max_buffer_size: texels * 4 - 1,
        ..gpu.device().limits()
    };
    let error = check_limits(&layout, &limits).expect_err("texture too large");
    assert!(error.to_string().contains("max_buffer_size"), "{error}");
    assert!(error.to_string().contains("brick pool"), "{error}");
}

#[test]
fn an_image_beyond_the_dispatch_limit_is_a_backend_error() {
    let Some(gpu) = common::gpu() else { return };
    let scene = Scene::Noise;
    let producer = producer(scene, 2);
    let info = producer.info().clone();
    let layout = layout(gpu, &info.tree, 1 << 20);
    let mut session = Session::new(
        producer,
        GpuBackend::new(info.clone(), layout, gpu).unwrap(),
        CacheConfig::default(),
    )
    .unwrap();
    let mut wide = view(scene, &info, false, Shading::None);
    // One row, so the image itself stays small: only the workgroup count is out of range.
    wide.width = gpu.device().limits().max_compute_workgroups_per_dimension * 8 + 1;
    wide.height = 1;
    let error = session.frame(&wide).expect_err("too many workgroups");
    let message = error.to_string();
    assert!(
        message.contains("max_compute_workgroups_per_dimension"),
        "{message}"
    );
    // The backend is still usable afterwards.
    let small = view(scene, &info, false, Shading::None);
    session
        .frame(&small)
        .expect("a normal frame after the refused one");
}

#[test]
fn validation_errors_in_device_work_are_gpu_errors() {
    let Some(gpu) = common::gpu() else { return };
    let device = gpu.device();
    let result = catch_device_errors(device, "a misaligned copy", || {
        let buffer = |usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("test"),
                size: 64,
                usage,
                mapped_at_creation: false,
            })
        };
        let (a, b) = (
            buffer(wgpu::BufferUsages::COPY_SRC),
            buffer(wgpu::BufferUsages::COPY_DST),
        );
        let mut encoder = device.create_command_encoder(&Default::default());
        // Copy offsets and sizes must be multiples of 4.
        encoder.copy_buffer_to_buffer(&a, 1, &b, 0, 6);
        gpu.queue().submit([encoder.finish()]);
        Ok(())
    });
    match result {
        Err(GpuError::Device {
            during,
            kind,
            description,
        }) => {
            assert_eq!(during, "a misaligned copy");
            assert_eq!(kind, "validation");
            assert!(!description.contains('\n'), "{description}");
            println!("{description}");
        }
        other => panic!("expected a device validation error, got {other:?}"),
    }
    // The scope is gone: the next work on the device is unaffected.
    catch_device_errors(device, "nothing", || Ok(())).expect("no error left behind");
}

#[test]
fn a_lost_device_fails_frames_without_panicking() {
    let Some(gpu) = common::own_gpu() else { return };
    let scene = Scene::Noise;
    let producer = producer(scene, 2);
    let info = producer.info().clone();
    let layout = layout(&gpu, &info.tree, 1 << 20);
    let mut backend = GpuBackend::new(info.clone(), layout, &gpu).unwrap();
    let view = view(scene, &info, false, Shading::None);
    backend.render(&view, 1).expect("a frame before the loss");
    gpu.device().destroy();
    let error = backend.render(&view, 2).expect_err("the device is gone");
    assert!(!error.to_string().is_empty());
    // The GPU's own error travels through the backend trait, not just its text.
    let gigavox::backend::BackendError::Device(source) = &error else {
        panic!("a lost device is a device error: {error:?}");
    };
    assert!(source.downcast_ref::<GpuError>().is_some(), "{source:?}");
    println!("{error}");
}
