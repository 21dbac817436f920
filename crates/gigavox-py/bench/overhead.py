"""Python call overhead vs the CLI for the same render (BENCHMARKS.md, "Python").

    python crates/gigavox-py/bench/overhead.py [--runs 7] [--bin PATH]

For each case, alternating runs: the CLI (`gigavox render ... --stats`, a fresh process each time) and
the Python call (a fresh Renderer each time, in this process). "render" is the library's own time for
the converged still (`seconds_total` in the stats, the same counter both ways); "wall" is the whole
call — for the CLI the process from exec to exit (startup, scene setup, PNG and JSON writes), for
Python `Renderer(...)` + `render(...)` returning the numpy image (for the numpy case also
`Volume.from_numpy`, as the CLI's wall includes reading the raw file). "wall − render" is the
overhead of each path around the same library call (median of the per-run differences).
"""

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

import numpy as np

import gigavox


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=7)
    p.add_argument("--bin", default=os.environ.get("GIGAVOX_BIN", "target/release/gigavox"))
    a = p.parse_args()
    tmp = tempfile.mkdtemp()
    rng = np.random.default_rng(0)
    data = (np.indices((128, 128, 128)).sum(0) % 200).astype(np.uint8) + rng.integers(0, 50, (128,) * 3, np.uint8)
    raw = os.path.join(tmp, "v.raw")
    data.tofile(raw)
    cases = [
        ("sponge 5 levels, 256×256, spp 1", ["sponge", "--levels", "5"], lambda: gigavox.scene("sponge", levels=5)),
        ("numpy 128³ u8, 256×256, spp 1", [raw, "--dims", "128,128,128", "--dtype", "u8"],
         lambda: gigavox.Volume.from_numpy(data)),
    ]
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", tmp))
    print("| case | CLI wall | CLI render | CLI wall − render | Python wall | Python render | Python wall − render |")
    print("|---|---|---|---|---|---|---|")
    for name, cli_args, make in cases:
        cw, cr, pw, pr = [], [], [], []
        for _ in range(a.runs):
            stats = os.path.join(tmp, "s.json")
            t = time.perf_counter()
            subprocess.run([a.bin, "render", *cli_args, "--size", "256x256", "--spp", "1", "--backend", "cpu",
                            "-o", os.path.join(tmp, "o.png"), "--stats", stats], check=True, env=env,
                           capture_output=True)
            cw.append(time.perf_counter() - t)
            with open(stats) as f:
                cr.append(json.load(f)["seconds_total"])
            t = time.perf_counter()
            r = gigavox.Renderer(make(), backend="cpu")
            r.render(size=(256, 256), spp=1)
            pw.append(time.perf_counter() - t)
            pr.append(r.stats["seconds_total"])
        m = lambda v: statistics.median(v) * 1e3  # noqa: E731
        co = [w - r for w, r in zip(cw, cr)]
        po = [w - r for w, r in zip(pw, pr)]
        print(f"| {name} | {m(cw):.0f} ms | {m(cr):.0f} ms | {m(co):.0f} ms | {m(pw):.0f} ms | {m(pr):.0f} ms | "
              f"{m(po):.0f} ms |")


if __name__ == "__main__":
    main()
