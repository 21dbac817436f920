"""A volume's levels as lazy arrays (what napari's multiscale layers read), and the display metadata a
store carries for viewers: its axes' unit and its omero window."""

import json

import numpy as np
import pytest

import gigavox
from conftest import ramp_volume


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("levels")
    data = ramp_volume(shape=(21, 30, 37), dtype=np.uint16)
    path = tmp / "v.zarr"
    gigavox.convert(data, path, brick=8, spacing=(2.0, 1.0, 0.5), unit="um", window=(1000, 60000),
                    progress=False)
    return path, data


KEYS = [
    (Ellipsis,),
    (slice(3, 7), slice(None, None, -2), 5),
    (-1,),
    (Ellipsis, 2),
    (slice(None, None, 3), slice(1, 2), slice(-5, None)),
    (slice(5, 5),),
    (np.int64(4), slice(20, 2, -3)),
]


def test_level_0_slices_like_the_array(store):
    path, data = store
    level = gigavox.open(path).levels[0]
    assert level.shape == data.shape and level.dtype == np.float32 and level.ndim == 3
    for key in KEYS:
        got = level[key]
        assert got.shape == data[key].shape, key
        np.testing.assert_array_equal(got, data[key].astype(np.float32), err_msg=str(key))
    with pytest.raises(IndexError):
        level[21]
    with pytest.raises(IndexError):
        level[0, 0, 0, 0]


def test_coarse_levels_are_the_store_arrays_zarr_python_reads(store):
    zarr = pytest.importorskip("zarr")
    path, _ = store
    volume = gigavox.open(path)
    group = zarr.open_group(path, mode="r")
    levels = volume.levels
    assert len(levels) == volume.tree["levels"] >= 3
    for k, level in enumerate(levels):
        np.testing.assert_array_equal(np.asarray(level), group[str(k)][...].astype(np.float32),
                                      err_msg=f"level {k}")


def test_level_transforms_are_the_stores_coordinate_transformations(store):
    path, _ = store
    meta = json.loads((path / "zarr.json").read_text())["attributes"]["ome"]["multiscales"][0]
    volume = gigavox.open(path)
    assert len(volume.level_transforms) == len(meta["datasets"])
    for (scale, translate), ds in zip(volume.level_transforms, meta["datasets"]):
        t = {c["type"]: c[c["type"]] for c in ds["coordinateTransformations"]}
        assert np.allclose(scale, t["scale"]) and np.allclose(translate, t["translation"])
    moved = volume.with_origin((10.0, 20.0, 30.0)).level_transforms[1]
    assert np.allclose(moved[1], np.add((10.0, 20.0, 30.0), np.multiply(0.5, moved[0])))


def test_unit_and_window_reach_the_store_and_back(store):
    path, data = store
    volume = gigavox.open(path)
    assert volume.unit == "micrometer"
    assert volume.contrast_limits == (1000.0, 60000.0)
    axes = json.loads((path / "zarr.json").read_text())["attributes"]["ome"]["multiscales"][0]["axes"]
    assert [a["unit"] for a in axes] == ["micrometer"] * 3


def test_default_window_is_the_data_percentiles(tmp_path):
    rng = np.random.default_rng(3)
    data = rng.integers(100, 900, size=(16, 16, 16)).astype(np.int16)
    data[0, 0, :5] = -2000  # outliers a robust window leaves out
    data[-1, -1, -5:] = 30000
    gigavox.convert(data, tmp_path / "p.zarr", brick=8, progress=False)
    volume = gigavox.open(tmp_path / "p.zarr")
    ordered = np.sort(data.ravel().astype(np.float64))
    rank = lambda p: ordered[int(np.floor(p / 100 * (ordered.size - 1) + 0.5))]  # noqa: E731
    assert volume.contrast_limits == (rank(0.5), rank(99.5))
    lo, hi = volume.contrast_limits
    assert 100 <= lo and hi < 900
    assert volume.unit is None


def test_arrays_and_scenes_have_levels_too():
    data = ramp_volume(shape=(20, 24, 28), dtype=np.uint8)
    volume = gigavox.Volume.from_numpy(data, brick=8)
    np.testing.assert_array_equal(volume.levels[0][...], data.astype(np.float32))
    assert volume.unit is None and volume.contrast_limits == volume.default_window
    sponge = gigavox.scene("sponge", levels=3)
    shapes = [level.shape for level in sponge.levels]
    assert shapes == [(243, 243, 243), (81, 81, 81), (27, 27, 27)]
    # 243 = 3^5 voxels per axis: five steps of the construction keep (20/27)^5 of the cube solid, and
    # each coarser level is the box filter of the finer one (27 divides by 3), so keeps that mean.
    for level in sponge.levels:
        assert np.mean(level[...], dtype=np.float64) == pytest.approx((20 / 27) ** 5, rel=1e-4)


def test_bad_units_and_windows_and_schemes(tmp_path):
    data = np.zeros((8, 8, 8), np.uint8)
    with pytest.raises(gigavox.ArgumentError, match="unknown unit"):
        gigavox.convert(data, tmp_path / "a.zarr", unit="furlong", progress=False)
    with pytest.raises(gigavox.ArgumentError, match="LO < HI"):
        gigavox.convert(data, tmp_path / "a.zarr", window=(5, 1), progress=False)
    assert not (tmp_path / "a.zarr").exists()
    with pytest.raises(gigavox.FileError, match="s3:// is not one of them"):
        gigavox.open("s3://bucket/x.zarr")
    with pytest.raises(gigavox.FileError, match="s3:// is not one of them"):
        gigavox.convert(data, "s3://bucket/x.zarr", progress=False)
