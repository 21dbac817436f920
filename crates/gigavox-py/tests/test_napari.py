"""The napari plugin with napari running for real: a shown viewer on a display with OpenGL (Xvfb and Mesa's
llvmpipe in CI: ``xvfb-run -a -s "-screen 0 1280x1024x24" python -m pytest tests/test_napari.py``).

Skips when napari or a display is missing; fails instead with GIGAVOX_REQUIRE_NAPARI=1 (CI sets it).
Renders on the CPU backend, on small volumes and a 320×256 canvas.
"""

import importlib
import json
import os
import sys
import time

import numpy as np
import pytest

import gigavox

_REQUIRED = os.environ.get("GIGAVOX_REQUIRE_NAPARI") == "1"


def _unavailable(reason):
    if _REQUIRED:
        pytest.fail(f"{reason} (GIGAVOX_REQUIRE_NAPARI=1)", pytrace=False)
    pytest.skip(reason, allow_module_level=True)


try:
    import napari
    from qtpy.QtCore import QTimer
    from qtpy.QtWidgets import QApplication
except ImportError as e:
    _unavailable(f"napari is not installed ({e})")
if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) \
        or os.environ.get("QT_QPA_PLATFORM") == "offscreen":
    _unavailable("no display with OpenGL for napari's canvas (run under xvfb-run)")

from gigavox.napari import RenderWidget, layer_placement, map_camera, napari_get_reader, napari_view  # noqa: E402
from gigavox.napari._widget import transfer_function  # noqa: E402

CANVAS = (320, 256)
# An off-centre letter L (a bar along y, a foot along +x, a stub along +z) on anisotropic voxels: every
# mirror, axis swap or offset moves some part of it.
SPACING = (1.5, 1.0, 0.75)
TRANSLATE = (5.0, -3.0, 2.0)
CAMERAS = [  # (angles, zoom factor on the reset view, perspective)
    ((0.0, 0.0, 0.0), 1.0, 0.0),
    ((20.0, 30.0, 40.0), 1.0, 0.0),
    ((-30.0, 60.0, 10.0), 1.6, 0.0),
    ((10.0, -40.0, 70.0), 0.9, 45.0),
    ((45.0, 20.0, -30.0), 1.2, 30.0),
]
# napari's other conventions: a left-handed orientation, and y and z displayed in each other's place.
ARRANGEMENTS = [(("away", "down", "right"), (0, 1, 2)), (("towards", "down", "right"), (1, 0, 2))]
DEFAULT_ARRANGEMENT = (("towards", "down", "right"), (0, 1, 2))
# What the L's silhouettes in napari's and gigavox's images must share: measured 0.92–0.96 (napari's
# nearest-voxel MIP against gigavox unshaded, whose edges are softer: where the L is thin its opacity
# fades), while the deliberately wrong mappings below reach at most 0.33.
IOU_BOUND = 0.85


def wait_until(condition, timeout=60.0):
    app = QApplication.instance()
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, "timed out waiting for napari"
        app.processEvents()
        time.sleep(0.002)


def settle(widget):
    wait_until(lambda: widget.settled)


def letter_l():
    a = np.zeros((64, 64, 64), np.float32)
    a[8:20, 10:50, 36:44] = 1
    a[8:20, 42:50, 44:60] = 1
    a[20:40, 10:18, 36:44] = 1
    return a


def silhouette(rgba, background):
    return np.abs(rgba[..., :3].astype(int) - np.asarray(background[:3]) * 255).max(-1) > 64


def iou(a, b):
    return float((a & b).sum()) / max(1, int((a | b).sum()))


def luminance(rgba):
    return rgba[..., :3].astype(float) @ np.array([0.299, 0.587, 0.114])


def high_frequency(rgba, mask):
    """Mean |Laplacian| of the luminance over ``mask`` (high-frequency energy: detail)."""
    y = luminance(rgba)
    lap = np.abs(4 * y[1:-1, 1:-1] - y[:-2, 1:-1] - y[2:, 1:-1] - y[1:-1, :-2] - y[1:-1, 2:])
    return float(lap[mask[1:-1, 1:-1]].mean())


def erode(mask, steps):
    for _ in range(steps):
        mask = mask & np.roll(mask, 1, 0) & np.roll(mask, -1, 0) & np.roll(mask, 1, 1) & np.roll(mask, -1, 1)
    return mask


@pytest.fixture(scope="module")
def viewer():
    v = napari.Viewer(show=True)
    qt = v.window._qt_viewer
    qt.dockLayerList.setVisible(False)
    qt.dockLayerControls.setVisible(False)
    qt.canvas.native.setFixedSize(*CANVAS)
    yield v
    v.close()


@pytest.fixture
def widget(viewer):
    viewer.layers.clear()
    viewer.dims.ndisplay = 3
    w = RenderWidget(viewer, backend="cpu")
    yield w
    w.close_worker()
    viewer.layers.clear()
    arrange(viewer, *DEFAULT_ARRANGEMENT)


def arrange(viewer, orientation, order):
    viewer.scene.camera.orientation = orientation
    viewer.dims.order = order


def show(viewer, angles, zoom, perspective):
    camera = viewer.scene.camera
    viewer.reset_view()
    camera.angles = angles
    camera.zoom = camera.zoom * zoom
    camera.perspective = perspective


def napari_screenshot(viewer, widget):
    """napari's own drawing of the view: the gigavox overlay off."""
    widget.enabled_box.setChecked(False)
    wait_until(lambda: not widget._overlay.visual.visible)
    shot = viewer.screenshot(canvas_only=True)
    widget.enabled_box.setChecked(True)
    return shot


def test_manifest_lists_every_scene_and_is_installed():
    from importlib.metadata import entry_points

    import npe2

    (entry,) = [e for e in entry_points(group="napari.manifest") if e.name == "gigavox"]
    assert entry.value == "gigavox:napari.yaml"
    manifest = npe2.PluginManifest.from_file(os.path.join(os.path.dirname(gigavox.__file__), "napari.yaml"))
    assert manifest.name == "gigavox"
    assert [s.key for s in manifest.contributions.sample_data] == list(gigavox.SCENES)
    commands = {c.id: c.python_name for c in manifest.contributions.commands}
    for sample in manifest.contributions.sample_data:
        module, _, name = commands[sample.command].partition(":")
        assert callable(getattr(importlib.import_module(module), name))


def test_reader_opens_a_converted_store_as_one_multiscale_layer(tmp_path, viewer):
    viewer.layers.clear()
    z, y, x = np.indices((70, 50, 40))
    a = ((x * 3 + y * 5 + z * 7) % 251).astype(np.uint16)
    store = tmp_path / "ramp.zarr"
    gigavox.convert(a, store, spacing=(2.0, 1.0, 0.5), brick=16, progress=False)
    assert napari_get_reader(str(tmp_path)) is None  # a folder without zarr.json
    (layer,) = viewer.open(str(store), plugin="gigavox")
    volume = gigavox.open(store)
    assert layer.multiscale
    shapes = [tuple(level.shape) for level in layer.data]
    assert shapes[0] == (70, 50, 40)
    for finer, coarser in zip(shapes, shapes[1:]):
        assert coarser == tuple(-(-s // 2) for s in finer)
    assert len(shapes) == volume.tree["levels"] >= 3
    np.testing.assert_allclose(layer.scale, (2.0, 1.0, 0.5))
    np.testing.assert_allclose(layer.translate, (1.0, 0.5, 0.25))  # voxel 0's centre, half a voxel in
    for k, (scale, translate) in enumerate(volume.level_transforms):
        np.testing.assert_allclose(scale, np.array([2.0, 1.0, 0.5]) * 2 ** k)
        np.testing.assert_allclose(translate, np.array([1.0, 0.5, 0.25]) * 2 ** k)
    # napari places the coarser levels by the shapes' ratios: level 1's voxel 0 spans level 0's 0 and 1.
    np.testing.assert_allclose(layer.downsample_factors[1], (2, 2, 2))
    assert tuple(layer.contrast_limits) == tuple(volume.contrast_limits)
    assert layer.metadata["gigavox"] == {"kind": "store", "location": str(store)}
    np.testing.assert_array_equal(np.asarray(layer.data[0][3:9, 10:20, 5]), a[3:9, 10:20, 5].astype(np.float32))


def test_reader_raw_volumes_with_sidecars(tmp_path, monkeypatch):
    a = (np.arange(6 * 5 * 4, dtype=np.int16) * 37 - 900).reshape(6, 5, 4)
    (tmp_path / "ct.raw").write_bytes(a.astype("<i2").tobytes())
    (tmp_path / "ct.json").write_text(json.dumps({"dims_xyz": [4, 5, 6], "dtype": "int16",
                                                  "spacing_mm_xyz": [0.5, 0.25, 2.0]}))
    for opened in ("ct.raw", "ct.json"):
        ((data, kwargs, kind),) = napari_get_reader(str(tmp_path / opened))(None)
        assert kind == "image" and kwargs["multiscale"]
        np.testing.assert_array_equal(np.asarray(data[0]), a.astype(np.float32))
        assert kwargs["scale"] == (2.0, 0.25, 0.5) and kwargs["units"] == ("millimeter",) * 3
        np.testing.assert_allclose(kwargs["translate"], (1.0, 0.125, 0.25))
    assert napari_get_reader(str(tmp_path / "missing.raw")) is None
    (tmp_path / "lonely.raw").write_bytes(b"\0" * 8)
    assert napari_get_reader(str(tmp_path / "lonely.raw")) is None  # no sidecar: dims unknown
    (tmp_path / "other.json").write_text("{}")
    assert napari_get_reader(str(tmp_path / "other.json")) is None

    # A sidecar of another name naming a compressed file (as the CT bunny's).
    zstandard = pytest.importorskip("zstandard")
    (tmp_path / "scan_u8.raw.zst").write_bytes(zstandard.ZstdCompressor().compress(a.astype(np.uint8).tobytes()))
    (tmp_path / "scan.json").write_text(json.dumps({"file": "scan_u8.raw.zst", "dims_xyz": [4, 5, 6], "dtype": "u8"}))
    ((data, kwargs, _),) = napari_get_reader(str(tmp_path / "scan_u8.raw.zst"))(None)
    np.testing.assert_array_equal(np.asarray(data[0]), a.astype(np.uint8).astype(np.float32))
    assert "units" not in kwargs
    (tmp_path / "short.raw").write_bytes(b"\0" * 7)
    (tmp_path / "short.json").write_text(json.dumps({"dims_xyz": [2, 2, 2], "dtype": "u8"}))
    with pytest.raises(gigavox.FileError, match="7 bytes, but dims_xyz and dtype"):
        napari_get_reader(str(tmp_path / "short.raw"))(None)
    monkeypatch.setitem(sys.modules, "zstandard", None)  # import fails
    (tmp_path / "again.json").write_text(json.dumps({"file": "scan_u8.raw.zst", "dims_xyz": [4, 5, 6], "dtype": "u8"}))
    with pytest.raises(gigavox.FileError, match="needs the zstandard package"):
        napari_get_reader(str(tmp_path / "again.json"))(None)


def test_sample_scene_opens_as_a_multiscale_layer(viewer):
    viewer.layers.clear()
    (layer,) = viewer.open_sample("gigavox", "sphere")
    volume = gigavox.scene("sphere")
    assert layer.multiscale and [tuple(d.shape) for d in layer.data] == [tuple(v.shape) for v in volume.levels]
    assert layer.metadata["gigavox"] == {"kind": "scene", "name": "sphere"}
    viewer.layers.clear()


def test_overlay_shows_the_object_where_napari_does(viewer, widget):
    layer = viewer.add_image(letter_l(), scale=SPACING, translate=TRANSLATE, colormap="gray", contrast_limits=(0, 1),
                             interpolation3d="nearest")
    widget.shading_box.setCurrentText("none")  # silhouettes without Phong's dark rims
    background = viewer.canvas.background_color
    spacing, origin = layer_placement(layer)
    volume = gigavox.Volume.from_numpy(letter_l(), spacing).with_origin(origin)
    reference = gigavox.Renderer(volume, backend="cpu")
    look = {"tf": transfer_function(layer, 64 * max(SPACING)), "window": (0, 1), "spp": 1, "shading": "none",
            "background": (*background[:3], 1)}
    right, wrong = [], []
    for angles, zoom, perspective in CAMERAS:
        show(viewer, angles, zoom, perspective)
        settle(widget)
        ours = viewer.screenshot(canvas_only=True)
        # What the canvas shows is the widget's image, pixel for pixel.
        assert ours.shape[:2] == widget.image.shape[:2] == (CANVAS[1], CANVAS[0])
        assert np.abs(ours[..., :3].astype(int) - widget.image[..., :3]).max() <= 1
        theirs = napari_screenshot(viewer, widget)
        napari_mask = silhouette(theirs, background)
        assert napari_mask.sum() > 2000, "napari drew too little of the L to compare"
        right.append(iou(silhouette(ours, background), napari_mask))

        # Deliberately wrong mappings must fail the same bound: x and z swapped, and the half-voxel
        # placement error scaled up to 8 voxels.
        camera = viewer.scene.camera
        lo = np.asarray(origin)[::-1]
        args = dict(right_handed=True, zoom=camera.zoom, perspective=camera.perspective, canvas_size=CANVAS,
                    device_size=CANVAS, bounds=(lo, lo + 64 * np.asarray(spacing)[::-1]))
        swapped = map_camera(camera.center, camera.view_direction, camera.up_direction, axes=(2, 1, 0), **args)
        shifted_center = np.asarray(camera.center) + 8 * np.asarray(SPACING)
        shifted = map_camera(shifted_center, camera.view_direction, camera.up_direction, axes=(0, 1, 2), **args)
        for view in (swapped, shifted):
            image = view.apply(reference.render(view.camera, view.size, **look))
            wrong.append(iou(silhouette(image, background), napari_mask))
    for orientation, order in ARRANGEMENTS:
        arrange(viewer, orientation, order)
        show(viewer, (20.0, 30.0, 40.0), 1.0, 0.0)
        settle(widget)
        ours = viewer.screenshot(canvas_only=True)
        right.append(iou(silhouette(ours, background), silhouette(napari_screenshot(viewer, widget), background)))
    print("IoU with napari:", " ".join(f"{v:.3f}" for v in right), "; wrong mappings:",
          " ".join(f"{v:.3f}" for v in wrong))
    assert min(right) >= IOU_BOUND, right
    assert max(wrong) < IOU_BOUND - 0.2, wrong


def test_still_equals_renderer_render_of_the_mapped_view(tmp_path, viewer, widget):
    z, y, x = np.indices((48, 40, 56))
    a = (np.hypot(np.hypot(x - 30, y - 18), z - 24) < 15) * (120 + (x * 7 + y * 3) % 100)
    store = tmp_path / "ball.zarr"
    gigavox.convert(a.astype(np.uint8), store, spacing=(1.0, 1.25, 0.8), brick=16, progress=False)
    (layer,) = viewer.open(str(store), plugin="gigavox")
    layer.colormap = "magma"
    layer.contrast_limits = (60, 230)
    widget.shading_box.setCurrentText("phong")
    widget.spp_box.setValue(2)
    show(viewer, (15.0, -35.0, 60.0), 1.3, 0.0)
    settle(widget)
    view = widget.view
    assert view == napari_view(viewer, layer, (CANVAS[0], CANVAS[1]), CANVAS)
    spacing, origin = layer_placement(layer)
    volume = gigavox.open(store).with_origin(origin)
    size = max(n * s for n, s in zip(volume.shape, spacing))
    image = gigavox.Renderer(volume, backend="cpu").render(
        view.camera, view.size, tf=transfer_function(layer, size), window=(60, 230), shading="phong", spp=2,
        background=(*viewer.canvas.background_color[:3], 1))
    np.testing.assert_array_equal(widget.image, view.apply(image))


def test_full_detail_where_napari_draws_the_coarsest_level(tmp_path, viewer, widget):
    # A ball of 2-voxel checkerboard cubes: level 0 shows them, level 2 (what napari draws) averages them away.
    z, y, x = np.indices((128, 128, 128))
    ball = np.hypot(np.hypot(x - 64, y - 64), z - 64) < 56
    a = (ball * np.where((x // 2 + y // 2 + z // 2) % 2 == 0, 250, 40)).astype(np.uint8)
    store = tmp_path / "checker.zarr"
    gigavox.convert(a, store, spacing=(1.0, 1.0, 1.0), brick=32, progress=False)
    (layer,) = viewer.open(str(store), plugin="gigavox")
    layer.contrast_limits = (0, 255)
    show(viewer, (10.0, 25.0, -20.0), 1.0, 0.0)
    settle(widget)
    assert layer.data_level == len(layer.data) - 1 == 2  # napari's 3D: the coarsest level
    ours = viewer.screenshot(canvas_only=True)
    theirs = napari_screenshot(viewer, widget)
    background = viewer.canvas.background_color
    inside = erode(silhouette(ours, background) & silhouette(theirs, background), 6)
    assert inside.sum() > 10000
    # gigavox itself, two levels coarser (lod_bias 4): what the overlay would show without the fine level.
    view = widget.view
    coarse = view.apply(gigavox.Renderer(gigavox.open(store).with_origin(layer_placement(layer)[1]), backend="cpu")
                        .render(view.camera, view.size, lod_bias=4.0, spp=widget.spp_box.value(),
                                tf=transfer_function(layer, 128.0), window=(0, 255), background=(*background[:3], 1)))
    ours_hf, theirs_hf, coarse_hf = (high_frequency(img, inside) for img in (ours, theirs, coarse))
    print(f"mean |Laplacian|: gigavox {ours_hf:.1f}, napari {theirs_hf:.1f}, gigavox two levels coarser {coarse_hf:.1f}")
    assert ours_hf > 4 * max(theirs_hf, coarse_hf)


def test_the_qt_thread_keeps_running_while_a_still_renders(tmp_path, viewer, widget):
    z, y, x = np.indices((96, 96, 96))
    a = ((np.sin(x * 0.4) * np.cos(y * 0.3) * np.sin(z * 0.35) + 1) * 100).astype(np.uint8)
    layer = viewer.add_image(a, scale=(1, 1, 1))
    widget.spp_box.setValue(2)
    ticks = []
    timer = QTimer()
    timer.timeout.connect(lambda: ticks.append(time.monotonic()))
    timer.start(5)
    kinds = []
    widget.rendered.connect(lambda kind: kinds.append((kind, time.monotonic())))
    # A burst of cameras, one per event-loop turn: frames only for some, the still only for the last.
    for k in range(30):
        viewer.scene.camera.angles = (5.0 + k, 30.0 - k, 10.0)
        QApplication.processEvents()
    settle(widget)
    timer.stop()
    assert widget.view == napari_view(viewer, layer, CANVAS, CANVAS)
    assert sum(kind == "still" for kind, _ in kinds) == 1
    # The worker ran Renderer.render between the still's last streaming frame and the still: had it run on
    # the Qt thread, no tick would fall in between. The first tick waits for napari to draw that frame
    # (Qt's work); after it ticks come every 5–10 ms, sharing the 2 cores with the render.
    frame_shown = [t for kind, t in kinds if kind == "frame"][-1]
    end = [t for kind, t in kinds if kind == "still"][-1]
    during = [t for t in ticks if frame_shown <= t <= end]
    assert during, "no tick while the still rendered: the Qt thread was blocked"
    assert end - during[0] > 0.2, "the still was too quick to tell"
    gaps = np.diff([*during, end])
    print(f"still {end - frame_shown:.2f} s, {len(during)} ticks, longest gap {gaps.max() * 1000:.0f} ms "
          f"after napari's draw of {(during[0] - frame_shown) * 1000:.0f} ms")
    assert len(during) >= 10 and gaps.max() < (end - during[0]) / 2


def test_what_gigavox_cannot_draw_hides_the_overlay_with_a_reason(viewer, widget):
    layer = viewer.add_image(letter_l(), scale=SPACING)
    settle(widget)
    assert widget._overlay.visual.visible
    layer.rotate = 30
    wait_until(lambda: "axis-aligned" in widget.status.text())
    assert not widget._overlay.visual.visible
    layer.rotate = 0
    settle(widget)
    viewer.dims.ndisplay = 2  # napari's own 2D slice, full detail already: nothing drawn over it
    wait_until(lambda: not widget._overlay.visual.visible)
