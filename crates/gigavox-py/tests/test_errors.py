"""Bad inputs raise the documented exception types with messages that say what was expected."""

import gc
import os

import numpy as np
import pytest

import gigavox


def small():
    return gigavox.Volume.from_numpy(np.full((8, 8, 8), 200, np.uint8), brick=8)


def test_exception_hierarchy():
    assert issubclass(gigavox.ArgumentError, gigavox.Error) and issubclass(gigavox.ArgumentError, ValueError)
    assert issubclass(gigavox.FileError, gigavox.Error) and issubclass(gigavox.FileError, OSError)


@pytest.mark.parametrize("array,message", [
    (np.zeros((4, 4), np.uint8), "expected a 3-D array"),
    (np.zeros((4, 4, 4), np.int64), "unsupported dtype int64"),
    (np.zeros((4, 4, 4), np.float64), "unsupported dtype float64"),
    (np.zeros((0, 4, 4), np.uint8), "empty axis"),
    ([[[1]]], "expects a numpy.ndarray"),
])
def test_bad_arrays(array, message):
    with pytest.raises(ValueError, match=message):
        gigavox.Volume.from_numpy(array)


def test_non_contiguous_and_big_endian_work():
    a = np.arange(16 * 16 * 16, dtype=np.uint16).reshape(16, 16, 16)
    ref = gigavox.Renderer(gigavox.Volume.from_numpy(a.copy()), "cpu").render(size=(16, 16), spp=1)
    for variant in (np.asfortranarray(a), a.astype(">u2")):
        img = gigavox.Renderer(gigavox.Volume.from_numpy(variant), "cpu").render(size=(16, 16), spp=1)
        np.testing.assert_array_equal(np.asarray(img), np.asarray(ref))


def test_nan_is_refused():
    a = np.zeros((4, 4, 4), np.float32)
    a[1, 2, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        gigavox.Volume.from_numpy(a)


@pytest.mark.parametrize("kwargs,kind,message", [
    (dict(camera=gigavox.Camera((1, 1, 1), (1, 1, 1))), ValueError, "bad camera: eye and target coincide"),
    (dict(camera=gigavox.Camera((0, 0, 5), (0, 0, 0), up=(0, 0, 1))), ValueError, "bad camera: up vector"),
    (dict(camera=gigavox.Camera((0, 0, 5), (0, 0, 0), fov=200)), ValueError, "field of view"),
    (dict(tf="rainbow"), ValueError, "neither a preset"),
    (dict(tf=[[0, 0, 0, 0]]), ValueError, r"\[value, r, g, b, extinction\]"),
    (dict(tf=[[0.5, 1, 1, 1, -1]]), ValueError, "control point 0"),
    (dict(tf=[]), ValueError, "at least one control point"),
    (dict(window=(5, 5)), ValueError, "window"),
    (dict(shading="toon"), ValueError, "shading must be"),
    (dict(spp=0), ValueError, "spp must be between 1 and 1024"),
    (dict(size=(0, 10)), ValueError, "size must be between"),
    (dict(lod_bias=-1), ValueError, "lod_bias must be positive"),
    (dict(shading="scatter", phase=1), ValueError, r"phase must be in \(-1, 1\) \(got 1\)"),
    (dict(shading="scatter", phase=-1.5), ValueError, r"phase must be in \(-1, 1\)"),
    (dict(shading="scatter", light=(0, 0, 0)), ValueError, "light must be in a nonzero finite direction"),
    (dict(shading="scatter", light=(1, 2)), ValueError, r"light must be \(x, y, z\) or \(x, y, z, r, g, b\)"),
    (dict(shading="scatter", light="up"), ValueError, r"light must be \(x, y, z\)"),
    (dict(shading="scatter", light=(1, 2, 3, 1, -1, 0)), ValueError, "light must be in"),
    (dict(shading="scatter", shadow_cone=95), ValueError, r"shadow_cone must be in \[0, 90\) degrees"),
    (dict(shading="scatter", shadow_cone="abc"), ValueError, "shadow_cone must be an angle"),
    (dict(shading="scatter", ambient=-1), ValueError, "ambient must be in"),
    (dict(shading="scatter", emission="bright"), ValueError, "emission must be a number"),
    (dict(dtype=np.int32), ValueError, "dtype must be uint8 or float32"),
])
def test_bad_render_arguments(kwargs, kind, message):
    r = gigavox.Renderer(small(), backend="cpu")
    kwargs.setdefault("size", (8, 8))
    with pytest.raises(kind, match=message):
        r.render(**kwargs)


def test_bad_renderer_and_scene_arguments():
    with pytest.raises(ValueError, match="backend must be"):
        gigavox.Renderer(small(), backend="tpu")
    with pytest.raises(ValueError, match="256MiB"):
        gigavox.Renderer(small(), brick_pool="lots")
    with pytest.raises(ValueError, match="brick pool"):
        gigavox.Renderer(small(), brick_pool=1000)
    with pytest.raises(ValueError, match="not a built-in scene"):
        gigavox.scene("teapot")
    with pytest.raises(ValueError, match="N=3"):
        gigavox.scene("sponge", n=2)
    with pytest.raises(ValueError, match="spacing"):
        gigavox.Volume.from_numpy(np.zeros((4, 4, 4), np.uint8), spacing=(1, 0, 1))


def rss_bytes():
    with open(f"/proc/{os.getpid()}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc")
def test_no_leak_over_100_renders():
    rng = np.random.default_rng(1)

    def one():
        a = rng.integers(0, 255, (24, 24, 24), dtype=np.uint8)
        img = gigavox.Renderer(gigavox.Volume.from_numpy(a, brick=8), backend="cpu",
                               brick_pool="8MiB", node_pool="1MiB").render(size=(32, 32), spp=1)
        assert img.shape == (32, 32, 4)

    for _ in range(10):
        one()
    gc.collect()
    before = rss_bytes()
    for _ in range(100):
        one()
    gc.collect()
    grown = rss_bytes() - before
    assert grown < 20 << 20, f"RSS grew by {grown / 2**20:.1f} MiB over 100 renders"
