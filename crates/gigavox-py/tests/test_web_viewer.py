"""`gigavox.WebViewer`: the web viewer in a notebook cell, tested in a real browser.

A notebook shows `_repr_html_()`: a frame on a page that `gigavox serve` serves. Headless Chromium
(WebGPU on SwiftShader) opens that page through the DevTools protocol, as the CLI's web test does; the
page's `gigavox.converged()` resolves and `gigavox.snapshot()` agrees with `Renderer.render` of the same
view on the CPU. Needs Chromium, the built viewer (web/build.sh) and websocket-client; without them the
tests skip, unless GIGAVOX_REQUIRE_CHROMIUM=1 (CI)."""

import base64
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import threading

import numpy as np
import pytest

import gigavox
from conftest import _cli_path, ramp_volume, read_png


def _unavailable(why):
    if os.environ.get("GIGAVOX_REQUIRE_CHROMIUM") == "1":
        pytest.fail(f"GIGAVOX_REQUIRE_CHROMIUM=1 but {why}")
    pytest.skip(why)


@pytest.fixture(scope="module")
def browser():
    chromium = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    if chromium is None:
        _unavailable("Chromium is not installed")
    cli = _cli_path()
    if not cli.is_file():
        _unavailable(f"the gigavox CLI is not at {cli} (set GIGAVOX_BIN)")
    web = cli.parent.parent / "web"
    if not (web / "index.html").is_file():
        _unavailable(f"the web viewer is not built at {web} (web/build.sh)")
    try:
        import websocket  # noqa: F401
    except ImportError:
        _unavailable("websocket-client is not installed (pip install websocket-client)")
    saved = os.environ.get("GIGAVOX_BIN")
    os.environ["GIGAVOX_BIN"] = str(cli)
    yield chromium
    if saved is None:
        os.environ.pop("GIGAVOX_BIN", None)
    else:
        os.environ["GIGAVOX_BIN"] = saved


class Page:
    """One page in headless Chromium, driven through the DevTools protocol (flattened sessions)."""

    def __init__(self, chromium, url):
        import websocket

        # Chromium's helpers (GPU, renderer, crash handler) may still be writing the profile for a moment
        # after they are killed: its removal must not fail the test.
        self.profile = tempfile.TemporaryDirectory(ignore_cleanup_errors=True)
        self.process = subprocess.Popen(
            [chromium, "--headless=new", "--no-sandbox", "--enable-unsafe-webgpu", "--enable-features=Vulkan",
             "--remote-debugging-port=0", "--no-first-run", f"--user-data-dir={self.profile.name}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
        endpoint = None
        for line in self.process.stderr:
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            if m:
                endpoint = m.group(1)
                break
        assert endpoint, "Chromium printed no DevTools endpoint"
        threading.Thread(target=lambda: [None for _ in self.process.stderr], daemon=True).start()
        self.socket = websocket.create_connection(endpoint, timeout=300)
        self.next_id, self.session, self.console = 0, None, []
        target = self.call("Target.createTarget", {"url": url})["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        self.call("Runtime.enable", {})

    def call(self, method, params):
        self.next_id += 1
        message = {"id": self.next_id, "method": method, "params": params}
        if self.session:
            message["sessionId"] = self.session
        self.socket.send(json.dumps(message))
        while True:
            reply = json.loads(self.socket.recv())
            if reply.get("method") == "Runtime.consoleAPICalled":
                self.console.append(" ".join(str(a.get("value")) for a in reply["params"]["args"]))
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def evaluate(self, expression):
        for _ in range(100):
            try:
                result = self.call("Runtime.evaluate",
                                   {"expression": expression, "awaitPromise": True, "returnByValue": True})
                break
            except RuntimeError as e:  # the page is still navigating from about:blank
                if "context" not in str(e):
                    raise
                threading.Event().wait(0.1)
        if "exceptionDetails" in result:
            raise AssertionError(f"{result['exceptionDetails']}; console: {self.console}")
        return result["result"].get("value")

    def close(self):
        self.socket.close()
        # The whole process group: the browser and every helper it started.
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.process.wait()
        self.profile.cleanup()


def converged_snapshot(chromium, url):
    page = Page(chromium, url)
    try:
        origin = url.split("?")[0]
        assert page.evaluate(
            f"new Promise(r => {{ const t = () => location.href.startsWith({json.dumps(origin)}) && "
            "document.readyState === 'complete' ? r(true) : setTimeout(t, 50); t(); })") is True
        converged = page.evaluate(
            "new Promise((resolve, reject) => { const t = () => window.gigavox?.converged ? "
            "window.gigavox.converged().then(resolve, reject) : setTimeout(t, 50); t(); })")
        assert converged is True, page.console
        data_url = page.evaluate("window.gigavox.snapshot()")
        prefix = "data:image/png;base64,"
        assert isinstance(data_url, str) and data_url.startswith(prefix), data_url
        return base64.b64decode(data_url[len(prefix):])
    finally:
        page.close()


def premultiplied(rgba):
    a = rgba[..., 3:4].astype(np.float64) / 255.0
    return np.concatenate([rgba[..., :3] / 255.0 * a, a], axis=-1)


def test_the_notebook_frame_shows_what_the_cpu_renders(browser, tmp_path):
    data = ramp_volume(shape=(40, 48, 56), dtype=np.uint16)
    vol = gigavox.Volume.from_numpy(data, spacing=(1.5, 1.0, 1.0), brick=16, origin=(0, 100, 0))
    cam = gigavox.Camera.orbit(vol.centre, 140, azimuth=35, elevation=20, up=(0, 0, 1))
    with gigavox.WebViewer(vol, camera=cam, tf="bone", size=(80, 60), spp=1) as viewer:
        html = viewer._repr_html_()
        src = re.search(r'<iframe src="([^"]+)"', html).group(1).replace("&amp;", "&")
        assert src == viewer.url and viewer.url.startswith("http://127.0.0.1:")
        png = tmp_path / "page.png"
        png.write_bytes(converged_snapshot(browser, viewer.url))
        page = read_png(png)
    cpu = gigavox.Renderer(vol, backend="cpu").render(cam, size=(80, 60), tf="bone", spp=1)
    assert page.shape == cpu.shape and np.asarray(cpu)[..., 3].any()
    # The CPU–GPU agreement bound of the CLI's web test (premultiplied, widened for PNG rounding).
    diff = np.abs(premultiplied(page) - premultiplied(np.asarray(cpu))).max(axis=-1)
    assert (diff <= 3 / 255).mean() >= 0.99 and diff.max() <= 9 / 255, (diff.max() * 255, (diff > 3 / 255).mean())


def test_the_server_stops_with_the_viewer(browser):
    viewer = gigavox.WebViewer("sphere", size=(32, 32))
    server = viewer._server
    assert server is not None and server.poll() is None
    assert "source=sphere" in viewer.url
    viewer.close()
    assert server.poll() is not None
    with pytest.raises(gigavox.ArgumentError, match="preset"):
        gigavox.WebViewer("sphere", tf=[[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]])
