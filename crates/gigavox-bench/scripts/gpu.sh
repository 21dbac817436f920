#!/usr/bin/env bash
# The GPU cases of the benchmark suite on whatever adapter this machine has: the 19683³ Menger sponge and
# a 2048³ store at 512×512 and 1920×1080, cold and warm, and the fractal dive into the sponge
# (`gigavox bench --gpu-only`). Writes OUT/bench.json and OUT/bench.md in the suite's format, the
# adapter named in the machine line, and prints the table.
#
#   crates/gigavox-bench/scripts/gpu.sh [OUT]          OUT defaults to gpu-bench
#
# Environment:
#   GIGAVOX_GPU_BENCH_STORE=S   time the store S (a folder or URL) instead of converting the sphere
#   GIGAVOX_GPU_BENCH_QUICK=1   the suite's quick sizes (256×256 and 480×270) and 3 runs per case
#
# Wall time on a 16-core machine with a real GPU: the release build (a few minutes from clean), the
# 2048³ sphere's conversion once (cached in OUT/cache), then about a minute of cases. On lavapipe the
# cases alone take far longer: that adapter runs the shaders on the CPU.
set -euo pipefail
root=$(cd "$(dirname "$0")/../../.." && pwd)
out=${1:-gpu-bench}
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
cd "$root"
start=$(date +%s)
cargo build --release --locked -p gigavox-cli
bin="$root/target/release/gigavox"
store=${GIGAVOX_GPU_BENCH_STORE:-$out/cache/sphere-2048.zarr}
if [[ "$store" != *://* && ! -f "$store/zarr.json" ]]; then
    mkdir -p "$(dirname "$store")"
    "$bin" convert sphere "$store" --dims 2048,2048,2048 --dtype u16
fi
quick=()
if [[ "${GIGAVOX_GPU_BENCH_QUICK:-0}" == 1 ]]; then
    quick=(--quick)
fi
"$bin" bench --gpu-only --scenes sponge --store "$store" --out "$out" "${quick[@]}"
echo "gpu.sh: $(($(date +%s) - start)) s in all; results in $out"
