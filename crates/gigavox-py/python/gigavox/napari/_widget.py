"""The dock widget: napari's current 3D view of an image layer rendered by gigavox at full detail and
drawn over napari's canvas.

Threads: everything napari (camera, layers, the canvas) is read on the Qt thread, which turns it into an
immutable :class:`_Job`; one worker thread renders jobs, newest first (a job waiting when a newer one
arrives is replaced, never rendered), and hands images back through a queued Qt signal. So the Qt
event loop never waits on a render, and the worker never touches napari.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, Tuple

import numpy as np
from qtpy.QtCore import QEvent, QObject, QTimer, Signal
from qtpy.QtWidgets import (QCheckBox, QComboBox, QFormLayout, QLabel, QProgressBar, QSpinBox, QVBoxLayout,
                            QWidget)

import gigavox

from ._camera import View, layer_placement, napari_view
from ._reader import open_source

if TYPE_CHECKING:
    import napari

#: How long the camera must rest before the converged still replaces the interactive frames.
STILL_DELAY_MS = 300
#: Interactive frames a still streams with (each shown, each abandoned for a newer camera) before
#: ``Renderer.render`` converges it regardless.
MAX_STREAMING_FRAMES = 64
#: The transfer function's extinction at the top of the window, times the volume's largest world extent:
#: the ``grayscale`` preset's ramp (``TransferFunction.presets()``), so a constant slab a tenth of the
#: volume deep is opaque at any scale.
EXTINCTION = 40.0
#: Colormap samples in the transfer function (linear between them).
TF_SAMPLES = 33
#: Interactive frames' size relative to the canvas on the CPU backend (a quarter of the rays: frames
#: while the camera moves at a few per second even on two cores); the GPU renders them at full size.
CPU_FRAME_SCALE = 0.5


def transfer_function(layer, size: float) -> List[List[float]]:
    """The gigavox transfer function points of ``layer``'s colormap, gamma and opacity: colour
    ``colormap(t)`` and extinction ``EXTINCTION · t · alpha(t) · opacity / size`` at ``t = v ** gamma`` for
    ``v`` over the window — an opacity ramp, so what is dark in napari's colormap is also transparent
    (what direct volume rendering needs: napari's default MIP has no opacity to map)."""
    v = np.linspace(0.0, 1.0, TF_SAMPLES)
    t = v ** float(layer.gamma)
    rgba = np.asarray(layer.colormap.map(t), float)
    extinction = EXTINCTION * t * rgba[:, 3] * float(layer.opacity) / size
    return [[float(v[i]), *map(float, rgba[i, :3]), float(extinction[i])] for i in range(TF_SAMPLES)]


@dataclass(frozen=True)
class _Job:
    """One render request, everything read from napari already."""

    seq: int
    still: bool
    layer: int  # id(layer): one Renderer per layer, so its streaming session and pools persist
    volume_key: Tuple[Any, ...]  # the layer's Renderer is rebuilt when this changes
    open_volume: Callable[[], gigavox.Volume]
    view: View
    frame_scale: Optional[float]  # None: by the backend (CPU_FRAME_SCALE on the CPU, else 1)
    spp: int
    look: Dict[str, Any]  # tf, window, shading, background: the same for frames and stills


@dataclass(frozen=True)
class _Result:
    seq: int
    kind: str  # "frame", "still" or "error"
    image: Optional[np.ndarray] = None  # as napari's canvas shows it (mirrored where the view says)
    view: Optional[View] = None
    message: str = ""


class _Bridge(QObject):
    """Carries results from the worker to the Qt thread (a queued connection: it lives on the Qt thread)."""

    result = Signal(object)


class _Worker(threading.Thread):
    def __init__(self, backend: str, deliver: Callable[[_Result], None]) -> None:
        super().__init__(name="gigavox-napari", daemon=True)
        self._backend = backend
        self._deliver = deliver
        self._wake = threading.Condition()
        self._job: Optional[_Job] = None
        self._closed = False
        self._renderers: Dict[int, Tuple[Tuple[Any, ...], gigavox.Renderer]] = {}
        self._forget: List[int] = []

    def submit(self, job: _Job) -> None:
        with self._wake:
            self._job = job  # replaces a job still waiting: only the latest camera is rendered
            self._wake.notify()

    def forget(self, layer: int) -> None:
        """Drops a removed layer's Renderer (and its pools) before the next job."""
        with self._wake:
            self._forget.append(layer)

    def close(self) -> None:
        with self._wake:
            self._closed = True
            self._wake.notify()

    def _superseded(self) -> bool:
        return self._job is not None or self._closed

    def run(self) -> None:
        while True:
            with self._wake:
                while self._job is None and not self._closed:
                    self._wake.wait()
                if self._closed:
                    self._renderers.clear()
                    return
                job, self._job = self._job, None
                for layer in self._forget:
                    self._renderers.pop(layer, None)
                self._forget.clear()
            try:
                self._render(job)
            except Exception as e:  # shown in the widget; the worker goes on with the next job
                self._deliver(_Result(job.seq, "error", message=f"{type(e).__name__}: {e}"))

    def _renderer(self, job: _Job) -> gigavox.Renderer:
        held = self._renderers.get(job.layer)
        if held is None or held[0] != job.volume_key:
            self._renderers.pop(job.layer, None)  # free the old pools before allocating new ones
            held = (job.volume_key, gigavox.Renderer(job.open_volume(), backend=self._backend))
            self._renderers[job.layer] = held
        return held[1]

    def _render(self, job: _Job) -> None:
        renderer = self._renderer(job)
        camera = job.view.camera
        scale = job.frame_scale or (CPU_FRAME_SCALE if renderer.backend.startswith("cpu") else 1.0)
        frame_size = tuple(max(1, round(s * scale)) for s in job.view.size)
        start = time.perf_counter()
        frames = idle = 0
        # A still first streams with interactive frames, each shown and each given up as soon as a newer
        # camera waits, until every brick they need is resident — or until they stop bringing bricks in
        # (the pools hold less than a frame's working set) — then Renderer.render converges it.
        while True:
            if job.still and self._superseded():
                return
            image = renderer.frame(camera, frame_size, **job.look)
            frames += 1
            stats = renderer.stats or {}
            converged = stats.get("convergence") == "converged"
            # A frame's requests are produced after it, so a first frame brings nothing in: two in a row.
            produced = stats.get("bricks_produced", 0) + stats.get("cache", {}).get("tiles_produced", 0)
            idle = 0 if produced else idle + 1
            message = (f"frame {frame_size[0]}×{frame_size[1]}"
                       f"{'' if converged else ', streaming'}: {stats.get('seconds_total', 0.0):.2f} s")
            if job.still:
                message = f"still: streaming bricks, frame {frames}"
            self._deliver(_Result(job.seq, "frame", job.view.apply(image), job.view, message))
            if not job.still or converged or idle >= 2 or frames >= MAX_STREAMING_FRAMES:
                break
        if not job.still:
            return
        if self._superseded():
            return
        try:
            image = renderer.render(camera, job.view.size, spp=job.spp, **job.look)
            note = ""
        except gigavox.ConvergenceError as e:
            image, note = e.image, f" (unfinished: {e})"
        w, h = job.view.size
        self._deliver(_Result(job.seq, "still", job.view.apply(image), job.view,
                              f"still {w}×{h}, spp {job.spp}: {time.perf_counter() - start:.2f} s{note}"))


class _CanvasImage:
    """gigavox's image drawn over napari's canvas: a vispy Image visual in the canvas' view box, whose
    coordinates are logical pixels from the top left (y down, as image rows), drawn after napari's
    scene and before napari's own canvas overlays (scale bar, text: order 10**6).

    Private napari API, as of napari 0.9.x: ``viewer.window._qt_viewer.canvas`` (a ``VispyCanvas``),
    its ``view`` (the vispy ``ViewBox`` napari draws the layers in) and ``_scene_canvas`` (the vispy
    ``SceneCanvas``: ``pixel_scale``, ``events.resize``).
    """

    ORDER = 10**5

    def __init__(self, viewer) -> None:
        from vispy.scene.visuals import Image
        from vispy.visuals.transforms import STTransform

        self.canvas = viewer.window._qt_viewer.canvas
        self.visual = Image(parent=self.canvas.view, interpolation="nearest", clim=(0, 255))
        self.visual.order = self.ORDER
        self.visual.set_gl_state("translucent", depth_test=False, cull_face=False)
        self.visual.transform = STTransform()
        self.visual.visible = False

    def logical_size(self) -> Tuple[float, float]:
        w, h = self.canvas.view.rect.size
        return float(w), float(h)

    def device_size(self) -> Tuple[int, int]:
        w, h = self.logical_size()
        scale = float(self.canvas._scene_canvas.pixel_scale)
        return max(1, round(w * scale)), max(1, round(h * scale))

    def show(self, image: np.ndarray) -> None:
        """Draws ``image`` (h, w, 4 uint8) stretched over the whole view box: a still pixel for pixel, a
        smaller interactive frame interpolated."""
        w, h = self.logical_size()
        exact = (image.shape[1], image.shape[0]) == self.device_size()
        interpolation = "nearest" if exact else "linear"
        if self.visual.interpolation != interpolation:
            self.visual.interpolation = interpolation
        self.visual.set_data(image)
        self.visual.transform.scale = (w / image.shape[1], h / image.shape[0], 1.0)
        self.visual.visible = True
        self.visual.update()

    def hide(self) -> None:
        if self.visual.visible:
            self.visual.visible = False
            self.visual.update()

    def remove(self) -> None:
        self.visual.parent = None


def _volume_source(layer) -> Tuple[Tuple[Any, ...], Callable[[], gigavox.Volume]]:
    """What ``layer``'s gigavox volume is (a key that changes when it must be rebuilt) and how to make it
    (run on the worker: opening a store or copying an array takes time). A layer the plugin opened
    reopens its source (``metadata["gigavox"]``); any other image layer renders its own data."""
    spacing, origin = layer_placement(layer)
    source = layer.metadata.get("gigavox")
    if source is not None:
        shape = tuple(layer.data[0].shape if layer.multiscale else layer.data.shape)

        def reopen() -> gigavox.Volume:
            volume = open_source(source)
            if tuple(volume.shape) != shape:
                raise gigavox.ArgumentError(f"the layer's data (shape {shape}) is no longer its gigavox source's "
                                            f"(shape {tuple(volume.shape)})")
            if not np.allclose(volume.spacing, spacing, rtol=1e-6):
                raise gigavox.ArgumentError(f"the layer's scale {spacing} differs from its volume's spacing "
                                            f"{tuple(volume.spacing)}: gigavox renders the volume's own voxels")
            return volume.with_origin(origin)

        return ("source", json.dumps(source, sort_keys=True), spacing, origin), reopen

    data = layer.data
    levels = list(data) if layer.multiscale else [data]

    def wrap() -> gigavox.Volume:
        finest = levels[0]
        if isinstance(finest, np.ndarray):
            array = finest if finest.dtype in _NATIVE else finest.astype(np.float32)
            return gigavox.Volume.from_numpy(array, spacing, name=layer.name, origin=origin)
        # gigavox's levels must each halve the one before (an OME-Zarr pyramid); others are box-filtered.
        usable = [finest]
        for level in levels[1:]:
            if tuple(level.shape) != tuple(-(-s // 2) for s in usable[-1].shape):
                break
            usable.append(level)
        return gigavox.Volume.from_array(usable, spacing, name=layer.name, origin=origin)

    return ("data", id(data), spacing, origin), wrap


_NATIVE = tuple(np.dtype(t) for t in (np.uint8, np.uint16, np.int16, np.float32))


class RenderWidget(QWidget):
    """Renders napari's current 3D view of an image layer with gigavox, at full detail, over napari's
    canvas: interactive frames while the camera moves, the converged still once it rests for
    :data:`STILL_DELAY_MS`. ``backend`` as for :class:`gigavox.Renderer`; ``frame_scale`` sizes the
    interactive frames relative to the canvas (default: :data:`CPU_FRAME_SCALE` on the CPU backend, 1 on
    a GPU); stills always have the canvas' device pixels."""

    #: Emitted on the Qt thread after an image is drawn: "frame" or "still" (or "error").
    rendered = Signal(str)

    def __init__(self, napari_viewer: "napari.viewer.Viewer", backend: str = "auto",
                 frame_scale: Optional[float] = None, parent=None) -> None:
        super().__init__(parent)
        # napari hands plugin widgets a proxy that refuses private attributes; the overlay needs the
        # canvas (see _CanvasImage), so the widget works with the viewer itself.
        self.viewer = getattr(napari_viewer, "__wrapped__", napari_viewer)
        napari_viewer = self.viewer
        self.frame_scale = frame_scale
        #: The image last drawn (h, w, 4 uint8, as on the canvas) and the view it shows.
        self.image: Optional[np.ndarray] = None
        self.view: Optional[View] = None
        #: What the widget showed last: "frame", "still" or "error" (then ``status`` says why).
        self.last_kind = ""
        self._seq = 0
        self._shown = -1
        self._layer = None
        self._docked = False

        self._overlay = _CanvasImage(napari_viewer)
        self._bridge = _Bridge()
        self._bridge.result.connect(self._on_result)
        self._worker = _Worker(backend, self._bridge.result.emit)
        self._worker.start()

        self.layer_box = QComboBox()
        self.enabled_box = QCheckBox("draw with gigavox")
        self.enabled_box.setChecked(True)
        self.shading_box = QComboBox()
        self.shading_box.addItems(["phong", "none"])
        self.spp_box = QSpinBox()
        self.spp_box.setRange(1, 4)
        self.spp_box.setValue(2)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1)
        self.progress.setTextVisible(False)
        self.status = QLabel("")
        self.status.setWordWrap(True)
        form = QFormLayout()
        form.addRow("layer", self.layer_box)
        form.addRow("shading", self.shading_box)
        form.addRow("still spp", self.spp_box)
        layout = QVBoxLayout(self)
        layout.addWidget(self.enabled_box)
        layout.addLayout(form)
        layout.addWidget(self.progress)
        layout.addWidget(self.status)
        layout.addStretch(1)

        # Camera events arrive in bursts (one per changed field, per draw): one job per event-loop turn.
        self._frame_timer = QTimer(self)
        self._frame_timer.setSingleShot(True)
        self._frame_timer.setInterval(0)
        self._frame_timer.timeout.connect(lambda: self._submit(still=False))
        self._still_timer = QTimer(self)
        self._still_timer.setSingleShot(True)
        self._still_timer.setInterval(STILL_DELAY_MS)
        self._still_timer.timeout.connect(lambda: self._submit(still=True))

        self.layer_box.currentIndexChanged.connect(self._on_layer_choice)
        self.enabled_box.toggled.connect(self.schedule)
        self.shading_box.currentIndexChanged.connect(self.schedule)
        self.spp_box.valueChanged.connect(self._schedule_still)
        napari_viewer.scene.camera.events.connect(self.schedule)
        napari_viewer.dims.events.ndisplay.connect(self.schedule)
        napari_viewer.dims.events.order.connect(self.schedule)
        napari_viewer.canvas.events.background_color.connect(self.schedule)
        napari_viewer.layers.events.inserted.connect(self._refresh_layers)
        napari_viewer.layers.events.removed.connect(self._refresh_layers)
        self._overlay.canvas._scene_canvas.events.resize.connect(self.schedule)
        self._refresh_layers()

    # Layers.

    _LAYER_EVENTS = ("contrast_limits", "colormap", "gamma", "opacity", "scale", "translate", "rotate", "shear",
                     "affine", "data", "visible")

    def _image_layers(self) -> list:
        from napari.layers import Image

        return [layer for layer in self.viewer.layers if isinstance(layer, Image)]

    def _refresh_layers(self, event=None) -> None:
        layers = self._image_layers()
        if event is not None and getattr(event, "type", "") == "removed":
            self._worker.forget(id(event.value))
        current = self._layer if self._layer in layers else None
        if current is None:
            candidates = [layer for layer in layers if layer.ndim == 3] or layers
            current = candidates[-1] if candidates else None
        self.layer_box.blockSignals(True)
        self.layer_box.clear()
        self.layer_box.addItems([layer.name for layer in layers])
        if current is not None:
            self.layer_box.setCurrentIndex(layers.index(current))
        self.layer_box.blockSignals(False)
        self._select(current)

    def _on_layer_choice(self, index: int) -> None:
        layers = self._image_layers()
        self._select(layers[index] if 0 <= index < len(layers) else None)

    def _select(self, layer) -> None:
        if layer is self._layer:
            self.schedule()
            return
        if self._layer is not None:
            for name in self._LAYER_EVENTS:
                getattr(self._layer.events, name).disconnect(self.schedule)
        self._layer = layer
        if layer is not None:
            for name in self._LAYER_EVENTS:
                getattr(layer.events, name).connect(self.schedule)
        self.schedule()

    @property
    def settled(self) -> bool:
        """Whether the image drawn is the converged still of napari's current view (nothing pending)."""
        return (self.last_kind == "still" and self._shown == self._seq and not self._frame_timer.isActive()
                and not self._still_timer.isActive())

    @property
    def layer(self):
        """The image layer rendered."""
        return self._layer

    @layer.setter
    def layer(self, layer) -> None:
        self.layer_box.setCurrentIndex(self._image_layers().index(layer))

    # Requests.

    def schedule(self, event=None) -> None:
        """Something napari shows changed: an interactive frame now, the still once things rest."""
        self._frame_timer.start()
        self._still_timer.start()

    def _schedule_still(self, event=None) -> None:
        self._still_timer.start()

    def _active(self) -> bool:
        return (self.enabled_box.isChecked() and self._layer is not None and self._layer.visible
                and self.viewer.dims.ndisplay == 3)

    def job(self, still: bool) -> _Job:
        """The render request for napari's current view (read on the Qt thread)."""
        layer = self._layer
        if self.viewer.canvas.grid.enabled:
            raise gigavox.ArgumentError("napari's grid mode is on: gigavox renders the single view")
        key, open_volume = _volume_source(layer)
        view = napari_view(self.viewer, layer, self._overlay.device_size(), self._overlay.logical_size())
        spacing, _ = layer_placement(layer)
        shape = layer.data[0].shape if layer.multiscale else layer.data.shape
        size = max(n * s for n, s in zip(shape, spacing))
        lo, hi = (float(c) for c in layer.contrast_limits)
        background = np.asarray(self.viewer.canvas.background_color, float)[:3]
        look = {"tf": transfer_function(layer, size), "window": (lo, hi), "shading": self.shading_box.currentText(),
                # Opaque: napari's own (coarse) rendering of the layer must not show through.
                "background": (*map(float, background), 1.0)}
        self._seq += 1
        return _Job(self._seq, still, id(layer), key, open_volume, view, self.frame_scale, self.spp_box.value(), look)

    def _submit(self, still: bool) -> None:
        if not self._active():
            self._overlay.hide()
            self.progress.setRange(0, 1)
            self._still_timer.stop()
            return
        try:
            job = self.job(still)
        except gigavox.Error as e:
            self._still_timer.stop()
            self._overlay.hide()
            self.progress.setRange(0, 1)
            self.status.setText(f"gigavox: {e}")
            self.last_kind = "error"
            return
        if still:
            self.progress.setRange(0, 0)  # busy until the still arrives
        self._worker.submit(job)

    def _on_result(self, result: _Result) -> None:
        if result.seq < self._shown:
            return  # an older camera's image, arriving after a newer one's
        self._shown = result.seq
        self.status.setText(result.message if result.kind != "error" else f"gigavox: {result.message}")
        if result.kind == "error":
            self._overlay.hide()
            self.progress.setRange(0, 1)
            self.last_kind = "error"
        elif self._active():
            assert result.image is not None
            self.image, self.view, self.last_kind = result.image, result.view, result.kind
            self._overlay.show(result.image)
            if result.kind == "still" and result.seq == self._seq:
                self.progress.setRange(0, 1)
                self.progress.setValue(1)
        self.rendered.emit(result.kind)

    def close_worker(self) -> None:
        """Stops rendering and removes the overlay (the widget closes)."""
        self._frame_timer.stop()
        self._still_timer.stop()
        self._worker.close()
        self._overlay.remove()

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        self.close_worker()
        super().closeEvent(event)

    def event(self, event) -> bool:
        # napari's "remove dock widget" (the dock's ×) unparents the widget rather than closing it.
        if event.type() == QEvent.ParentChange:
            if self.parent() is not None:
                self._docked = True
            elif self._docked:
                self.close_worker()
        return super().event(event)
