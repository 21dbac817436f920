"""OpenVDB peer: Debian's `vdb_render` on the suite's volume, written as a .vdb with python3-openvdb.

vdb_render has no transfer function, no emission and no Phong: it computes single scattering with a shadow
ray per sample. So the grid holds gigavox's extinction per world unit (the transfer function applied to
every voxel), vdb_render's absorption + scattering coefficients sum to 1 (extinction = density), the light
is a headlight from the eye like gigavox's, the primary step is gigavox's step in voxels, and the cutoff
is gigavox's termination. The suite compares it with gigavox without shading (pure emission-absorption,
the closest gigavox has). vdb_render keeps no state between frames: every frame is a process that loads
the file, so first frame = warm frame = one process; its own "render" time (-v) is reported as warm.
"""

import os
import re
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


def resample_isotropic(density, spacing):
    """vdb_render's volume ray intersector supports uniform voxels only: resample the (z, y, x) array
    linearly along every axis whose spacing exceeds the smallest one, keeping the world box (to within a
    voxel). Returns the array and the uniform spacing."""
    import numpy as np

    s_min = min(spacing)
    for axis_xyz, s in enumerate(spacing):
        if s <= s_min * (1 + 1e-6):
            continue
        axis = 2 - axis_xyz  # the array is (z, y, x)
        n = density.shape[axis]
        m = max(1, int(round(n * s / s_min)))
        # New voxel centres in old index space (voxel i centred at i + 1/2).
        pos = np.clip((np.arange(m) + 0.5) * (s_min / s) - 0.5, 0.0, n - 1.0)
        i0 = np.floor(pos).astype(np.int64)
        i1 = np.minimum(i0 + 1, n - 1)
        f = (pos - i0).astype(np.float32)
        shape = [1, 1, 1]
        shape[axis] = m
        f = f.reshape(shape)
        density = np.take(density, i0, axis=axis) * (1 - f) + np.take(density, i1, axis=axis) * f
    return np.ascontiguousarray(density, dtype=np.float32), s_min


def main():
    a, spec = common.parse_args()
    try:
        import numpy as np
        try:
            import pyopenvdb as vdb
        except ImportError:
            import openvdb as vdb
    except ImportError:
        common.absent("python3-openvdb")

    arr = common.load_volume(spec)
    # Extinction per world unit for every stored scalar, through gigavox's window and function.
    lut_s = np.arange(65536, dtype=np.float64)
    x = np.clip(spec["window_scale"] * (lut_s / 65535.0) + spec["window_offset"], 0.0, 1.0)
    pts = np.array(spec["tf"], dtype=np.float64)
    sigma_lut = np.interp(x, pts[:, 0], pts[:, 4]).astype(np.float32)
    density = sigma_lut[arr]  # z, y, x
    spacing = list(spec["spacing"])
    resampled = len(set(spacing)) > 1
    if resampled:
        density, s_uniform = resample_isotropic(density, spacing)
        spacing = [s_uniform] * 3
    grid = vdb.FloatGrid()
    grid.name = "density"
    grid.copyFromArray(np.ascontiguousarray(density.transpose(2, 1, 0)), tolerance=0.0)
    del density
    sx, sy, sz = spacing
    # Row-vector convention: index (i,j,k) maps to (i+1/2, j+1/2, k+1/2) * spacing, gigavox's centres.
    grid.transform = vdb.createLinearTransform(
        [[sx, 0, 0, 0], [0, sy, 0, 0], [0, 0, sz, 0], [sx / 2, sy / 2, sz / 2, 1]]
    )
    path = os.path.join(spec["dir"], "volume.vdb")
    vdb.write(path, grids=[grid])
    del grid

    step_voxels = spec["step"] / max(spacing)
    eye = spec["eye"]
    target = spec["target"]
    light = [e - t for e, t in zip(eye, target)]
    n = sum(c * c for c in light) ** 0.5
    light = [c / n for c in light]
    image = a.name + ".png"
    cmd = [
        "vdb_render", path, os.path.join(spec["dir"], image),
        "-res", f"{spec['width']}x{spec['height']}",
        "-camera", "perspective",
        "-fov", str(spec["fov_y_degrees"]),
        "-translate", ",".join(map(str, eye)),
        "-lookat", ",".join(map(str, target)),
        "-up", ",".join(map(str, spec["up"])),
        "-absorb", "0.25,0.25,0.25",
        "-scatter", "0.75,0.75,0.75",
        "-light", ",".join(map(str, light)) + ",1,1,1",
        "-step", f"{step_voxels:.4g}",
        "-cutoff", f"{1.0 - spec['termination_opacity']:.4g}",
        "-cpus", "0",
        "-v",
    ]
    first, warm = [], []
    for _ in range(spec["runs"]):
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True)
        first.append((time.perf_counter() - t0) * 1e3)
        if out.returncode != 0:
            print(out.stderr.strip().splitlines()[-1:] or "vdb_render failed", file=sys.stderr)
            sys.exit(1)
        # -v prints "ray-tracing <grid>..." then "...completed in <seconds> sec": the render alone.
        m = re.search(r"ray-tracing[^\n]*\n[^\n]*completed in ([0-9.eE+-]+) sec", out.stdout + out.stderr)
        if m:
            warm.append(float(m.group(1)) * 1e3)
    os.remove(path)  # as large as the volume in floats; rebuilt by the next run
    version = subprocess.run(["vdb_render", "-version"], capture_output=True, text=True)
    settings = (
        f"vdb_render: grid = gigavox extinction per world unit, absorb 0.25 + scatter 0.75 (extinction = "
        f"density), headlight, -step {step_voxels:.3g} voxels (gigavox's step), shadow step 3 voxels, "
        f"cutoff {1.0 - spec['termination_opacity']:.3g}; differs: single scattering with a shadow ray per "
        f"sample, grey (no transfer-function colour), no Phong; compared with gigavox shading none"
    )
    if resampled:
        settings += (
            f"; the anisotropic grid (spacing {spec['spacing']}) is resampled linearly to uniform "
            f"{spacing[0]:.4g} voxels (vdb_render's intersector supports uniform voxels only)"
        )
    notes = "" if warm else "warm: vdb_render printed no render time; first frame = whole process"
    common.report(
        spec,
        a.name,
        (version.stdout or version.stderr).strip().splitlines()[0] if (version.stdout or version.stderr) else "vdb_render",
        settings,
        first,
        warm,
        image,
        notes,
    )


if __name__ == "__main__":
    main()
