"""The Python package renders what `gigavox render` renders, bit for bit on the CPU backend."""

import json

import numpy as np
import pytest

import gigavox
from conftest import ramp_volume, read_png

EYE, TARGET, UP, FOV = (130.0, 95.0, 160.0), (28.0, 24.0, 20.0), (0.0, 1.0, 0.0), 28.0


@pytest.mark.parametrize("dtype,shading", [(np.uint8, "phong"), (np.uint16, "none"), (np.float32, "phong")])
def test_numpy_equals_cli_raw(tmp_path, cli, dtype, shading):
    data = ramp_volume(dtype=dtype)
    raw = tmp_path / "vol.raw"
    data.tofile(raw)
    z, y, x = data.shape
    png = tmp_path / "cli.png"
    name = {np.uint8: "u8", np.uint16: "u16", np.float32: "f32"}[dtype]
    cli("render", raw, "--dims", f"{x},{y},{z}", "--dtype", name, "--spacing", "1,1,1.5", "--backend", "cpu",
        "--size", "48x40", "--eye", ",".join(map(str, EYE)), "--target", ",".join(map(str, TARGET)),
        "--fov", FOV, "--shading", shading, "--spp", 2, "--tf", "bone", "-o", png)
    expected = read_png(png)

    vol = gigavox.Volume.from_numpy(data, spacing=(1.5, 1.0, 1.0))
    img = gigavox.Renderer(vol, backend="cpu").render(gigavox.Camera(EYE, TARGET, UP, FOV), size=(48, 40),
                                                       shading=shading, spp=2, tf="bone")
    assert img.shape == (40, 48, 4) and img.dtype == np.uint8
    assert expected.any(), "the reference image is empty"
    np.testing.assert_array_equal(np.asarray(img), expected)


def test_scene_and_stats_equal_cli(tmp_path, cli):
    png, stats = tmp_path / "s.png", tmp_path / "s.json"
    cli("render", "sponge", "--levels", 3, "--backend", "cpu", "--size", "40x32", "--spp", 1, "-o", png,
        "--stats", stats)
    r = gigavox.Renderer(gigavox.scene("sponge", levels=3), backend="cpu")
    img = r.render(size=(40, 32), spp=1)
    np.testing.assert_array_equal(np.asarray(img), read_png(png))
    expected = json.loads(stats.read_text())
    got = r.stats
    assert set(got) == set(expected)
    for key in ("passes", "spp", "convergence", "bricks_produced", "tree", "pool", "width", "height"):
        assert got[key] == expected[key], key
    assert set(got["cache"]) == set(expected["cache"])
    assert set(got["last_pass"]) == set(expected["last_pass"])
    assert got["convergence"] == "converged"


@pytest.mark.parametrize("flags,keywords", [
    ((), {}),
    (("--light", "1,2,0.5,1,0.8,0.6", "--phase", "0.5", "--ambient", "0.1", "--emission", "0.2",
      "--shadow-cone", "2"),
     dict(light=(1, 2, 0.5, 1, 0.8, 0.6), phase=0.5, ambient=0.1, emission=0.2, shadow_cone=2)),
    (("--shadow-cone", "off", "--phase", "-0.4"), dict(shadow_cone="off", phase=-0.4)),
])
def test_scatter_equals_cli(tmp_path, cli, flags, keywords):
    png = tmp_path / "scatter.png"
    cli("render", "noise", "--levels", 3, "--backend", "cpu", "--size", "40x32", "--spp", 1, "--shading",
        "scatter", *flags, "-o", png)
    expected = read_png(png)
    img = gigavox.Renderer(gigavox.scene("noise", levels=3), backend="cpu").render(
        size=(40, 32), spp=1, shading="scatter", **keywords)
    assert expected[..., 3].any(), "the reference image is empty"
    np.testing.assert_array_equal(np.asarray(img), expected)
