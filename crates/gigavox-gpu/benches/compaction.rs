//! GPU stream compaction (`compact::compact_values`, upload + compaction + readback) of a request-flag
//! array as the ray caster leaves it: 1 M entries, 1 % non-zero. Skips with one line when no adapter
//! exists (Mesa's lavapipe counts: `apt-get install mesa-vulkan-drivers`).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use gigavox_gpu::compact::{Predicate, compact_values};
use gigavox_gpu::{AdapterPreference, GpuDevice};

fn compaction(c: &mut Criterion) {
    let gpu = match GpuDevice::new(AdapterPreference::Any) {
        Ok(gpu) => gpu,
        Err(e) => {
            eprintln!("skipping GPU compaction benchmark: {e}");
            return;
        }
    };
    let len = 1 << 20;
    let values: Vec<u32> = (0..len as u32)
        .map(|i| u32::from(i.wrapping_mul(2_654_435_761) % 100 == 0))
        .collect();
    let mut g = c.benchmark_group("compact");
    g.throughput(Throughput::Elements(len as u64));
    g.sample_size(20);
    g.bench_function(
        format!("take_nonzero_1M_1pct ({})", gpu.adapter_name()),
        |b| {
            b.iter(|| {
                compact_values(&gpu, black_box(&values), Predicate::TakeNonZero, 0)
                    .expect("compacts")
            })
        },
    );
    g.finish();
}

criterion_group!(benches, compaction);
criterion_main!(benches);
