"""Shared by the peer scripts: read the suite's spec.json, sample gigavox's transfer function, report.

The spec (written by `gigavox bench`) describes the volume (volume.raw: u16 little-endian, x fastest;
v/65535 is gigavox's normalised value), the window x = clamp(scale*v + offset, 0, 1), the transfer
function [x, r, g, b, extinction per world unit], the camera, the image size, the world step and the
number of runs. A script writes <name>.png and <name>.json beside spec.json.
"""

import argparse
import json
import math
import os
import sys


def parse_args(extra=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--spec", required=True)
    p.add_argument("--name", required=True)
    if extra:
        extra(p)
    a = p.parse_args()
    with open(a.spec) as f:
        spec = json.load(f)
    spec["dir"] = os.path.dirname(os.path.abspath(a.spec))
    return a, spec


def tf_eval(spec, x):
    """Colour and extinction of gigavox's transfer function at coordinate x (clamped at the ends)."""
    pts = spec["tf"]
    if x <= pts[0][0]:
        return pts[0][1:4], pts[0][4]
    if x >= pts[-1][0]:
        return pts[-1][1:4], pts[-1][4]
    for a, b in zip(pts, pts[1:]):
        if a[0] <= x <= b[0]:
            f = (x - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 1.0
            lerp = lambda u, v: u + (v - u) * f
            return [lerp(a[i], b[i]) for i in (1, 2, 3)], lerp(a[4], b[4])
    return pts[-1][1:4], pts[-1][4]


def x_of_scalar(spec, s):
    """Transfer-function coordinate of stored scalar s (0..65535)."""
    return min(1.0, max(0.0, spec["window_scale"] * (s / 65535.0) + spec["window_offset"]))


def scalar_samples(spec, count=512):
    """(scalar, rgb, extinction) at `count` scalars spanning 0..65535, plus every control point's own
    scalar, so piecewise-linear peers reproduce gigavox's function at least at its control points."""
    scalars = {round(65535.0 * i / (count - 1), 3) for i in range(count)}
    sc, off = spec["window_scale"], spec["window_offset"]
    if sc != 0:
        for p in spec["tf"]:
            s = 65535.0 * (p[0] - off) / sc
            if 0 <= s <= 65535:
                scalars.add(round(s, 3))
    out = []
    for s in sorted(scalars):
        rgb, sigma = tf_eval(spec, x_of_scalar(spec, s))
        out.append((s, rgb, sigma))
    return out


def load_volume(spec):
    import numpy as np

    dx, dy, dz = spec["dims"]
    data = np.fromfile(os.path.join(spec["dir"], spec["raw"]), dtype="<u2")
    return data.reshape(dz, dy, dx)


def report(spec, name, renderer, settings, first_ms, warm_ms, image, notes="", reference=None):
    """Writes <name>.json. `reference`: the same view rendered at SUPERSAMPLE× the size (4×4 samples
    per pixel), which the suite filters down and compares `image` with."""
    with open(os.path.join(spec["dir"], name + ".json"), "w") as f:
        json.dump(
            {
                "renderer": renderer,
                "settings": settings,
                "first_frame_ms": first_ms,
                "warm_ms": warm_ms,
                "image": image,
                "reference": reference,
                "notes": notes,
            },
            f,
            indent=1,
        )


#: The reference's samples per pixel along each axis (crates/gigavox-bench/src/quality.rs).
SUPERSAMPLE = 4


def absent(what):
    print(f"{what} is not installed here", file=sys.stderr)
    sys.exit(3)
