"""A renderer shared by threads, and stills under small pools: the defects users hit (issue 35)."""

import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import gigavox
from conftest import REPO, ramp_volume, read_png

EYE, TARGET, FOV = (130.0, 95.0, 160.0), (28.0, 24.0, 20.0), 28.0


def run_isolated(code, timeout=240):
    """Runs `code` in a fresh interpreter, so that a deadlock fails the test (timeout) instead of
    hanging the suite; returns its stdout."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         timeout=timeout, cwd=REPO)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_two_threads_rendering_on_one_renderer_take_turns():
    out = run_isolated("""
        import threading
        import numpy as np
        import gigavox
        vol = gigavox.scene("sponge", levels=4)
        cameras = [gigavox.Camera.orbit((0.5, 0.5, 0.5), 3.0, azimuth=a, elevation=20) for a in (0, 40, 80, 120)]
        serial = [gigavox.Renderer(vol, backend="cpu").render(c, size=(48, 48), spp=2) for c in cameras]
        shared = gigavox.Renderer(vol, backend="cpu")
        results, errors = {}, []
        def work(i):
            try:
                for _ in range(2):
                    results[i] = shared.render(cameras[i], size=(48, 48), spp=2)
            except Exception as e:
                errors.append(repr(e))
        threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
        for t in threads:
            t.start()
        # The main thread keeps running Python meanwhile (it would hang with the GIL held by a waiter).
        ticks = 0
        while any(t.is_alive() for t in threads):
            ticks += 1
            threading.Event().wait(0.01)
        assert not errors, errors
        for i in range(4):
            assert np.array_equal(results[i], serial[i]), i
        print("ok", ticks > 0)
    """)
    assert out.strip() == "ok True"


def test_reset_during_a_render_waits_for_it():
    out = run_isolated("""
        import threading, time
        import numpy as np
        import gigavox
        vol = gigavox.scene("sponge", levels=5)
        r = gigavox.Renderer(vol, backend="cpu")
        reference = gigavox.Renderer(vol, backend="cpu").render(size=(96, 96), spp=4)
        box = {}
        t = threading.Thread(target=lambda: box.setdefault("img", r.render(size=(96, 96), spp=4)))
        t.start()
        time.sleep(0.2)
        r.reset()   # waits for the render instead of pulling its pools away (or deadlocking)
        t.join()
        assert np.array_equal(box["img"], reference)
        assert r.stats["convergence"] == "converged"
        # After the reset the pools are empty: the next still produces bricks again, and is the same.
        again = r.render(size=(96, 96), spp=4)
        assert r.stats["bricks_produced"] > 0 and np.array_equal(again, reference)
        print("ok")
    """)
    assert out.strip() == "ok"


BRICK = 16


def ct_like():
    """A 96 × 64 × 80 volume with structure at every scale (a stand-in for a CT: small pools must work
    through many passes)."""
    return ramp_volume(shape=(64, 80, 96), dtype=np.uint16)


def brick_bytes(volume):
    """What one brick costs in a brick pool, as the library's own message for a too-small pool says."""
    import re

    with pytest.raises(gigavox.ArgumentError) as e:
        gigavox.Renderer(volume, backend="cpu", brick_pool=1)
    return int(re.search(r"bricks of (\d+) bytes", str(e.value)).group(1))


@pytest.mark.parametrize("bricks", [3, 5, 12, 40])
def test_small_pools_give_the_full_pool_image(bricks):
    vol = gigavox.Volume.from_numpy(ct_like(), spacing=(1.2, 1.0, 1.0), brick=BRICK)
    cam = gigavox.Camera(EYE, TARGET, fov=FOV)
    args = dict(size=(56, 44), spp=2, tf="bone", window=(20000, 60000))
    full = gigavox.Renderer(vol, backend="cpu").render(cam, **args)
    r = gigavox.Renderer(vol, backend="cpu", brick_pool=bricks * brick_bytes(vol), node_pool="1MiB")
    small = r.render(cam, **args)
    assert r.stats["convergence"] == "converged"
    assert r.stats["passes"] > 1 and full[..., 3].any()
    np.testing.assert_array_equal(np.asarray(small), np.asarray(full))


def test_small_pools_equal_the_cli(tmp_path, cli):
    data = ct_like()
    raw = tmp_path / "ct.raw"
    data.tofile(raw)
    z, y, x = data.shape
    vol = gigavox.Volume.from_numpy(data, brick=BRICK)
    for bricks in (3, 8):
        pool = bricks * brick_bytes(vol)
        png = tmp_path / f"cli-{bricks}.png"
        cli("render", raw, "--dims", f"{x},{y},{z}", "--dtype", "u16", "--brick", BRICK, "--backend", "cpu",
            "--size", "56x44", "--eye", ",".join(map(str, EYE)), "--target", ",".join(map(str, TARGET)),
            "--fov", FOV, "--spp", 2, "--tf", "bone", "--brick-pool", pool, "--node-pool", "1MiB", "-o", png)
        r = gigavox.Renderer(vol, backend="cpu", brick_pool=pool, node_pool="1MiB")
        img = r.render(gigavox.Camera(EYE, TARGET, fov=FOV), size=(56, 44), spp=2, tf="bone")
        np.testing.assert_array_equal(np.asarray(img), read_png(png))


def test_a_pool_below_the_still_minimum_is_refused():
    vol = gigavox.Volume.from_numpy(ct_like(), brick=BRICK)
    # Room for two bricks: a still needs three (the root's, and a stopped ray's node and parent).
    r = gigavox.Renderer(vol, backend="cpu", brick_pool=2 * brick_bytes(vol), node_pool="1MiB")
    with pytest.raises(gigavox.ArgumentError, match="brick_pool"):
        r.render(size=(16, 16), spp=1)
    # One pass with what fits is still available interactively.
    assert r.frame(size=(16, 16)).shape == (16, 16, 4)


def test_a_still_that_does_not_converge_raises_with_its_image():
    vol = gigavox.Volume.from_numpy(ct_like(), brick=BRICK)
    r = gigavox.Renderer(vol, backend="cpu", brick_pool=4 * brick_bytes(vol), node_pool="1MiB")
    with pytest.raises(gigavox.ConvergenceError, match="max_passes=2") as caught:
        r.render(size=(48, 48), spp=1, max_passes=2)
    e = caught.value
    assert isinstance(e, gigavox.Error)
    assert e.stats["convergence"] == "pass_limit" and e.stats["passes"] == 2
    assert e.image.shape == (48, 48, 4)


def test_threads_render_lazy_volumes_too():
    # The lazy producer's reads take the GIL on the cache manager's threads while another Python thread
    # waits for its turn: no deadlock, and the images equal a numpy volume's.
    data = ramp_volume(shape=(40, 48, 56), dtype=np.uint8)
    lazy = gigavox.Renderer(gigavox.Volume.from_array(data, brick=16), backend="cpu")
    results = []

    def work():
        results.append(np.asarray(lazy.render(size=(32, 32), spp=1)))

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads)
    dense = np.asarray(gigavox.Renderer(gigavox.Volume.from_numpy(data, brick=16), backend="cpu")
                       .render(size=(32, 32), spp=1))
    assert len(results) == 3 and all(np.array_equal(results[0], r) for r in results)
    assert np.abs(results[0].astype(int) - dense.astype(int)).max() <= 2
