"""Renderer outputs: formats, depth, frames, notebook display, interrupts."""

import _thread
import os
import signal
import threading
import time
import zlib

import numpy as np
import pytest

import gigavox
from conftest import ramp_volume


@pytest.fixture(scope="module")
def volume():
    return gigavox.Volume.from_numpy(ramp_volume(), spacing=(1, 1, 1))


def test_float_depth_and_png(volume):
    r = gigavox.Renderer(volume, backend="cpu")
    u8 = r.render(size=(32, 24), spp=1)
    f32, depth = r.render(size=(32, 24), spp=1, dtype=np.float32, depth=True)
    assert f32.dtype == np.float32 and f32.shape == (24, 32, 4) and depth.shape == (24, 32)
    # Premultiplied: colour never exceeds alpha.
    assert (f32[..., :3] <= f32[..., 3:4] + 1e-6).all()
    # The uint8 image is the float one un-premultiplied and quantised.
    a = np.clip(f32[..., 3], 0, 1)
    assert np.abs((a * 255 + 0.5).astype(np.uint8).astype(int) - u8[..., 3].astype(int)).max() == 0
    hit = a > 0.6
    assert np.isfinite(depth[hit]).all() and np.isinf(depth[a < 0.3]).all()
    png = u8._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and zlib.crc32(png) != 0
    assert f32._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"


def test_frames_converge_to_the_still():
    vol = gigavox.scene("sphere", levels=4)
    still = gigavox.Renderer(vol, backend="cpu").render(size=(32, 32), spp=1)
    r = gigavox.Renderer(vol, backend="cpu")
    for _ in range(30):
        img = r.frame(size=(32, 32))
        if r.stats["convergence"] == "converged":
            break
    assert r.stats["convergence"] == "converged"
    np.testing.assert_array_equal(np.asarray(img), np.asarray(still))


def test_camera_orbit_and_framing(volume):
    cam = gigavox.Camera.orbit((28, 24, 20), 150, azimuth=30, elevation=20)
    assert abs(np.linalg.norm(np.subtract(cam.eye, cam.target)) - 150) < 1e-6
    r = gigavox.Renderer(volume, backend="cpu")
    assert r.render(cam, size=(24, 24), spp=1)[..., 3].any()
    assert r.render(gigavox.Camera.framing(volume), size=(24, 24), spp=1)[..., 3].any()


def test_transfer_functions(volume):
    r = gigavox.Renderer(volume, backend="cpu")
    tf = gigavox.TransferFunction.from_points([[0, 0, 0, 0, 0], [1, 1, 0.5, 0, 0.2]])
    img = r.render(size=(24, 24), spp=1, tf=tf, shading="none")
    assert img[..., 0].max() > img[..., 2].max()
    for name in gigavox.PRESETS:
        r.render(size=(8, 8), spp=1, tf=gigavox.TransferFunction.preset(name))


def test_ctrl_c_interrupts_a_long_render_cleanly():
    r = gigavox.Renderer(gigavox.scene("sponge", levels=6), backend="cpu")
    # Python's own Ctrl-C handler, as in an interactive session: a process started in the background
    # (`cmd &` in a script) inherits SIGINT ignored, and then `interrupt_main` does nothing.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        timer = threading.Timer(0.5, _thread.interrupt_main)
        start = time.monotonic()
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            r.render(size=(512, 512), spp=64, max_passes=10_000)
        assert time.monotonic() - start < 20
    finally:
        signal.signal(signal.SIGINT, previous)
    # The renderer is usable afterwards.
    assert r.render(size=(16, 16), spp=1)[..., 3].any()


def test_gpu_backend_matches_cpu():
    vol = gigavox.scene("sphere", levels=4)
    try:
        r = gigavox.Renderer(vol, backend="gpu")
    except gigavox.ArgumentError as e:
        if os.environ.get("GIGAVOX_REQUIRE_GPU") == "1":
            raise
        pytest.skip(f"no GPU adapter: {e}")
    a = np.asarray(r.render(size=(32, 32), spp=1)).astype(int)
    b = np.asarray(gigavox.Renderer(vol, backend="cpu").render(size=(32, 32), spp=1)).astype(int)
    assert r.stats["convergence"] == "converged"
    diff = np.abs(a - b)
    assert diff.max() <= 3 and (diff <= 1).mean() > 0.99


def _rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_a_read_only_array_is_read_in_place_and_renders_like_a_copy():
    rng = np.random.default_rng(7)
    # 32 MiB of voxels: large against what the pyramid's coarse levels add (1/7 of it).
    data = (rng.random((256, 256, 256)) * 60000).astype(np.uint16)
    writable = gigavox.Volume.from_numpy(data.copy())
    data.setflags(write=False)
    before = _rss_bytes()
    borrowed = gigavox.Volume.from_numpy(data)
    grown = _rss_bytes() - before
    assert grown < data.nbytes // 2, f"RSS grew by {grown} bytes for a {data.nbytes}-byte array"
    # The volume keeps the array alive: dropping the caller's reference changes nothing.
    del data
    cam = gigavox.Camera.framing(writable)
    a = gigavox.Renderer(writable, backend="cpu").render(cam, size=(24, 24), spp=1)
    b = gigavox.Renderer(borrowed, backend="cpu").render(cam, size=(24, 24), spp=1)
    assert np.array_equal(a, b)


def test_scatter_keywords_change_the_image():
    r = gigavox.Renderer(gigavox.scene("noise", levels=3), backend="cpu")
    lit = np.asarray(r.render(size=(32, 32), spp=1, shading="scatter"))
    assert lit[..., 3].any() and lit[..., :3].any()
    assert not np.array_equal(lit, np.asarray(r.render(size=(32, 32), spp=1)))
    off = np.asarray(r.render(size=(32, 32), spp=1, shading="scatter", shadow_cone=None))
    np.testing.assert_array_equal(off, np.asarray(r.render(size=(32, 32), spp=1, shading="scatter",
                                                           shadow_cone="off")))
    assert off[..., :3].astype(int).sum() > lit[..., :3].astype(int).sum(), "shadows darken"
    red = np.asarray(r.render(size=(32, 32), spp=1, shading="scatter", light=(-1, 0.5, 0.2, 1, 0, 0),
                              ambient=0))
    assert not red[..., 1:3].any() and red[..., 0].any(), "a red light without ambient lights only red"
    # An interactive frame takes the same keywords.
    frame = r.frame(size=(32, 32), shading="scatter", phase=-0.5, emission=1.0)
    assert frame.shape == (32, 32, 4)
