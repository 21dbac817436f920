"""A store gigavox converts opens right in napari's own readers: the builtin zarr reader and
napari-ome-zarr (no display needed: the readers' layer data become napari layers as `viewer.open`
makes them). Skips without napari and napari-ome-zarr unless GIGAVOX_REQUIRE_NAPARI=1 (CI)."""

import os

import numpy as np
import pytest

import gigavox
from conftest import ramp_volume


def _napari():
    try:
        import napari  # noqa: F401
        import napari_ome_zarr  # noqa: F401
        import npe2
        from napari.plugins import _initialize_plugins  # napari 0.9: registers the builtin plugin
    except ImportError as e:
        if os.environ.get("GIGAVOX_REQUIRE_NAPARI") == "1":
            pytest.fail(f"GIGAVOX_REQUIRE_NAPARI=1 but napari cannot be imported: {e}")
        pytest.skip(f"napari and napari-ome-zarr not installed ({e})")
    _initialize_plugins()
    return npe2


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("napari")
    data = ramp_volume(shape=(24, 40, 48), dtype=np.int16)
    path = tmp / "ct.zarr"
    gigavox.convert(data, path, brick=8, spacing=(1.5, 0.75, 0.75), unit="mm", window=(-100, 2000),
                    progress=False)
    return path, data


def _layers(npe2, path, plugin):
    from napari.layers import Layer

    out = npe2.read([str(path)], plugin_name=plugin, stack=False)
    return [Layer.create(t[0], t[1] if len(t) > 1 else {}, t[2] if len(t) > 2 else "image") for t in out]


def test_the_builtin_reader_opens_the_levels_not_the_statistics(store):
    npe2 = _napari()
    path, data = store
    layers = _layers(npe2, path, "napari")
    assert len(layers) == 1
    layer = layers[0]
    assert layer.multiscale
    shapes = [tuple(d.shape) for d in layer.data]
    assert shapes == [level.shape for level in gigavox.open(path).levels]
    assert shapes[0] == data.shape
    np.testing.assert_array_equal(np.asarray(layer.data[0]), data)


def test_napari_ome_zarr_reads_scale_units_and_contrast(store):
    npe2 = _napari()
    path, data = store
    layers = _layers(npe2, path, "napari-ome-zarr")
    assert len(layers) == 1
    layer = layers[0]
    volume = gigavox.open(path)
    assert layer.multiscale and [tuple(d.shape) for d in layer.data] == [lv.shape for lv in volume.levels]
    scale, translate = volume.level_transforms[0]
    np.testing.assert_allclose(layer.scale, scale)
    assert [str(u) for u in layer.units] == ["millimeter"] * 3
    assert tuple(layer.contrast_limits) == (-100.0, 2000.0)
    # napari-ome-zarr 0.10 drops OME's translation (the voxel-centre offset, docs/napari.md): either
    # none or the store's own, never anything else.
    assert np.allclose(layer.translate, 0) or np.allclose(layer.translate, translate)


def test_the_plugin_reads_a_store_over_http_as_from_its_folder(store):
    """gigavox's own reader (no display needed): a store served over HTTP opens as the same multiscale
    layer as its folder — levels, placement, unit and contrast from the remote metadata."""
    import functools
    import http.server
    import threading

    _napari()
    from gigavox.napari import napari_get_reader

    path, data = store
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(path.parent))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/{path.name}"
        (local,) = napari_get_reader(str(path))(str(path))
        (remote,) = napari_get_reader(url)(url)
        for key in ("scale", "translate", "contrast_limits", "units", "multiscale"):
            assert local[1][key] == remote[1][key], key
        assert remote[1]["units"] == ("millimeter",) * 3
        assert [lv.shape for lv in remote[0]] == [lv.shape for lv in local[0]]
        np.testing.assert_array_equal(remote[0][0][3:9, ::5, 7], data[3:9, ::5, 7].astype(np.float32))
        np.testing.assert_array_equal(np.asarray(remote[0][-1]), np.asarray(local[0][-1]))
    finally:
        server.shutdown()
