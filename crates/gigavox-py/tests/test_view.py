"""`gigavox.view()` opens the interactive viewer on a volume and hands back the camera it ended with.

The viewer is a window: these tests start a virtual X server (Xvfb) and fail instead of skipping
without one when GIGAVOX_REQUIRE_XVFB=1 (CI)."""

import json
import os
import shutil
import subprocess
import time

import numpy as np
import pytest

import gigavox
from conftest import _cli_path, ramp_volume


@pytest.fixture(scope="module")
def display():
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        if os.environ.get("GIGAVOX_REQUIRE_XVFB") == "1":
            pytest.fail("GIGAVOX_REQUIRE_XVFB=1 but Xvfb is not installed (apt-get install xvfb)")
        pytest.skip("Xvfb is not installed (apt-get install xvfb)")
    cli = _cli_path()
    if not cli.is_file():
        if os.environ.get("GIGAVOX_REQUIRE_CLI") == "1":
            pytest.fail(f"gigavox CLI not found at {cli} (set GIGAVOX_BIN)")
        pytest.skip(f"gigavox CLI not found at {cli} (set GIGAVOX_BIN)")
    # -displayfd: the server picks a free display and writes its number when it is ready.
    read, write = os.pipe()
    server = subprocess.Popen([xvfb, "-displayfd", str(write), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    number = b""
    deadline = time.monotonic() + 30
    while not number.endswith(b"\n") and time.monotonic() < deadline:
        chunk = os.read(read, 16)
        if not chunk:
            break
        number += chunk
    os.close(read)
    assert number.strip(), "Xvfb did not report a display"
    saved = {k: os.environ.get(k) for k in ("DISPLAY", "WAYLAND_DISPLAY", "GIGAVOX_BIN")}
    os.environ["DISPLAY"] = ":" + number.decode().strip()
    os.environ.pop("WAYLAND_DISPLAY", None)
    os.environ["GIGAVOX_BIN"] = str(cli)
    yield
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    server.terminate()
    server.wait(timeout=10)


UNATTENDED = ["--exit-when-converged", "--max-frames", "400", "--size", "64x48"]


def test_view_returns_the_camera_it_was_given_back(display, tmp_path):
    data = ramp_volume(shape=(24, 28, 32), dtype=np.uint8)
    vol = gigavox.Volume.from_numpy(data, spacing=(2, 1, 1), brick=16, origin=(10, 20, 30))
    cam = gigavox.Camera.orbit(vol.centre, 120, azimuth=30, elevation=10, up=(0, 0, 1), fov=35)
    got = gigavox.view(vol, camera=cam, window=(0, 255), backend="cpu", args=UNATTENDED)
    # The camera makes the round trip through the viewer (world coordinates, origin included).
    assert got.up == cam.up and abs(got.fov - cam.fov) < 1e-5
    for a, b in zip(got.eye + got.target, cam.eye + cam.target):
        assert abs(a - b) < 1e-3 * max(1, abs(b))
    # It renders in Python as it was shown.
    assert gigavox.Renderer(vol, backend="cpu").render(got, size=(16, 12), spp=1)[..., 3].any()


def test_view_follows_a_script(display, tmp_path):
    # A scripted drag turns the camera: what comes back is where the viewer ended, not where it began.
    script = tmp_path / "orbit.json"
    script.write_text(json.dumps([{"at_frame": 0, "orbit": [120, 0]}]))
    start = gigavox.Camera.framing(gigavox.scene("sphere", levels=3))
    try:
        got = gigavox.view("sphere", camera=start, backend="cpu", args=[*UNATTENDED, "--levels", "3", "--script", script])
    except gigavox.ArgumentError as e:
        pytest.fail(f"the viewer refused the script: {e}")
    moved = np.linalg.norm(np.subtract(got.eye, start.eye))
    assert moved > 1e-3, "the scripted orbit did not move the camera"
    # An orbit keeps the distance to the target.
    d0 = np.linalg.norm(np.subtract(start.eye, start.target))
    d1 = np.linalg.norm(np.subtract(got.eye, got.target))
    assert abs(d0 - d1) < 1e-3 * d0


def test_view_errors_are_python_errors(display):
    with pytest.raises(gigavox.ArgumentError, match="gigavox view"):
        gigavox.view("no-such-scene-or-file", backend="cpu", args=UNATTENDED)
    with pytest.raises(gigavox.FileError, match="command line program"):
        gigavox.view("sphere", command="/nonexistent/gigavox")
