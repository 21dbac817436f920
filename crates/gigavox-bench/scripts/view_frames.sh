#!/usr/bin/env bash
# Frame times of the interactive viewer during a scripted fly-through, and the time from the camera
# stopping to the converged full-resolution view:
#   crates/gigavox-bench/scripts/view_frames.sh GIGAVOX_BIN SOURCE WxH [more `gigavox view` options]
# runs `xvfb-run gigavox view SOURCE --size WxH --script <orbit> --exit-when-converged --record …` three
# times (RUNS, default 3) and prints, over the moving frames of all runs, the median, p95 and p99 frame time (the frame's
# wall time on the render worker: producing what is ready, casting the rays, reading the feedback), the
# resolution scales used, and the median time to converge after the script's last move (the 150 ms the
# viewer waits for the camera to settle, then the still: every pass and --spp sub-pixel sample).
# The script orbits 90° in 3° steps, one step per rendered frame, then dollies in 2× over 30 frames.
set -euo pipefail
bin="$1" source="$2" size="$3"
shift 3
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
out="$(mktemp -d)"
python3 - "$out/script.json" <<'PY'
import json, sys
steps = [{"at_frame": i, "orbit": [3, 0]} for i in range(30)]
steps += [{"at_frame": 30 + i, "zoom": 2 ** (1 / 30)} for i in range(30)]
json.dump(steps, open(sys.argv[1], "w"))
PY
for run in $(seq "${RUNS:-3}"); do
    xvfb-run -a -s "-screen 0 2560x1600x24" "$bin" view "$source" --size "$size" \
        --script "$out/script.json" --exit-when-converged --max-frames 100000 \
        --record "$out/frames_$run.csv" "$@" >/dev/null 2>"$out/stderr_$run" \
        || { cat "$out/stderr_$run"; exit 1; }
done
python3 - "$size" "$out"/frames_*.csv <<'PY'
import csv, statistics, sys
full_w = int(sys.argv[1].split("x")[0])
last_move = 59  # the frame of the script's last step
moving, scales, converge = [], [], []
for path in sys.argv[2:]:
    rows = list(csv.DictReader(open(path)))
    for r in rows[: last_move + 1]:
        assert r["still"] == "0", "the script's frames are interactive"
        moving.append(float(r["seconds"]) * 1e3)
        scales.append(int(r["width"]) / full_w)
    converge.append(float(rows[-1]["elapsed"]) - float(rows[last_move]["elapsed"]))
moving.sort()
q = lambda p: moving[min(len(moving) - 1, int(p * len(moving)))]
print(f"moving frames: {len(moving)} over {len(sys.argv) - 2} runs; frame time median {statistics.median(moving):.1f} ms, "
      f"p95 {q(0.95):.1f} ms, p99 {q(0.99):.1f} ms")
print(f"resolution scale while moving: median {statistics.median(scales):.3f}, "
      f"min {min(scales):.3f}, max {max(scales):.3f}")
print(f"camera stopped → converged: median {statistics.median(converge):.2f} s "
      f"({', '.join(f'{c:.2f}' for c in converge)})")
PY
rm -rf "$out"
