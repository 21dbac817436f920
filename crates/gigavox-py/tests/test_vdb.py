"""OpenVDB files in Python: gigavox.open("x.vdb") and gigavox.convert("x.vdb", ...) with grid=, as the
CLI reads them (fixtures and OpenVDB's own values in crates/gigavox-store/tests/fixtures/vdb)."""
import gzip
import io
import os

import numpy as np
import pytest

import gigavox

FIXTURES = os.path.join(os.path.dirname(__file__), "..", "..", "gigavox-store", "tests", "fixtures", "vdb")


def fixture(name):
    return os.path.join(FIXTURES, name + ".vdb")


def expected(name, grid):
    with gzip.open(os.path.join(FIXTURES, "expected", f"{name}.{grid}.npy.gz")) as f:
        return np.load(io.BytesIO(f.read())).astype(np.float32)


def test_open_reads_the_grid_with_its_shape_and_spacing():
    v = gigavox.open(fixture("float"))
    want = expected("float", "density")
    assert v.shape == want.shape
    assert v.spacing == (0.5, 0.5, 0.5)
    assert v.value_range == (float(want.min()), float(want.max()))


def test_grid_picks_one_and_bad_names_are_errors():
    t = gigavox.open(fixture("two_grids"), grid="temperature")
    assert t.shape == expected("two_grids", "temperature").shape
    with pytest.raises(Exception, match="temperature"):
        gigavox.open(fixture("two_grids"), grid="pressure")
    with pytest.raises(Exception, match="vector grid"):
        gigavox.open(fixture("vector"), grid="velocity")
    with pytest.raises(gigavox.ArgumentError):
        gigavox.open("store.zarr", grid="density")


def test_open_and_convert_render_the_same(tmp_path):
    out = tmp_path / "s.zarr"
    gigavox.convert(fixture("two_grids"), out, grid="temperature", progress=False)
    direct = gigavox.Renderer(gigavox.open(fixture("two_grids"), grid="temperature"), backend="cpu")
    stored = gigavox.Renderer(gigavox.open(out), backend="cpu")
    a = np.asarray(direct.render(size=(32, 32)))
    b = np.asarray(stored.render(size=(32, 32)))
    assert a.shape == b.shape and (a == b).all()
