"""The everyday API: cameras for any up, origins, images saved, arrays converted, presets listed, and
bad inputs with the documented exception types."""

import math
import re

import numpy as np
import pytest

import gigavox
from conftest import ramp_volume, read_png


def close(a, b, tol=1e-5):
    return all(abs(x - y) <= tol * max(1.0, abs(y)) for x, y in zip(a, b))


def test_version():
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", gigavox.__version__)


def test_y_up_orbit_is_unchanged():
    cam = gigavox.Camera.orbit((1, 2, 3), 10, azimuth=90, elevation=0)
    assert close(cam.eye, (11, 2, 3)) and cam.up == (0.0, 1.0, 0.0)
    cam = gigavox.Camera.orbit((0, 0, 0), 10, azimuth=0, elevation=30)
    assert close(cam.eye, (0, 5, 10 * math.cos(math.radians(30))))


@pytest.mark.parametrize("azimuth,elevation,expected", [
    (0, 0, (0, -10, 0)),          # z-up, azimuth 0: from the front (−y), looking along +y
    (90, 0, (10, 0, 0)),          # a quarter turn about z, counter-clockwise seen from above: +x
    (180, 0, (0, 10, 0)),
    (0, 30, (0, -10 * math.cos(math.radians(30)), 5)),   # raised towards +z
])
def test_z_up_orbit_turns_about_z(azimuth, elevation, expected):
    cam = gigavox.Camera.orbit((0, 0, 0), 10, azimuth=azimuth, elevation=elevation, up=(0, 0, 1))
    assert close(cam.eye, expected, 1e-6), cam
    assert cam.up == (0.0, 0.0, 1.0)


def test_any_up_orbit_keeps_distance_and_elevation():
    up = np.array([1.0, 2.0, 2.0]) / 3.0
    for az in range(0, 360, 45):
        cam = gigavox.Camera.orbit((1, 1, 1), 7, azimuth=az, elevation=25, up=up)
        offset = np.subtract(cam.eye, cam.target)
        assert abs(np.linalg.norm(offset) - 7) < 1e-9
        # The angle above the plane perpendicular to up is the elevation.
        assert abs(math.degrees(math.asin(offset @ up / 7)) - 25) < 1e-6


def test_turntable_is_a_full_turn_about_up():
    vol = gigavox.Volume.from_numpy(np.zeros((20, 30, 40), np.uint8), origin=(5, 0, 0))
    cams = gigavox.Camera.turntable(vol, 8, elevation=0, up=(0, 0, 1))
    assert len(cams) == 8
    centre = vol.centre
    assert close(centre, (20, 15, 15))
    heights = {round(c.eye[2] - centre[2], 9) for c in cams}
    assert heights == {0.0}
    dists = [np.linalg.norm(np.subtract(c.eye, centre)) for c in cams]
    assert max(dists) - min(dists) < 1e-9
    # Consecutive cameras 45° apart about z.
    a, b = (np.subtract(c.eye, centre)[:2] for c in cams[:2])
    assert abs(math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], a @ b)) - 45) < 1e-9
    # The distance frames the volume: the same as Camera.framing's.
    framed = gigavox.Camera.framing(vol, up=(0, 0, 1))
    assert abs(np.linalg.norm(np.subtract(framed.eye, framed.target)) - dists[0]) < 1e-4


def test_framing_honours_up_and_origin():
    data = ramp_volume(shape=(30, 40, 50), dtype=np.uint8)
    vol = gigavox.Volume.from_numpy(data, spacing=(2, 1, 1))
    extent = vol.extent
    assert extent == (50.0, 40.0, 60.0)
    cam = gigavox.Camera.framing(vol, direction=(0, -1, 0), up=(0, 0, 1))
    radius = math.sqrt(sum(e * e for e in extent)) / 2
    distance = radius / math.sin(math.radians(15)) * 1.02
    assert close(cam.target, (25, 20, 30)) and close(cam.eye, (25, 20 - distance, 30), 1e-5)
    assert cam.up == (0.0, 0.0, 1.0)
    moved = vol.with_origin((100, -10, 7))
    assert moved.bounds == ((7.0, -10.0, 100.0), (57.0, 30.0, 160.0))
    cam2 = gigavox.Camera.framing(moved, direction=(0, -1, 0), up=(0, 0, 1))
    assert close(cam2.eye, (cam.eye[0] + 7, cam.eye[1] - 10, cam.eye[2] + 100), 1e-5)
    # A volume moved by its origin and a camera moved with it render the same image.
    a = gigavox.Renderer(vol, backend="cpu").render(cam, size=(24, 20), spp=1)
    b = gigavox.Renderer(moved, backend="cpu").render(cam2, size=(24, 20), spp=1)
    assert a[..., 3].any()
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_framing_direction_parallel_to_up_fails_at_once():
    vol = gigavox.Volume.from_numpy(np.zeros((8, 8, 8), np.uint8))
    with pytest.raises(gigavox.ArgumentError, match="parallel"):
        gigavox.Camera.framing(vol, direction=(0, 0, 2), up=(0, 0, 1))
    with pytest.raises(gigavox.ArgumentError, match="elevation"):
        gigavox.Camera.orbit((0, 0, 0), 5, elevation=90)


def test_camera_messages_read_like_python():
    r = gigavox.Renderer(gigavox.Volume.from_numpy(np.zeros((8, 8, 8), np.uint8)), backend="cpu")
    with pytest.raises(gigavox.ArgumentError) as e:
        r.render(gigavox.Camera((1, 2, 3), (1, 2, 3)), size=(8, 8))
    assert "Vec3" not in str(e.value) and "(1, 2, 3)" in str(e.value)


@pytest.mark.parametrize("kwargs,message", [
    (dict(size=(-5, 10)), "size must be between"),
    (dict(size=(10, 20000)), "size must be between"),
    (dict(spp=-1), "spp must be between"),
    (dict(max_passes=-3), "max_passes must be between"),
    (dict(depth_opacity=2.0), "depth_opacity"),
    (dict(background=(1, 1, 1)), "background"),
    (dict(background=(2, 0, 0, 1)), "background"),
])
def test_bad_numbers_are_argument_errors(kwargs, message):
    r = gigavox.Renderer(gigavox.Volume.from_numpy(np.zeros((8, 8, 8), np.uint8)), backend="cpu")
    kwargs.setdefault("size", (8, 8))
    with pytest.raises(gigavox.ArgumentError, match=message):
        r.render(**kwargs)


def test_nan_is_refused_by_from_array_as_by_from_numpy():
    a = ramp_volume(shape=(16, 16, 16), dtype=np.float32)
    a[3, 4, 5] = np.nan
    with pytest.raises(gigavox.ArgumentError, match="finite"):
        gigavox.Volume.from_numpy(a)
    vol = gigavox.Volume.from_array(a, brick=8, value_range=(-1.0, 2.0))
    with pytest.raises(gigavox.ArgumentError, match=r"voxel \(z, y, x\) = \(3, 4, 5\) of level 0 is NaN"):
        gigavox.Renderer(vol, backend="cpu").render(size=(16, 16), spp=1)


def test_image_save_round_trip_and_slices(tmp_path):
    r = gigavox.Renderer(gigavox.scene("sphere", levels=3), backend="cpu")
    img = r.render(size=(20, 16), spp=1)
    img.save(tmp_path / "a.png")
    np.testing.assert_array_equal(read_png(tmp_path / "a.png"), np.asarray(img))
    f32 = r.render(size=(20, 16), spp=1, dtype=np.float32)
    f32.save(tmp_path / "f.png")
    assert np.abs(read_png(tmp_path / "f.png").astype(int) - np.asarray(img).astype(int)).max() <= 1
    rgb = img[..., :3]
    assert isinstance(rgb, gigavox.Image)
    assert rgb._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"
    rgb.save(tmp_path / "rgb.png")
    back = read_png(tmp_path / "rgb.png")
    np.testing.assert_array_equal(back[..., :3], np.asarray(rgb))
    assert (back[..., 3] == 255).all()
    assert img[..., 3]._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"
    assert img[0, 0]._repr_png_() is None  # a pixel is no image: notebooks fall back to the text repr
    with pytest.raises(gigavox.ArgumentError, match="PNG"):
        img.save(tmp_path / "a.jpg")
    with pytest.raises(gigavox.FileError):
        img.save(tmp_path / "missing-folder" / "a.png")
    assert not list(tmp_path.glob(".gigavox-*"))


def test_convert_an_array_equals_convert_of_its_file(tmp_path):
    zarr = pytest.importorskip("zarr")
    data = ramp_volume(shape=(20, 24, 28), dtype=np.uint16)
    np.save(tmp_path / "v.npy", data)
    a = gigavox.convert(tmp_path / "v.npy", tmp_path / "file.zarr", spacing=(2, 1, 1), brick=16, progress=False)
    b = gigavox.convert(data, tmp_path / "array.zarr", spacing=(2, 1, 1), brick=16, progress=False)
    for key in ("shape", "dtype", "spacing", "levels", "data_range"):
        assert a[key] == b[key], key
    fa, fb = zarr.open_group(tmp_path / "file.zarr", mode="r"), zarr.open_group(tmp_path / "array.zarr", mode="r")
    for level in range(a["levels"]):
        np.testing.assert_array_equal(fa[str(level)][:], fb[str(level)][:])
    dask = pytest.importorskip("dask.array")
    c = gigavox.convert(dask.from_array(data, chunks=(7, 24, 28)), tmp_path / "dask.zarr", spacing=(2, 1, 1),
                        brick=16, progress=False)
    assert c["data_range"] == a["data_range"]
    fc = zarr.open_group(tmp_path / "dask.zarr", mode="r")
    np.testing.assert_array_equal(fc["0"][:], data)
    with pytest.raises(gigavox.ArgumentError, match="raw files"):
        gigavox.convert(data, tmp_path / "x.zarr", shape=(1, 2, 3), progress=False)


def test_convert_messages_speak_python(tmp_path):
    raw = tmp_path / "v.raw"
    np.zeros((4, 5, 6), np.uint8).tofile(raw)
    with pytest.raises(gigavox.ArgumentError, match=r"shape=\(z, y, x\) and dtype="):
        gigavox.convert(raw, tmp_path / "o.zarr", progress=False)
    with pytest.raises(gigavox.FileError, match=r"shape \(z, y, x\) = \(5, 5, 6\)") as e:
        gigavox.convert(raw, tmp_path / "o.zarr", shape=(5, 5, 6), dtype="u8", progress=False)
    assert "--" not in str(e.value)
    gigavox.convert(raw, tmp_path / "o.zarr", shape=(4, 5, 6), dtype="u8", progress=False)
    with pytest.raises(gigavox.FileError, match=r"force=True") as e:
        gigavox.convert(raw, tmp_path / "o.zarr", shape=(4, 5, 6), dtype="u8", progress=False)
    assert "--force" not in str(e.value)


def test_presets_are_listed_with_their_points():
    presets = gigavox.TransferFunction.presets()
    assert set(presets) == set(gigavox.PRESETS)
    for name, points in presets.items():
        assert points and all(len(p) == 5 for p in points), name
        values = [p[0] for p in points]
        assert values == sorted(values) and 0 <= values[0] and values[-1] <= 1
    # Extinctions scale with the volume: a volume 100 units across gets 1/100 of the unit ones.
    vol = gigavox.Volume.from_numpy(np.zeros((10, 10, 100), np.uint8))
    scaled = gigavox.TransferFunction.presets(vol)["bone"]
    for p, q in zip(presets["bone"], scaled):
        assert p[:4] == q[:4] and abs(q[4] - p[4] / 100) < 1e-4 * max(1, p[4])
    assert gigavox.TransferFunction.preset("bone").points(vol) == scaled
    points = [[0, 0, 0, 0, 0], [1, 1, 0.5, 0, 0.2]]
    assert gigavox.TransferFunction.from_points(points).points() == points


def test_every_render_parameter_is_documented():
    import inspect

    for fn in (gigavox.Renderer.render,):
        doc = inspect.getdoc(fn)
        for name in inspect.signature(fn).parameters:
            if name != "self":
                assert f"{name}:" in doc, f"{fn.__qualname__} does not document {name}"
    for fn in (gigavox.TransferFunction.preset, gigavox.TransferFunction.from_points,
               gigavox.TransferFunction.presets):
        assert inspect.getdoc(fn), fn.__qualname__
    assert inspect.getdoc(gigavox.Volume.default_window) and inspect.getdoc(gigavox.Volume.default_tf)


def test_stats_count_lazy_reads():
    data = ramp_volume(shape=(32, 32, 32), dtype=np.uint8)
    r = gigavox.Renderer(gigavox.Volume.from_array(data, brick=16), backend="cpu")
    r.render(size=(16, 16), spp=1)
    first = r.stats["reads"]
    assert first > 0
    r.render(size=(16, 16), spp=1)
    assert r.stats["reads"] == 0  # everything was resident
    dense = gigavox.Renderer(gigavox.Volume.from_numpy(data, brick=16), backend="cpu")
    dense.render(size=(16, 16), spp=1)
    assert dense.stats["reads"] is None
