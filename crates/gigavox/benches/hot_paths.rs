//! Microbenchmarks of the CPU hot paths: the ray caster's traversal (kd-restart descents and brick
//! marching, per ray), trilinear brick sampling, mip reduction, and the cache manager's per-frame
//! bookkeeping. `cargo bench -p gigavox --bench hot_paths`.
//!
//! The traversal's descent is private to the caster, so it is measured through `caster::render` on
//! converged pools: per ray, on a scene dominated by descents (the sponge's empty-space skipping) and on
//! one dominated by brick samples (the noise cloud).

use std::hint::black_box;
use std::sync::Arc;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use gigavox::backend::CpuBackend;
use gigavox::brick::{BrickLayout, Voxel, sample_trilinear};
use gigavox::cache::CacheConfig;
use gigavox::mip;
use gigavox::pool::{Feedback, PoolBudget, PoolLayout};
use gigavox::producer::Producer;
use gigavox::producer::menger::MengerSponge;
use gigavox::producer::noise::NoiseCloud;
use gigavox::render::camera::Camera;
use gigavox::render::caster::CasterTables;
use gigavox::render::transfer::{TfTables, TransferFunction, Window};
use gigavox::render::{RenderSettings, View, caster};
use gigavox::session::Session;

const POOLS: PoolBudget = PoolBudget {
    node_pool_bytes: 16 << 20,
    brick_pool_bytes: 128 << 20,
};

fn converged(producer: Arc<dyn Producer>, preset: &str, size: u32) -> (Session<CpuBackend>, View) {
    let info = producer.info().clone();
    let extent = info.world_extent();
    let tf = TransferFunction::preset(preset, extent.max_element()).expect("preset");
    let view = View {
        camera: Camera::framing(extent),
        width: size,
        height: size,
        tf: Arc::new(TfTables::new(&tf)),
        window: Window::IDENTITY,
        settings: RenderSettings::default(),
    };
    let layout =
        PoolLayout::new(&info.tree, POOLS, gigavox::pool::CPU_MAX_TEXTURE_EDGE).expect("layout");
    let mut session = Session::new(
        producer,
        CpuBackend::new(info, layout),
        CacheConfig::default(),
    )
    .expect("session");
    session.render_still(&view, 64, |_| {}).expect("converges");
    (session, view)
}

fn traversal(c: &mut Criterion) {
    let mut g = c.benchmark_group("traversal");
    let size = 64;
    g.throughput(Throughput::Elements((size * size) as u64));
    let scenes: [(&str, Arc<dyn Producer>, &str); 2] = [
        (
            "sponge_2187",
            Arc::new(MengerSponge::new(27, 5).expect("sponge")),
            "sponge",
        ),
        (
            "noise_256",
            Arc::new(NoiseCloud::new(1, 2, 16, 5).expect("noise")),
            "cloud",
        ),
    ];
    for (name, producer, preset) in scenes {
        let info = producer.info().clone();
        let (session, view) = converged(producer, preset, size);
        let pools = session.backend().pools();
        let mut tables = CasterTables::default();
        // Frame numbers of the converged session's past: stamps are already set, feedback stays small.
        g.bench_function(format!("ray_cast_{name}_{size}x{size}"), |b| {
            b.iter(|| black_box(caster::render(pools, &mut tables, &info, &view, 1)))
        });
    }
    g.finish();
}

fn sampling(c: &mut Criterion) {
    let layout = BrickLayout::new(32);
    let edge = layout.edge();
    let brick: Vec<Voxel> = (0..layout.voxels())
        .map(|i| (i as u32).wrapping_mul(2_654_435_761) as Voxel)
        .collect();
    let mut state = 1u32;
    let points: Vec<[f32; 3]> = (0..1024)
        .map(|_| {
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                1.0 + (state % 32_000) as f32 / 1000.0
            };
            [next(), next(), next()]
        })
        .collect();
    let mut g = c.benchmark_group("brick");
    g.throughput(Throughput::Elements(points.len() as u64));
    g.bench_function("sample_trilinear_m32", |b| {
        b.iter(|| {
            let mut sum = 0.0f32;
            for p in &points {
                sum += sample_trilinear(black_box(&brick), edge, *p);
            }
            sum
        })
    });
    g.finish();
    // A brick's normal grid, made once per brick produced: part of every cold still.
    let mut g = c.benchmark_group("brick");
    g.throughput(Throughput::Elements(layout.voxels() as u64));
    let mut out = Vec::new();
    g.bench_function("normals_m32", |b| {
        b.iter(|| {
            gigavox::brick::normals(black_box(&brick), layout, &mut out);
            out.len()
        })
    });
    // Its macro-cell ranges, made where a brick enters a pool.
    let mut cells = Vec::new();
    g.bench_function("cell_ranges_m32", |b| {
        b.iter(|| {
            gigavox::brick::cell_ranges(black_box(&brick), layout, &mut cells);
            cells.len()
        })
    });
    // A child cell's footprints in its parent's brick, derived where a march first blends the two.
    g.bench_function("footprint_ranges_m32", |b| {
        b.iter(|| {
            gigavox::brick::footprint_ranges(black_box(&brick), layout, 2, [1, 0, 1], &mut cells);
            cells.len()
        })
    });
    g.finish();
}

fn reduction(c: &mut Criterion) {
    let mut g = c.benchmark_group("mip");
    for (n, dim) in [(2usize, 128usize), (3, 81)] {
        let src: Vec<u16> = (0..dim * dim * dim).map(|i| (i * 7919) as u16).collect();
        g.throughput(Throughput::Elements(src.len() as u64));
        g.bench_function(format!("reduce_u16_n{n}_{dim}cubed"), |b| {
            b.iter(|| mip::reduce(black_box(&src), [dim, dim, dim], n))
        });
    }
    g.finish();
}

/// One frame of cache bookkeeping on converged pools: `end_frame` with feedback naming every resident
/// tile and slot as used (the LRU stamping of a frame whose working set is the whole pool) and no
/// requests, then `begin_frame` of the next frame.
fn cache_frame(c: &mut Criterion) {
    let producer: Arc<dyn Producer> = Arc::new(NoiseCloud::new(1, 2, 16, 5).expect("noise"));
    let (mut session, _) = converged(producer, "cloud", 128);
    let (slots, tiles) = session.cache().occupancy();
    let mut frame = 1_000u32;
    let mut g = c.benchmark_group("cache");
    g.throughput(Throughput::Elements((slots + tiles) as u64));
    g.bench_function(
        format!("end_begin_frame_{slots}_slots_{tiles}_tiles"),
        |b| {
            b.iter_batched(
                || {
                    frame += 1;
                    Feedback {
                        frame,
                        used_tiles: (0..tiles).collect(),
                        used_slots: (0..slots).collect(),
                        requests: Vec::new(),
                        prefetch: Vec::new(),
                        bytes_read_back: 0,
                    }
                },
                |feedback| {
                    let cache = session.cache_mut();
                    let decision = cache.end_frame(&feedback);
                    let updates = cache.begin_frame(feedback.frame + 1);
                    black_box((decision, updates))
                },
                BatchSize::SmallInput,
            )
        },
    );
    g.finish();
}

criterion_group!(benches, traversal, sampling, reduction, cache_frame);
criterion_main!(benches);
