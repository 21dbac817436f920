"""Stores written by gigavox.convert open in zarr-python and stream from a folder or over HTTP."""

import functools
import http.server
import threading

import numpy as np
import pytest

import gigavox
from conftest import ramp_volume


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("store")
    data = ramp_volume(shape=(36, 40, 44), dtype=np.uint16)
    np.save(tmp / "v.npy", data)
    calls = []
    summary = gigavox.convert(tmp / "v.npy", tmp / "v.zarr", brick=16, spacing=(2, 1, 1),
                              progress=lambda done, total: calls.append((done, total)))
    assert summary["shape"] == data.shape and summary["levels"] >= 2
    assert calls and calls[-1][0] == calls[-1][1] == data.shape[0]
    return tmp / "v.zarr", data


def test_store_opens_in_zarr_python(store):
    zarr = pytest.importorskip("zarr")
    path, data = store
    group = zarr.open_group(path, mode="r")
    np.testing.assert_array_equal(group["0"][:], data)
    assert "multiscales" in group.attrs.asdict().get("ome", group.attrs.asdict())


def test_store_folder_and_http_agree(store):
    path, data = store
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(path.parent))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/{path.name}"
        local = gigavox.open(path)
        remote = gigavox.open(url)
        assert local.shape == remote.shape == data.shape and local.spacing == (2.0, 1.0, 1.0)
        args = dict(size=(32, 32), spp=1)
        a = gigavox.Renderer(local, backend="cpu").render(**args)
        b = gigavox.Renderer(remote, backend="cpu").render(**args)
        assert a[..., 3].any()
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        # The store renders as the numpy array it was made from.
        c = gigavox.Renderer(gigavox.Volume.from_numpy(data, spacing=(2, 1, 1), brick=16), backend="cpu").render(**args)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(c))
    finally:
        server.shutdown()


def test_convert_errors(tmp_path, store):
    with pytest.raises(OSError, match="cannot open"):
        gigavox.convert(tmp_path / "missing.raw", tmp_path / "o.zarr", progress=False)
    path, _ = store
    with pytest.raises(gigavox.Error, match="already exists"):
        gigavox.convert(path.parent / "v.npy", path, progress=False)
    with pytest.raises(ValueError, match="unknown dtype"):
        gigavox.convert(path.parent / "v.npy", tmp_path / "x.zarr", dtype="u7", progress=False)
    with pytest.raises(OSError, match="not an OME-Zarr store"):
        gigavox.open(tmp_path)


def test_convert_raw_with_shape_and_dtype(tmp_path):
    data = ramp_volume(shape=(20, 24, 28), dtype=np.int16)
    data.astype(">i2").tofile(tmp_path / "v.raw")
    summary = gigavox.convert(tmp_path / "v.raw", tmp_path / "v.zarr", shape=data.shape, dtype="i16",
                              endian="big", brick=16, progress=False)
    assert summary["shape"] == data.shape and summary["dtype"] == "i16"
    args = dict(size=(24, 24), spp=1)
    a = gigavox.Renderer(gigavox.open(tmp_path / "v.zarr"), backend="cpu").render(**args)
    b = gigavox.Renderer(gigavox.Volume.from_numpy(data, brick=16), backend="cpu").render(**args)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
