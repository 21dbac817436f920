"""napari's 3D view of an image layer as a :class:`gigavox.Camera`.

napari's conventions (0.9.x: ``napari/components/camera.py``, ``napari/_vispy/camera.py`` and vispy's
``ArcballCamera``, which draws the view):

- scene coordinates are the displayed world axes in ``dims.displayed`` order (z, y, x for a 3-D layer);
  ``camera.center`` is a point and ``view_direction`` / ``up_direction`` are directions in them: the
  camera looks along ``view_direction`` through ``center`` and ``up_direction`` is up on the canvas;
- the canvas' right is ``view × up`` (scene coordinates) when ``camera.handedness`` is right, the default
  orientation (towards, down, right), and ``−(view × up)`` when it is left;
- ``zoom`` is canvas pixels (logical, not device) per world unit on both canvas axes: the frame spans
  ``w/zoom × h/zoom`` world units at the centre;
- ``perspective`` 0 is orthographic; otherwise it is the vertical field of view in degrees, with the
  eye ``(h/zoom) / (2·tan(fov/2))`` from the centre (vispy's auto-distance: the centre's plane spans the
  same frame as the orthographic view);
- a layer voxel i's centre is at world ``translate + i·scale`` (pixel centres).

gigavox's world (x, y, z) is the layer's world (z, y, x) reversed, with the volume placed so that
every voxel centre lands where napari puts it: ``origin = translate − ½·scale`` (gigavox: voxel i's
centre at ``origin + (i+½)·spacing``). Reversing the axis order is a reflection, so a right-handed
napari view is a mirror image in gigavox's right-handed world: :class:`View` renders with the
un-mirrored gigavox camera and flips the image's columns (``mirror``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np

import gigavox
from gigavox import ArgumentError


@dataclass(frozen=True)
class View:
    """A napari view in gigavox's terms: render ``camera`` at ``size`` (device pixels, width × height)
    and pass the image through :meth:`apply`."""

    camera: gigavox.Camera
    size: Tuple[int, int]
    mirror: bool

    def apply(self, image: np.ndarray) -> np.ndarray:
        """The rendered image as napari's canvas shows it (columns flipped for a mirrored view)."""
        return np.ascontiguousarray(image[:, ::-1]) if self.mirror else image


def map_camera(center: Sequence[float], view_direction: Sequence[float], up_direction: Sequence[float], *,
               right_handed: bool, zoom: float, perspective: float, canvas_size: Tuple[float, float],
               device_size: Tuple[int, int], axes: Sequence[int],
               bounds: Tuple[Sequence[float], Sequence[float]]) -> View:
    """The gigavox view of a napari camera.

    ``center``, ``view_direction``, ``up_direction``: the napari camera's, in scene coordinates;
    ``axes[k]``: the layer's array axis (0 = z, 1 = y, 2 = x) that scene axis k displays;
    ``canvas_size``: the view box in logical pixels (width, height) that ``zoom`` refers to;
    ``device_size``: the image to render, in device pixels; ``bounds``: the volume's world box in
    gigavox's (x, y, z), which the orthographic eye is placed behind.
    """
    if sorted(axes) != [0, 1, 2]:
        raise ArgumentError(f"the displayed axes must be the layer's three axes, got {tuple(axes)}")
    if not (zoom > 0 and math.isfinite(zoom)):
        raise ArgumentError(f"napari's zoom must be positive and finite, got {zoom!r}")
    # Scene vector s → gigavox vector g: scene axis k is array axis axes[k], which is gigavox axis 2 − axes[k].
    to_world = np.zeros((3, 3))
    for k, j in enumerate(axes):
        to_world[2 - j, k] = 1.0
    c = to_world @ np.asarray(center, float)
    v_scene = np.asarray(view_direction, float)
    u_scene = np.asarray(up_direction, float)
    forward = to_world @ (v_scene / np.linalg.norm(v_scene))
    up = to_world @ (u_scene / np.linalg.norm(u_scene))
    right_scene = np.cross(v_scene, u_scene) * (1.0 if right_handed else -1.0)
    # gigavox's image right is forward × up; napari's canvas right is to_world · right_scene.
    mirror = float(np.dot(np.cross(forward, up), to_world @ right_scene)) < 0.0

    width, height = (float(s) for s in canvas_size)
    if perspective == 0:
        lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
        # Orthographic rays start on the eye's plane: put it behind every point of the box.
        distance = float(np.linalg.norm(c - (lo + hi) / 2) + np.linalg.norm(hi - lo)) + 1.0
        camera = gigavox.Camera(tuple(c - forward * distance), tuple(c), tuple(up), ortho=width / zoom)
    else:
        fov = float(perspective)
        distance = (height / zoom) / (2.0 * math.tan(math.radians(fov) / 2.0))
        camera = gigavox.Camera(tuple(c - forward * distance), tuple(c), tuple(up), fov=fov)
    return View(camera, (int(device_size[0]), int(device_size[1])), mirror)


def layer_placement(layer) -> Tuple[Tuple[float, float, float], Tuple[float, float, float]]:
    """``(spacing, origin)`` in array order (z, y, x) that put a gigavox volume where napari draws
    ``layer``; :class:`ArgumentError` for transforms gigavox cannot draw (rotations, shears, affines,
    flips, more or fewer than three dimensions)."""
    if layer.ndim != 3:
        raise ArgumentError(f"gigavox renders 3-D layers; {layer.name!r} has {layer.ndim} dimensions")
    scale = np.asarray(layer.scale, float)
    translate = np.asarray(layer.translate, float)
    if not np.all(scale > 0):
        raise ArgumentError(f"gigavox cannot draw a flipped layer: {layer.name!r} has scale {tuple(scale)}")
    if not (np.allclose(layer.rotate, np.eye(3)) and np.allclose(layer.shear, 0)
            and np.allclose(layer.affine.affine_matrix, np.eye(4))):
        raise ArgumentError(f"gigavox draws axis-aligned volumes only: {layer.name!r} is rotated, sheared "
                            "or has an affine transform")
    origin = translate - scale / 2
    return (tuple(float(s) for s in scale), tuple(float(o) for o in origin))  # type: ignore[return-value]


def napari_view(viewer, layer, device_size: Tuple[int, int], canvas_size: Tuple[float, float]) -> View:
    """The gigavox view of ``viewer``'s current 3D camera on ``layer`` (see the module's docstring)."""
    dims = viewer.dims
    if dims.ndisplay != 3:
        raise ArgumentError("napari shows a 2D view; gigavox renders the 3D view (press the 2D/3D button)")
    spacing, origin = layer_placement(layer)
    first = dims.ndim - 3  # napari aligns a layer's axes with the world's last ones
    if any(a < first for a in dims.displayed):
        raise ArgumentError(f"napari displays world axes {tuple(dims.displayed)}; gigavox renders the "
                            f"layer's own three axes {tuple(range(first, dims.ndim))}")
    shape = np.asarray(layer.data[0].shape if layer.multiscale else layer.data.shape, float)
    lo = np.asarray(origin)
    hi = lo + shape * np.asarray(spacing)
    camera = viewer.scene.camera
    return map_camera(camera.center, camera.view_direction, camera.up_direction,
                      right_handed=str(camera.handedness) == "right", zoom=float(camera.zoom),
                      perspective=float(camera.perspective), canvas_size=canvas_size, device_size=device_size,
                      axes=[a - first for a in dims.displayed], bounds=(tuple(lo[::-1]), tuple(hi[::-1])))
