#!/usr/bin/env bash
# gigavox against OpenVDB's vdb_render on the same fog volume, camera, step, light and shadow step:
# times (cold and warm) and an image comparison. Issue 29; results in BENCHMARKS.md.
#
#   crates/gigavox-bench/scripts/vdb_render.sh [N]
#
# N is the cloud's resolution (default 256; 1024 for the large one). Environment (defaults in brackets):
#   GIGAVOX   the release binary [target/release/gigavox, or $CARGO_TARGET_DIR/release/gigavox]
#   CACHE     where the cloud and its generator are kept [${XDG_CACHE_HOME:-~/.cache}/gigavox-bench/vdb]
#   OUT       results [/tmp/vdb-bench-N]
#   SIZE      image edge in pixels [512]      STEP    primary and shadow step, voxels [1]
#   RUNS      runs of each timed case [3]     FRAMES  orbit frames of the warm run [120] (one turn)
#   THREADS   threads of both renderers [2]   SIGMA   extinction per world unit at density 1 [25]
#   ALBEDO    [0.8]                           LIGHT   direction towards the light [-0.5,0.8,0.35]
#   WARMUP    orbit frames left out of the warm median [10]
#   VDB_RUNS  runs of vdb_render [RUNS]       SOFT    1: also time gigavox's default 4° soft shadows [1]
#   PYTHON    the Python with numpy and Pillow [python3]
#
# Needs: libopenvdb-tools (vdb_render), libopenvdb-dev libtbb-dev libimath-dev libboost-dev g++ (to build
# the cloud generator vdb_cloud.cpp), python3 with numpy and Pillow (the comparison).
#
# How the two models are matched (crates/gigavox/src/render/light.rs; OpenVDB's VolumeRender in
# tools/RayTracer.h):
# - vdb_render: optical depth per voxel of path = (absorb + scatter)·density, radiance per sample
#   lightColour·scatter/(scatter+absorb)·T_light·T_eye·(1 − exp(−σΔ)), no phase function (isotropic, 4πp = 1),
#   no ambient, shadow rays marched towards -light (the direction TOWARDS the light, as gigavox's
#   --light) at -shadowstep voxels, their optical depth divided by (1 + t·gain): -gain 0 makes it a
#   plain exp(−∫σ). Black background (its film starts at 0), linear 8-bit PPM (255·value, truncated).
# - gigavox: --shading scatter with --phase 0 --ambient 0 --emission 0, the light's colour 1,1,1, a
#   transfer function over --window 0,1 that is linear in density: extinction SIGMA·v per world unit
#   (= (absorb+scatter)·v per voxel with absorb+scatter = SIGMA/N) and albedo ALBEDO = scatter/(scatter+
#   absorb); --background 0,0,0,1 (opaque black, so the PNG's RGB is composited like vdb_render's);
#   --step STEP (gigavox's shadow cones step at the primary step of the level they read, so vdb_render's
#   -shadowstep is set to the same STEP). Camera: the same eye, target, up; gigavox's --fov is vertical,
#   vdb_render's -fov horizontal: equal on a square image.
# - Cutoffs: vdb_render skips samples of density below -cutoff and stops a ray when |T_rgb|² < cutoff
#   (T < 0.0058 at 1e-4); gigavox stops at opacity --termination 0.995 and a shadow at T < 1e-4.
set -euo pipefail
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"

N="${1:-256}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
GIGAVOX="${GIGAVOX:-${CARGO_TARGET_DIR:-$ROOT/target}/release/gigavox}"
CACHE="${CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/gigavox-bench/vdb}"
OUT="${OUT:-/tmp/vdb-bench-$N}"
SIZE="${SIZE:-512}" STEP="${STEP:-1}" RUNS="${RUNS:-3}" FRAMES="${FRAMES:-120}" THREADS="${THREADS:-2}"
SIGMA="${SIGMA:-25}" ALBEDO="${ALBEDO:-0.8}" LIGHT="${LIGHT:--0.5,0.8,0.35}" WARMUP="${WARMUP:-10}"
VDB_RUNS="${VDB_RUNS:-$RUNS}" SOFT="${SOFT:-1}"
PY="${PYTHON:-python3}"
EYE=0.5,0.5,2.4 TARGET=0.5,0.5,0.5 UP=0,1,0 FOV=30

command -v vdb_render >/dev/null || { echo "vdb_render is not installed (apt-get install libopenvdb-tools)" >&2; exit 3; }
[ -x "$GIGAVOX" ] || { echo "no gigavox binary at $GIGAVOX (cargo build --release -p gigavox-cli)" >&2; exit 3; }
mkdir -p "$CACHE" "$OUT"

# The cloud, made once per resolution.
VDB="$CACHE/cloud$N.vdb"
if [ ! -s "$VDB" ]; then
    if [ ! -x "$CACHE/vdb_cloud" ] || [ "$HERE/vdb_cloud.cpp" -nt "$CACHE/vdb_cloud" ]; then
        g++ -std=c++17 -O2 "$HERE/vdb_cloud.cpp" -lopenvdb -ltbb -lImath-3_1 -o "$CACHE/vdb_cloud"
    fi
    start=$(date +%s.%N)
    "$CACHE/vdb_cloud" "$N" "$VDB"
    echo "cloud written in $(echo "$(date +%s.%N) - $start" | bc) s: $(du -h "$VDB" | cut -f1) $VDB"
fi

# vdb_render's coefficients per voxel, gigavox's transfer function per world unit.
coef=$(echo "scale=8; $SIGMA / $N" | bc)
scat=$(echo "scale=8; $coef * $ALBEDO" | bc)
absb=$(echo "scale=8; $coef - $scat" | bc)
cat > "$OUT/tf.json" <<EOF
{"points": [[0.0, $ALBEDO, $ALBEDO, $ALBEDO, 0.0], [1.0, $ALBEDO, $ALBEDO, $ALBEDO, $SIGMA]]}
EOF

# gigavox renders the active bounding box in a box [0, extent] (voxel i's centre at (i + ½)·voxel, i from
# the box's first voxel); vdb_render in the file's world (voxel i's centre at i·voxel). The same camera for
# gigavox is vdb_render's moved by the box's corner, (bbox_min − ½)/N.
read -r EYE_GV TARGET_GV <<< "$("$GIGAVOX" info "$VDB" | "$PY" -c '
import re, sys
n, eye, target = int(sys.argv[1]), sys.argv[2], sys.argv[3]
line = next(l for l in sys.stdin if l.startswith("density"))
lo = [int(v) for v in re.search(r"\[(-?\d+), (-?\d+), (-?\d+)\]\.\.", line).groups()]
shift = lambda p: ",".join("%.9g" % (float(c) - (l - 0.5) / n) for c, l in zip(p.split(","), lo))
print(shift(eye), shift(target))
' "$N" "$EYE" "$TARGET")"

VDB_ARGS=(-res "${SIZE}x${SIZE}" -camera perspective -fov "$FOV" -translate "$EYE" -lookat "$TARGET" -up "$UP"
    -absorb "$absb,$absb,$absb" -scatter "$scat,$scat,$scat" -light "$LIGHT,1,1,1" -gain 0
    -step "$STEP" -shadowstep "$STEP" -cutoff 0.0001 -cpus "$THREADS" -v)
GV_ARGS=(--backend cpu --threads "$THREADS" --size "${SIZE}x${SIZE}" --eye "$EYE_GV" --target "$TARGET_GV" --up "$UP"
    --fov "$FOV" --tf "$OUT/tf.json" --window 0,1 --shading scatter --light "$LIGHT,1,1,1" --phase 0
    --ambient 0 --emission 0 --step "$STEP" --spp 1 --termination 0.995 --background 0,0,0,1)
# Extra gigavox flags (e.g. GIGAVOX_EXTRA="--lod-bias 0.001" to force the finest level).
read -r -a GV_EXTRA <<< "${GIGAVOX_EXTRA:-}"

now() { date +%s.%N; }
since() { echo "($(date +%s.%N) - $1) * 1000" | bc; }

{
    echo "date: $(date -u '+%Y-%m-%d %H:%M UTC')"
    echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cores, $(free -g | awk '/Mem:/{print $2}') GiB"
    echo "gigavox: $GIGAVOX ($(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo '?'))"
    echo "vdb_render: $(vdb_render -version | head -1)"
    echo "volume: $VDB ($(du -h "$VDB" | cut -f1)); N=$N size=$SIZE step=$STEP sigma=$SIGMA albedo=$ALBEDO light=$LIGHT"
    echo "vdb_render ${VDB_ARGS[*]}"
    echo "gigavox render $VDB ${GV_ARGS[*]} ${GV_EXTRA[*]}"
} | tee "$OUT/setup.txt"

results="$OUT/times.tsv"
echo -e "case\trun\twall_ms\tinternal_ms\tnote" > "$results"

# vdb_render: one process per frame (it keeps nothing between frames); -v prints the render alone.
for r in $(seq 1 "$VDB_RUNS"); do
    t=$(now)
    log=$(vdb_render "$VDB" "$OUT/vdb_render.ppm" "${VDB_ARGS[@]}" 2>&1)
    wall=$(since "$t")
    render=$(echo "$log" | awk '/ray-tracing/{f=1} f && /completed in/{print $(NF-1) * 1000; exit}')
    echo -e "vdb_render\t$r\t$wall\t$render\trender only (-v)" >> "$results"
    echo "vdb_render run $r: process $wall ms, render $render ms"
done

# gigavox cold: a fresh process renders the converged still from the file (read, tree built, bricks
# produced on demand); "rendering" is the ray casting over all passes.
cold() {
    local name="$1"; shift
    for r in $(seq 1 "$RUNS"); do
        t=$(now)
        log=$("$GIGAVOX" render "$VDB" "${GV_ARGS[@]}" "${GV_EXTRA[@]}" "$@" -o "$OUT/$name.png" \
            --stats "$OUT/$name.stats.json" 2>&1 | tail -1)
        wall=$(since "$t")
        casting=$(echo "$log" | grep -o "rendering [0-9.]* ms" | grep -o "[0-9.]*")
        still=$(echo "$log" | grep -o "in [0-9.]* s," | grep -o "[0-9.]*")
        echo -e "$name-cold\t$r\t$wall\t$casting\tstill $still s; $(echo "$log" | grep -o '[0-9]* passes')" >> "$results"
        echo "gigavox $name cold run $r: process $wall ms, still $still s, casting $casting ms"
    done
}

# gigavox warm: an orbit of FRAMES frames (1/FRAMES of a turn apart, the suite's warm step at 120), the
# median frame time after WARMUP frames (the pools filled by then: see the requests column).
warm() {
    local name="$1"; shift
    for r in $(seq 1 "$RUNS"); do
        rm -rf "$OUT/$name-orbit"
        "$GIGAVOX" render "$VDB" "${GV_ARGS[@]}" "${GV_EXTRA[@]}" "$@" --path orbit --frames "$FRAMES" \
            --out-dir "$OUT/$name-orbit" 2>&1 | tail -1
        cp "$OUT/$name-orbit/frames.csv" "$OUT/$name-orbit-$r.csv"
        read -r med cast req settled <<< "$("$PY" - "$OUT/$name-orbit/frames.csv" "$WARMUP" <<'EOF'
import csv, statistics, sys
every = list(csv.DictReader(open(sys.argv[1])))
rows = every[int(sys.argv[2]):]
# Cold, interactively: the elapsed time at the end of the first frame after which nothing was requested
# or produced (every brick the view wants resident, the light traced for them).
settled = next((float(r["elapsed"]) * 1e3 for i, r in enumerate(every)
                if i > 0 and int(r["requests"]) == 0 and int(r["bricks_produced"]) == 0), float("nan"))
print(statistics.median(float(r["seconds"]) * 1e3 for r in rows),
      statistics.median(float(r["render_seconds"]) * 1e3 for r in rows),
      sum(int(r["requests"]) for r in rows), settled)
EOF
)"
        echo -e "$name-warm\t$r\t$med\t$cast\tmedian of frames $WARMUP..$((FRAMES - 1)); requests in them: $req" >> "$results"
        echo -e "$name-settled\t$r\t$settled\t$settled\tinteractive frames from the start until nothing is missing" >> "$results"
        echo "gigavox $name warm run $r: median frame $med ms (casting $cast ms), $req requests after warm-up"
        # Keep frame 0 (the start view, 1 pass) and the csv; drop the other frames.
        find "$OUT/$name-orbit" -name 'frame_*.png' ! -name 'frame_0000.png' -delete
    done
}

cold hard --shadow-cone 0
warm hard --shadow-cone 0
if [ "$SOFT" = 1 ]; then
    cold soft
    warm soft
fi
# The same orbit without shadows: what the light cache leaves of their cost in the interactive loop.
warm unshadowed --shadow-cone off

"$PY" - "$results" <<'EOF' | tee "$OUT/summary.txt"
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1]), delimiter="\t"))
med = {}
for case in dict.fromkeys(r["case"] for r in rows):
    rs = [r for r in rows if r["case"] == case]
    w = statistics.median(float(r["wall_ms"]) for r in rs)
    i = statistics.median(float(r["internal_ms"]) for r in rs if r["internal_ms"])
    med[case] = (w, i)
    print(f"{case}: median wall {w:.0f} ms, internal {i:.0f} ms over {len(rs)} runs "
          f"({', '.join('%.0f' % float(r['wall_ms']) for r in rs)})")
vw, vr = med["vdb_render"]
for name in ("hard", "soft"):
    if f"{name}-cold" in med:
        cw, _ = med[f"{name}-cold"]
        ww, _ = med[f"{name}-warm"]
        sw, _ = med[f"{name}-settled"]
        print(f"{name}: cold ratio (vdb_render process / gigavox process) {vw / cw:.2f}x; "
              f"warm ratio (vdb_render render / gigavox warm frame) {vr / ww:.2f}x; "
              f"settled ratio (vdb_render process / gigavox frames until settled) {vw / sw:.2f}x")
EOF

imgs=("$OUT/hard.png")
[ "$SOFT" = 1 ] && imgs+=("$OUT/soft.png")
"$PY" "$HERE/vdb_compare.py" "$OUT/vdb_render.ppm" "${imgs[@]}" --side "$OUT/side.png" --json "$OUT/compare.json" \
    | tee -a "$OUT/summary.txt"
echo "results in $OUT (side by side: $OUT/side.png)"
