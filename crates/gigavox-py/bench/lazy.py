"""Lazy volumes against numpy: the first and a repeated render of the same CT through a zarr v3 array and a
dask array, against the same voxels as a numpy array (BENCHMARKS.md, "Python: lazy reads").

    python crates/gigavox-py/bench/lazy.py [--runs 5] [--size 256] [--chunks 64]

The volume is the Stanford CT bunny from ../shared/data (512 × 512 × 361 int16), reduced 2× per axis
to 256 × 256 × 181 (a CT of the size users reported), or a synthetic volume of that shape when the data
is absent. Each run takes a fresh volume and Renderer per source (cold: every brick is read), renders a
converged still, then renders it again on the same Renderer (warm: nothing is read). It reports medians
over the runs and each lazy source's ratio to numpy in the same run; "reads" counts the Python slicing
calls one first render makes.
"""

import argparse
import os
import pathlib
import statistics
import tempfile
import time

import numpy as np

import gigavox

REPO = pathlib.Path(__file__).resolve().parents[3]
BUNNY = REPO.parent / "shared" / "data" / "bunny" / "bunny_512x512x361_int16le.raw.zst"


def load_ct():
    if BUNNY.is_file():
        import zstandard

        raw = zstandard.ZstdDecompressor().stream_reader(BUNNY.open("rb")).read()
        full = np.frombuffer(raw, "<i2").reshape(361, 512, 512)
        small = full[::2, ::2, ::2].astype(np.int16)
        return np.maximum(small, 0), "bunny CT 256×256×181 int16 (every 2nd voxel)", (1.0, 0.675782, 0.675782)
    z, y, x = np.indices((181, 256, 256), dtype=np.float32)
    v = 1500 + 1200 * np.sin(x / 9) * np.cos(y / 7) * np.sin(z / 11)
    return v.astype(np.int16), "synthetic 256×256×181 int16", (1.0, 1.0, 1.0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--chunks", type=int, default=64)
    a = p.parse_args()
    data, what, spacing = load_ct()
    tmp = tempfile.mkdtemp()
    import dask.array as da
    import zarr

    path = os.path.join(tmp, "ct.zarr")
    z = zarr.create_array(path, shape=data.shape, chunks=(a.chunks,) * 3, dtype=data.dtype)
    z[:] = data
    sources = {
        "numpy": lambda: gigavox.Volume.from_numpy(data, spacing=spacing),
        "zarr": lambda: gigavox.Volume.from_array(zarr.open_array(path, mode="r"), spacing=spacing),
        "dask": lambda: gigavox.Volume.from_array(da.from_array(zarr.open_array(path, mode="r")),
                                                  spacing=spacing),
    }
    args = dict(size=(a.size, a.size), spp=1, tf="bone", window=(0, 4095))
    cam = None
    times = {name: {"cold": [], "warm": [], "reads": []} for name in sources}
    reference = None
    for _ in range(a.runs):
        for name, make in sources.items():
            vol = make()
            if cam is None:
                cam = gigavox.Camera.framing(vol, up=(0, 0, -1))
            r = gigavox.Renderer(vol, backend="cpu")
            t0 = time.perf_counter()
            img = r.render(cam, **args)
            t1 = time.perf_counter()
            times[name]["reads"].append(r.stats["reads"] or 0)
            r.render(cam, **args)
            t2 = time.perf_counter()
            times[name]["cold"].append(t1 - t0)
            times[name]["warm"].append(t2 - t1)
            if reference is None:
                reference = np.asarray(img)
            assert np.abs(np.asarray(img).astype(int) - reference.astype(int)).max() <= 2, name
    print(f"{what}, chunks {a.chunks}³, {a.size}² still, spp 1, CPU backend, {os.cpu_count()} cores, "
          f"{a.runs} runs (medians)")
    print(f"{'source':8} {'first render s':>15} {'× numpy':>8} {'repeat s':>10} {'× numpy':>8} {'reads':>7}")
    base = {k: statistics.median(times["numpy"][k]) for k in ("cold", "warm")}
    for name, t in times.items():
        cold, warm = statistics.median(t["cold"]), statistics.median(t["warm"])
        ratio_cold = statistics.median(c / n for c, n in zip(t["cold"], times["numpy"]["cold"]))
        ratio_warm = statistics.median(w / n for w, n in zip(t["warm"], times["numpy"]["warm"]))
        print(f"{name:8} {cold:15.2f} {ratio_cold:8.2f} {warm:10.2f} {ratio_warm:8.2f} "
              f"{int(statistics.median(t['reads'])):7d}")
    del base


if __name__ == "__main__":
    main()
