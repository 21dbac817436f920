"""Interop between gigavox stores and the Python OME-Zarr stack (zarr-python v3, ome-zarr-py).

check STORE RAW X Y Z DTYPE N [UNIT]
                                open a gigavox-written store with zarr-python and ome-zarr-py; check the
                                multiscales metadata (scale/translation per level, the axes' UNIT or
                                none), that the root's only children are the levels' arrays (no group a
                                generic reader would open instead), the omero window (the data's 0.5th
                                and 99.5th percentiles, nearest rank) and the values of level 0 (= RAW)
                                and level 1 (= box filter of level 0).
write OUT RAW                   write a 2-level OME-Zarr 0.5 image with ome-zarr-py (uint16, 30x20x12,
                                chunks 8^3), and its level-0 voxels to RAW (little-endian u16, x fastest),
                                for gigavox to read.
Exits non-zero with a message on any mismatch.
"""

import sys

import numpy as np
import zarr


def box_reduce(a, n):
    """gigavox::mip::reduce: mean of the in-bounds children, integers rounded half away from zero."""
    out_shape = tuple(-(-s // n) for s in a.shape)
    total = np.zeros(out_shape, dtype=np.float64)
    count = np.zeros(out_shape, dtype=np.float64)
    for dz in range(n):
        for dy in range(n):
            for dx in range(n):
                part = a[dz::n, dy::n, dx::n].astype(np.float64)
                total[: part.shape[0], : part.shape[1], : part.shape[2]] += part
                count[: part.shape[0], : part.shape[1], : part.shape[2]] += 1
    mean = total / count
    if np.issubdtype(a.dtype, np.integer):
        return (np.sign(mean) * np.floor(np.abs(mean) + 0.5)).astype(a.dtype)
    return mean.astype(a.dtype)


def fail(msg):
    print(f"check_store.py: {msg}", file=sys.stderr)
    sys.exit(1)


def nearest_rank(values, p):
    """The p-th percentile of values by nearest rank: sorted[floor(p/100·(count−1) + ½)]."""
    v = np.sort(values.ravel().astype(np.float64))
    return v[int(np.floor(p / 100.0 * (len(v) - 1) + 0.5))]


def check(store, raw, dims, dtype, n, unit=None):
    from ome_zarr.io import parse_url
    from ome_zarr.reader import Multiscales, Reader

    x, y, z = dims
    src = np.fromfile(raw, dtype=np.dtype(dtype).newbyteorder("<")).reshape(z, y, x)
    root = zarr.open_group(store, mode="r")
    ome = root.attrs["ome"]
    if ome["version"] != "0.5":
        fail(f"ome version {ome['version']}")
    ms = ome["multiscales"][0]
    spacing = root.attrs["gigavox"]["spacing"]  # x, y, z
    for k, ds in enumerate(ms["datasets"]):
        t = {c["type"]: c for c in ds["coordinateTransformations"]}
        want = [spacing[2] * n**k, spacing[1] * n**k, spacing[0] * n**k]
        if not np.allclose(t["scale"]["scale"], want):
            fail(f"level {k} scale {t['scale']['scale']} != {want}")
        if not np.allclose(t["translation"]["translation"], [w / 2 for w in want]):
            fail(f"level {k} translation {t['translation']['translation']}")
    for axis in ms["axes"]:
        if axis.get("unit") != unit:
            fail(f"axis {axis['name']} has unit {axis.get('unit')!r}, expected {unit!r}")
    if sorted(root.group_keys()):
        fail(f"the root has child groups {sorted(root.group_keys())}: generic readers open them")
    paths = sorted(ds["path"] for ds in ms["datasets"])
    if sorted(root.array_keys()) != paths:
        fail(f"the root's arrays {sorted(root.array_keys())} are not the levels {paths}")
    channel = ome["omero"]["channels"][0]
    window = channel["window"]
    want = [nearest_rank(src, 0.5), nearest_rank(src, 99.5)]
    if [window["start"], window["end"]] != want:
        fail(f"omero window {window} is not the 0.5th/99.5th percentiles {want}")
    if not (window["min"] <= window["start"] < window["end"] <= window["max"]):
        fail(f"omero window {window} is not inside its range")
    level0 = root["0"][...]
    if level0.dtype != src.dtype or not np.array_equal(level0, src):
        fail("level 0 differs from the raw source")
    level1 = root["1"][...]
    if not np.array_equal(level1, box_reduce(src, n)):
        fail("level 1 is not the box filter of level 0")
    nodes = list(Reader(parse_url(store))())
    if not nodes or not any(isinstance(s, Multiscales) for s in nodes[0].specs):
        fail("ome-zarr-py does not see a multiscale image")
    if len(nodes[0].data) != len(ms["datasets"]):
        fail(f"ome-zarr-py sees {len(nodes[0].data)} levels")
    if not np.array_equal(np.asarray(nodes[0].data[0]), src):
        fail("ome-zarr-py's level 0 differs")
    print("ok")


def write(out, raw):
    from ome_zarr.format import FormatV05
    from ome_zarr.writer import write_multiscale

    zz, yy, xx = np.meshgrid(np.arange(12), np.arange(20), np.arange(30), indexing="ij")
    a = ((xx * 997 + yy * 131 + zz * 7919) % 60000).astype(np.uint16)
    a[:3] = 0  # an empty slab
    a.astype("<u2").tofile(raw)
    pyramid = [a, box_reduce(a, 2)]
    root = zarr.open_group(out, mode="w", zarr_format=3)
    transforms = [
        [{"type": "scale", "scale": [2.0 * 2**k, 1.0 * 2**k, 0.5 * 2**k]}] for k in range(2)
    ]
    write_multiscale(
        pyramid,
        root,
        fmt=FormatV05(),
        axes="zyx",
        coordinate_transformations=transforms,
        storage_options={"chunks": (8, 8, 8)},
    )
    print("ok")


if __name__ == "__main__":
    if sys.argv[1] == "check":
        store, raw, x, y, z, dtype, n = sys.argv[2:9]
        unit = sys.argv[9] if len(sys.argv) > 9 else None
        check(store, raw, (int(x), int(y), int(z)), dtype, int(n), unit)
    elif sys.argv[1] == "write":
        write(sys.argv[2], sys.argv[3])
    else:
        fail(f"unknown mode {sys.argv[1]}")
