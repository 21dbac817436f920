"""gigavox: ray-guided streaming volume rendering (GigaVoxels) from Python.

numpy arrays, lazy array-likes (zarr, dask, h5py, memmaps), OME-Zarr stores (folders or http:// URLs)
and procedural scenes in; numpy images out. Rendering runs in Rust with the GIL released; Ctrl-C
interrupts a long render after the current pass.

    >>> import numpy as np, gigavox
    >>> vol = gigavox.Volume.from_numpy(np.zeros((32, 32, 32), np.uint8))
    >>> img = gigavox.Renderer(vol, backend="cpu").render(size=(32, 32))
    >>> img.shape, img.dtype
    ((32, 32, 4), dtype('uint8'))

Axis conventions: arrays are (z, y, x), C-ordered; ``spacing`` and ``shape`` follow the array's axis
order. World space is (x, y, z) as everywhere in gigavox: a volume of shape (Z, Y, X) and spacing
(sz, sy, sx) occupies [0, X·sx] × [0, Y·sy] × [0, Z·sz]; camera positions are world (x, y, z).
"""

from __future__ import annotations

import builtins
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import weakref
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _gigavox
from ._gigavox import ArgumentError, ConvergenceError, Error, FileError

#: The package's version (the Rust crates' version).
__version__: str = _gigavox.__version__

__all__ = [
    "__version__",
    "Error",
    "ArgumentError",
    "FileError",
    "ConvergenceError",
    "Volume",
    "LevelArray",
    "Renderer",
    "Camera",
    "TransferFunction",
    "Image",
    "open",
    "scene",
    "convert",
    "view",
    "WebViewer",
    "PRESETS",
    "SCENES",
]

#: Transfer function presets (their extinctions scale with the volume's size).
PRESETS: Tuple[str, ...] = tuple(_gigavox.PRESETS)
#: Built-in procedural scenes.
SCENES: Tuple[str, ...] = tuple(_gigavox.SCENES)

_DTYPES = {np.dtype(np.uint8): "u8", np.dtype(np.uint16): "u16", np.dtype(np.int16): "i16", np.dtype(np.float32): "f32"}
_DEFAULT_BRICK = 32


def _floats(value: Any, count: int, message: str) -> List[float]:
    """``value`` as ``count`` floats, or :class:`ArgumentError` with ``message`` and the value."""
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ArgumentError(f"{message}, got {value!r}") from None
    if len(out) != count:
        raise ArgumentError(f"{message}, got {value!r}")
    return out


def _light(light: Any) -> Optional[List[float]]:
    """A render's ``light`` as three or six floats (None stays None); the native side checks the count
    and the ranges."""
    if light is None:
        return None
    try:
        return [float(v) for v in light]
    except (TypeError, ValueError):
        raise ArgumentError(f"light must be (x, y, z) or (x, y, z, r, g, b), got {light!r}") from None


def _number(value: Any, what: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ArgumentError(f"{what} must be a number, got {value!r}") from None


def _shadow_cone(cone: Any) -> Optional[float]:
    """``shadow_cone`` in degrees, or None for no shadows (``None`` or ``"off"``)."""
    if cone is None or (isinstance(cone, str) and cone.strip().lower() == "off"):
        return None
    if isinstance(cone, str):
        raise ArgumentError(f'shadow_cone must be an angle in degrees, None or "off", got {cone!r}')
    return _number(cone, "shadow_cone")


def _window(window: Any) -> Optional[Tuple[float, float]]:
    """A render's ``window`` as ``(lo, hi)`` floats (None stays None)."""
    if window is None:
        return None
    lo, hi = _floats(window, 2, "window must be (lo, hi)")
    return (lo, hi)


def _triple(value: Any, what: str) -> Tuple[float, float, float]:
    try:
        t = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ArgumentError(f"{what} must be three numbers, got {value!r}") from None
    if len(t) != 3 or not all(math.isfinite(v) for v in t):
        raise ArgumentError(f"{what} must be three finite numbers, got {value!r}")
    return t  # type: ignore[return-value]


def _spacing(spacing: Any) -> Tuple[float, float, float]:
    t = _triple(spacing, "spacing (z, y, x)")
    if any(v <= 0 for v in t):
        raise ArgumentError(f"spacing must be positive, got {spacing!r}")
    return t


def _origin(origin: Any) -> Tuple[float, float, float]:
    return _triple(origin, "origin (z, y, x)")


def _check_dtype(dtype: Any) -> np.dtype:
    dt = np.dtype(dtype)
    if dt.newbyteorder("=") in _DTYPES and dt.byteorder not in ("=", "|"):
        dt = dt.newbyteorder("=")
    if dt not in _DTYPES:
        raise ArgumentError(f"unsupported dtype {dt} (use uint8, uint16, int16 or float32)")
    return dt


def _bytes(value: Union[int, str], what: str) -> int:
    if isinstance(value, bool):
        raise ArgumentError(f"{what} must be a byte count or a size such as '256MiB', got {value!r}")
    if isinstance(value, int):
        if value <= 0:
            raise ArgumentError(f"{what} must be positive, got {value}")
        return value
    if isinstance(value, str):
        try:
            count = _gigavox.parse_bytes(value)  # the CLI's syntax: 4096, 64KiB, 16MiB, 2GiB
        except ArgumentError as e:
            raise ArgumentError(f"{what}: {e}") from None
        if count <= 0:
            raise ArgumentError(f"{what} must be positive, got {value!r}")
        return count
    raise ArgumentError(f"{what} must be a byte count or a size such as '256MiB', got {value!r}")


def _declared_chunks(array: Any) -> Optional[Tuple[int, int, int]]:
    """The chunk shape an array-like reads in, when it says: zarr's shards (one read decodes a whole
    shard's index) or chunks, dask's ``chunksize``, h5py's ``chunks``."""
    for attribute in ("shards", "chunksize", "chunks"):
        value = getattr(array, attribute, None)
        try:
            chunks = tuple(int(v) for v in value)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            continue  # absent, None, or dask's tuple of tuples
        if len(chunks) == 3 and all(v > 0 for v in chunks):
            return chunks  # type: ignore[return-value]
    return None


def _block_shape(array: Any, shape: Tuple[int, int, int], brick: int, itemsize: int) -> Tuple[int, int, int]:
    """The aligned blocks a level is read in: its chunks, each axis grown by whole chunks to at least a
    brick (fewer, larger reads), while a block stays under 64 MiB; a brick where it declares none."""
    chunks = _declared_chunks(array)
    if chunks is None:
        return (brick, brick, brick)
    block = list(chunks)
    for axis in range(3):
        while block[axis] < brick and block[axis] < shape[axis]:
            grown = block[axis] + chunks[axis]
            if math.prod(block) // block[axis] * grown * itemsize > 64 << 20:
                break
            block[axis] = grown
    return (block[0], block[1], block[2])


class Volume:
    """A volume ready to render. Build one with :meth:`from_numpy`, :meth:`from_array`,
    :func:`gigavox.open` or :func:`gigavox.scene`.

    The volume occupies the world box ``bounds``: from ``origin`` (the outer corner of voxel 0, given
    in array order (z, y, x) like ``spacing``) over ``extent``. Cameras are in world (x, y, z).
    """

    __slots__ = ("_inner", "_source", "_origin")

    def __init__(self, inner: "_gigavox.Volume", source: Any = None,
                 origin: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self._inner = inner
        self._source = source  # keeps a lazy array-like alive
        self._origin = _origin(origin)

    def with_origin(self, origin: Sequence[float]) -> "Volume":
        """The same volume (the same data, nothing copied) placed with its voxel 0's outer corner at
        ``origin`` (z, y, x)."""
        return Volume(self._inner, self._source, origin)

    @classmethod
    def from_numpy(cls, array: np.ndarray, spacing: Sequence[float] = (1.0, 1.0, 1.0), *, n: int = 2,
                   brick: int = _DEFAULT_BRICK, name: str = "numpy array",
                   origin: Sequence[float] = (0.0, 0.0, 0.0)) -> "Volume":
        """A dense in-memory volume from a 3-D array (z, y, x) of uint8, uint16, int16 or float32.

        A read-only C-contiguous array (``np.load(path, mmap_mode="r")``, or after
        ``a.setflags(write=False)``) is read in place, never copied: only the coarser levels of the
        pyramid (1/7 of its size for ``n=2``) are made. A writable array is copied once (a renderer must
        not see voxels change under it); a non-contiguous one is made contiguous first. The image equals
        ``gigavox render`` of the same bytes as a raw file, bit for bit.
        ``spacing`` is the voxel size per array axis (z, y, x) in world units; ``origin`` the world
        position of voxel 0's outer corner, also (z, y, x); ``n`` the tree's branching factor,
        ``brick`` the brick edge M. Values must be finite (NaN and inf raise :class:`ArgumentError`).
        """
        if not isinstance(array, np.ndarray):
            raise ArgumentError(
                f"from_numpy expects a numpy.ndarray, got {type(array).__name__} "
                "(use Volume.from_array for lazy array-likes)")
        if array.ndim != 3:
            raise ArgumentError(f"expected a 3-D array (z, y, x), got {array.ndim}-D with shape {array.shape}")
        dt = _check_dtype(array.dtype)
        array = np.ascontiguousarray(array, dtype=dt)
        if 0 in array.shape:
            raise ArgumentError(f"array shape {array.shape} has an empty axis")
        inner = _gigavox.from_numpy(array, _spacing(spacing), int(n), int(brick), str(name))
        # A weak reference only (the renderer holds the voxels): `gigavox.view` re-reads the array.
        return cls(inner, ("numpy", weakref.ref(array)), _origin(origin))

    @classmethod
    def from_array(cls, array: Any, spacing: Sequence[float] = (1.0, 1.0, 1.0), *, n: int = 2,
                   brick: int = _DEFAULT_BRICK, value_range: Optional[Tuple[float, float]] = None,
                   name: Optional[str] = None, origin: Sequence[float] = (0.0, 0.0, 0.0),
                   read_cache: Union[int, str] = "256MiB") -> "Volume":
        """A lazy volume over any array-like with ``shape``, ``dtype`` and slicing (zarr-python arrays,
        dask arrays, h5py datasets, numpy memmaps): bricks are read on demand, each through one slice
        ``array[z0:z1, y0:y1, x0:x1]``, as the rays ask. Slices are whole chunks (zarr's shards or
        chunks, dask's and h5py's chunks; brick-sized blocks for arrays that declare none), grown to at
        least a brick per axis: each is read once and kept, up to ``read_cache`` bytes, for every brick
        that overlaps it, so a chunk is decompressed or computed once rather than once per brick.

        ``array`` may also be a sequence of levels, finest first, each reduced by ``n`` per axis (an
        OME-Zarr multiscale's arrays): coarse bricks then read the coarse levels. Levels coarser than the
        coarsest given one are box-filtered from it brick by brick — with a single array the root brick
        reads the whole array once, slab by slab (never all in memory).

        Integer data is normalised over its type's range; float32 needs ``value_range=(lo, hi)`` or it
        is computed by scanning the coarsest given level slab by slab. As with :meth:`from_numpy`,
        voxels must be finite: a brick holding NaN or inf makes the render that reads it raise
        :class:`ArgumentError`. ``spacing`` and ``origin`` as in :meth:`from_numpy`.
        """
        levels = list(array) if isinstance(array, (list, tuple)) else [array]
        if not levels:
            raise ArgumentError("from_array needs at least one array")
        shapes = []
        dtype = None
        for i, level in enumerate(levels):
            try:
                shape = tuple(int(s) for s in level.shape)
                dt = np.dtype(level.dtype)
            except (AttributeError, TypeError) as e:
                raise ArgumentError(f"level {i} has no usable shape and dtype ({e})") from None
            if len(shape) != 3:
                raise ArgumentError(f"expected 3-D arrays (z, y, x), level {i} has shape {shape}")
            dt = _check_dtype(dt)
            if dtype is not None and dt != dtype:
                raise ArgumentError(f"level {i} is {dt} but level 0 is {dtype}")
            dtype = dt
            shapes.append(shape)
        assert dtype is not None

        def read(level: int, z0: int, z1: int, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
            block = levels[level][z0:z1, y0:y1, x0:x1]
            if hasattr(block, "compute"):  # dask
                block = block.compute()
            return np.ascontiguousarray(np.asarray(block), dtype=dtype)

        if value_range is None and dtype == np.float32:
            coarsest = levels[-1]
            lo, hi = math.inf, -math.inf
            step = max(1, (1 << 24) // max(1, shapes[-1][1] * shapes[-1][2]))
            for z in range(0, shapes[-1][0], step):
                block = np.asarray(read(len(levels) - 1, z, min(z + step, shapes[-1][0]), 0, shapes[-1][1], 0,
                                        shapes[-1][2]))
                finite = block[np.isfinite(block)]
                if finite.size:
                    lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
            del coarsest
            value_range = (lo, hi) if lo <= hi else (0.0, 1.0)
        if name is None:
            name = type(levels[0]).__name__
        blocks = [_block_shape(level, shape, int(brick), dtype.itemsize) for level, shape in zip(levels, shapes)]
        inner = _gigavox.from_array(read, shapes, blocks, _bytes(read_cache, "read_cache"), _DTYPES[dtype],
                                    _spacing(spacing), int(n), int(brick),
                                    None if value_range is None else (float(value_range[0]), float(value_range[1])),
                                    str(name))
        return cls(inner, levels, _origin(origin))

    @property
    def shape(self) -> Tuple[int, int, int]:
        """Voxels per axis (z, y, x)."""
        return self._inner.shape

    @property
    def spacing(self) -> Tuple[float, float, float]:
        """Voxel size per axis (z, y, x) in world units."""
        return self._inner.spacing

    @property
    def extent(self) -> Tuple[float, float, float]:
        """World size (x, y, z)."""
        return self._inner.extent

    @property
    def origin(self) -> Tuple[float, float, float]:
        """World position of voxel 0's outer corner, in array order (z, y, x) like ``spacing``."""
        return self._origin

    @property
    def bounds(self) -> Tuple[Tuple[float, float, float], Tuple[float, float, float]]:
        """The world box the volume occupies, ``((x0, y0, z0), (x1, y1, z1))``."""
        lo = self._offset()
        return lo, tuple(lo[i] + self.extent[i] for i in range(3))  # type: ignore[return-value]

    @property
    def centre(self) -> Tuple[float, float, float]:
        """The centre of ``bounds``, world (x, y, z)."""
        lo, hi = self.bounds
        return tuple((lo[i] + hi[i]) * 0.5 for i in range(3))  # type: ignore[return-value]

    def _offset(self) -> Tuple[float, float, float]:
        """``origin`` in world order (x, y, z): where the renderer's own box [0, extent] is moved to."""
        z, y, x = self._origin
        return (x, y, z)

    @property
    def name(self) -> str:
        return self._inner.name

    @property
    def value_range(self) -> Tuple[float, float]:
        """The data values normalised 0 and 1 stand for."""
        return self._inner.value_range

    @property
    def unit(self) -> Optional[str]:
        """The unit of ``spacing`` (an OME-Zarr unit name such as ``"millimeter"``) when the store's
        axes name one, else None."""
        return self._inner.unit

    @property
    def contrast_limits(self) -> Tuple[float, float]:
        """The contrast a viewer opens the volume with, in data units: a store's display window (its
        ``omero`` channel's start and end, which ``convert`` writes) when it has one, else
        ``default_window``."""
        return self._inner.contrast_limits

    @property
    def levels(self) -> List["LevelArray"]:
        """The volume's levels of detail, finest first (as an OME-Zarr multiscale image lists them): lazy
        array-likes of shape (z, y, x) whose slices read the voxels the rays sample (float32, data
        units), whatever the volume comes from — a store, a numpy or lazy array, an OpenVDB grid, a
        procedural scene. Each level is reduced by the tree's N per axis; see
        :attr:`level_transforms` for where its voxels lie."""
        return [LevelArray(self, k, shape) for k, shape in enumerate(self._inner.level_shapes)]

    @property
    def level_transforms(self) -> List[Tuple[Tuple[float, float, float], Tuple[float, float, float]]]:
        """``(scale, translate)`` of each level, finest first, each in array order (z, y, x): voxel ``j``
        of level ``k`` has its centre at ``translate + j·scale``, with ``scale = spacing·N^k`` and
        ``translate = origin + ½·scale`` — OME-Zarr's ``coordinateTransformations`` as ``convert``
        writes them, and napari's ``scale``/``translate`` of a multiscale layer."""
        n = int(self.tree["n"])
        out = []
        for k in range(len(self._inner.level_shapes)):
            scale = tuple(s * n ** k for s in self.spacing)
            translate = tuple(o + 0.5 * sc for o, sc in zip(self._origin, scale))
            out.append((scale, translate))
        return out  # type: ignore[return-value]

    @property
    def default_window(self) -> Tuple[float, float]:
        """The window (data units, mapped onto the transfer function's [0, 1]) that :meth:`Renderer.render`
        uses when given none: the data's range (a store's measured range, a type's full range for
        integer arrays, the finite min and max of float data)."""
        return self._inner.default_window

    @property
    def default_tf(self) -> str:
        """The transfer function preset :meth:`Renderer.render` uses when given none (``"grayscale"``
        for data; each built-in scene has its own). See :meth:`TransferFunction.presets`."""
        return self._inner.default_tf

    @property
    def view_direction(self) -> Tuple[float, float, float]:
        """The direction (world x, y, z, from the centre towards the eye) the default camera looks from."""
        return self._inner.view_direction

    @property
    def tree(self) -> dict:
        """``{"n": N, "brick": M, "levels": D}``."""
        return self._inner.tree

    def __repr__(self) -> str:
        text = self._inner.__repr__()
        if any(self._origin):
            text = text[:-1] + f", origin (z, y, x) = {self._origin}>"
        return text


class LevelArray:
    """One level of detail of a :class:`Volume` as a lazy, read-only array-like (``shape`` (z, y, x),
    ``dtype`` float32, ``ndim`` 3): indexing with integers and slices reads just that box through the
    volume's producer (``numpy.asarray`` reads it all). Viewers that take array-likes (napari's
    multiscale layers, dask's ``from_array``) read it directly."""

    __slots__ = ("_volume", "level", "shape")

    dtype = np.dtype(np.float32)
    ndim = 3

    def __init__(self, volume: Volume, level: int, shape: Tuple[int, int, int]) -> None:
        self._volume = volume
        #: 0 is the finest level.
        self.level = level
        self.shape = tuple(int(v) for v in shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key: Any) -> np.ndarray:
        if not isinstance(key, tuple):
            key = (key,)
        if any(k is Ellipsis for k in key):
            at = next(i for i, k in enumerate(key) if k is Ellipsis)
            key = key[:at] + (slice(None),) * (3 - len(key) + 1) + key[at + 1:]
        if len(key) > 3:
            raise IndexError(f"too many indices for a 3-D level: {key!r}")
        key = key + (slice(None),) * (3 - len(key))
        boxes, picks = [], []
        for k, size in zip(key, self.shape):
            if isinstance(k, slice):
                # Read the span the slice covers, then take the slice's own steps inside it.
                idx = range(*k.indices(size))
                if not idx:
                    boxes.append((0, 0))
                    picks.append(slice(0, 0))
                    continue
                lo, hi = min(idx[0], idx[-1]), max(idx[0], idx[-1]) + 1
                boxes.append((lo, hi))
                stop = idx.stop - lo
                picks.append(slice(idx.start - lo, stop if stop >= 0 else None, idx.step))
            else:
                try:
                    i = int(k)  # numpy integers too
                except TypeError:
                    raise IndexError(f"levels take integers and slices, got {k!r}") from None
                if not -size <= i < size:
                    raise IndexError(f"index {i} is out of bounds for an axis of size {size}")
                i %= size
                boxes.append((i, i + 1))
                picks.append(0)
        block = self._volume._inner.read_level(self.level, *boxes)
        return block[tuple(picks)]

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        a = self[...]
        return a if dtype is None else a.astype(dtype)

    def __repr__(self) -> str:
        return f"<gigavox.LevelArray level {self.level} of {self._volume.name!r}: shape {self.shape}, float32>"


def open(location: Union[str, "os.PathLike[str]"], *,  # noqa: A001 - the package's verb
         origin: Sequence[float] = (0.0, 0.0, 0.0), grid: Optional[str] = None) -> Volume:
    """An OME-Zarr store made by ``gigavox convert`` (or another writer): a folder or an http(s):// URL;
    bricks stream from it as the rays ask. Or an OpenVDB file (``.vdb``): the grid ``grid`` names
    (default ``density``, else the first float or double grid) read whole into memory, as
    ``gigavox render FILE.vdb`` shows it (level sets as the depth inside their surface). ``origin`` as
    in :meth:`Volume.from_numpy`."""
    path = os.fspath(location)
    if path.lower().endswith(".vdb"):
        return Volume(_gigavox.open_vdb(path, grid, 2, _DEFAULT_BRICK), path, _origin(origin))
    if grid is not None:
        raise ArgumentError(f"grid= chooses a grid of an OpenVDB (.vdb) file; {path!r} is not one")
    return Volume(_gigavox.open_store(path), path, _origin(origin))


def scene(name: str, *, levels: Optional[int] = None, n: Optional[int] = None, brick: Optional[int] = None,
          seed: int = 1) -> Volume:
    """A built-in procedural scene (``sponge``, ``noise``, ``sphere``, ``torus``) with ``gigavox render``'s
    defaults; ``levels`` is the tree depth (virtual resolution M·N^(levels−1))."""
    return Volume(_gigavox.scene(str(name), levels, n, brick, int(seed)), ("scene", str(name), levels, n, brick,
                                                                          int(seed)))


def _unit(v: Sequence[float], what: str) -> Tuple[float, float, float]:
    t = _triple(v, what)
    norm = math.sqrt(sum(c * c for c in t))
    if norm == 0:
        raise ArgumentError(f"{what} must not be zero")
    return (t[0] / norm, t[1] / norm, t[2] / norm)


def _rotation_from_y(up: Sequence[float]) -> Callable[[Sequence[float]], Tuple[float, float, float]]:
    """The shortest rotation taking +y to ``up`` (a unit vector), as a function on vectors: orbits and
    framings are defined for y-up and turned by it, so every ``up`` gets the same camera moves (for
    z-up, azimuth 0 looks from −y, the front of a scanner's patient, and +x stays +x)."""
    ux, uy, uz = up
    if uy < -1.0 + 1e-9:  # up = −y: half a turn about x
        return lambda v: (v[0], -v[1], -v[2])
    # Rodrigues' formula with axis y × up = (uz, 0, −ux), cos θ = uy, sin θ = |axis|.
    k = 1.0 / (1.0 + uy)

    def rotate(v: Sequence[float]) -> Tuple[float, float, float]:
        x, y, z = v
        # R = I + [a]× + [a]×² / (1 + cos θ) with a = (uz, 0, −ux).
        ax, az = uz, -ux
        cx, cy, cz = -az * y, az * x - ax * z, ax * y  # a × v
        dx, dy, dz = -az * cy, az * cx - ax * cz, ax * cy  # a × (a × v)
        return (x + cx + k * dx, y + cy + k * dy, z + cz + k * dz)

    return rotate


class Camera:
    """A pinhole (or orthographic, with ``ortho`` = frame width in world units) camera; right-handed,
    ``fov`` vertical in degrees; positions in world (x, y, z). ``up`` is the world direction that is up
    in the image: (0, 1, 0) by default, (0, 0, 1) for most CT and microscopy data."""

    __slots__ = ("eye", "target", "up", "fov", "ortho")

    def __init__(self, eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 1.0, 0.0),
                 fov: float = 30.0, *, ortho: Optional[float] = None) -> None:
        self.eye = _triple(eye, "eye")
        self.target = _triple(target, "target")
        self.up = _triple(up, "up")
        self.fov = float(fov)
        self.ortho = None if ortho is None else float(ortho)

    @classmethod
    def orbit(cls, target: Sequence[float], distance: float, azimuth: float = 0.0, elevation: float = 0.0,
              *, up: Sequence[float] = (0.0, 1.0, 0.0), fov: float = 30.0) -> "Camera":
        """A camera ``distance`` from ``target``, turned ``azimuth`` degrees about ``up`` and raised
        ``elevation`` degrees towards it (in (−90, 90)).

        For y-up, azimuth 0 looks along −z and azimuth 90 from +x. Any other ``up`` turns that orbit by
        the shortest rotation taking +y to ``up``: with z-up, azimuth 0 looks along +y (from the front),
        90 from +x, and elevation 90 would look straight down.
        """
        t = _triple(target, "target")
        d = float(distance)
        if not (d > 0 and math.isfinite(d)):
            raise ArgumentError(f"distance must be positive and finite, got {distance!r}")
        el_deg = float(elevation)
        if not -90.0 < el_deg < 90.0:
            raise ArgumentError(f"elevation must be in (-90, 90) degrees (the view would be parallel to up), "
                                f"got {elevation!r}")
        u = _unit(up, "up")
        az, el = math.radians(float(azimuth)), math.radians(el_deg)
        offset = _rotation_from_y(u)((d * math.cos(el) * math.sin(az), d * math.sin(el),
                                      d * math.cos(el) * math.cos(az)))
        return cls(tuple(t[i] + offset[i] for i in range(3)), t, u, fov)

    @classmethod
    def turntable(cls, target: Union["Volume", Sequence[float]], frames: int, *, distance: Optional[float] = None,
                  elevation: float = 20.0, start: float = 0.0, up: Sequence[float] = (0.0, 1.0, 0.0),
                  fov: float = 30.0) -> List["Camera"]:
        """``frames`` cameras evenly spaced on one full turn about ``up`` (an :meth:`orbit` each, azimuth
        ``start + 360·k/frames``), for a movie. ``target`` is a point or a :class:`Volume` (its centre,
        and by default the distance that frames all of it)."""
        count = int(frames)
        if count < 1:
            raise ArgumentError(f"frames must be at least 1, got {frames!r}")
        if isinstance(target, Volume):
            if distance is None:
                # The framing rule's distance for this volume and field of view.
                framed = cls.framing(target, fov=fov, up=up)
                distance = math.dist(framed.eye, framed.target)
            target = target.centre
        if distance is None:
            raise ArgumentError("turntable needs a distance when the target is a point")
        return [cls.orbit(target, distance, float(start) + 360.0 * k / count, elevation, up=up, fov=fov)
                for k in range(count)]

    @classmethod
    def framing(cls, volume: "Volume", direction: Optional[Sequence[float]] = None, fov: float = 30.0, *,
                up: Sequence[float] = (0.0, 1.0, 0.0)) -> "Camera":
        """A camera looking at the volume's centre from ``direction`` (world, from the centre towards the
        eye) that frames all of it: the rule ``gigavox render`` and the viewers use. ``direction``
        defaults to the volume's own three-quarter view, turned with ``up`` as :meth:`orbit` turns."""
        if not isinstance(volume, Volume):
            raise ArgumentError(f"framing needs a gigavox.Volume, got {type(volume).__name__}")
        u = _unit(up, "up")
        if direction is None:
            direction = _rotation_from_y(u)(volume.view_direction)
        d = _unit(direction, "direction")
        eye, target = _gigavox.framing(volume.extent, d, u, float(fov))
        offset = volume._offset()
        return cls(tuple(eye[i] + offset[i] for i in range(3)), tuple(target[i] + offset[i] for i in range(3)),
                   u, fov)

    def _tuple(self):
        return (self.eye, self.target, self.up, self.fov, self.ortho)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Camera) and self._tuple() == other._tuple()

    def __repr__(self) -> str:
        extra = f", ortho={self.ortho}" if self.ortho is not None else ""
        return f"Camera(eye={self.eye}, target={self.target}, up={self.up}, fov={self.fov}{extra})"


class TransferFunction:
    """What a voxel looks like: control points ``[value, r, g, b, extinction]``, linearly
    interpolated. ``value`` in [0, 1] runs over the render's ``window`` (data units: ``window[0]`` maps
    to 0, ``window[1]`` to 1); ``r, g, b`` in [0, 1] are the colour; ``extinction`` (≥ 0, per world unit)
    is how opaque a unit length of that value is (a slab of length L transmits exp(−extinction·L)).
    Or a named preset (see :meth:`presets`), whose extinctions are per the volume's largest world extent
    so that a preset looks alike at any scale."""

    __slots__ = ("_spec",)

    def __init__(self, spec: Union[str, list]) -> None:
        self._spec = spec

    @classmethod
    def from_points(cls, points: Sequence[Sequence[float]]) -> "TransferFunction":
        """Control points ``[[value, r, g, b, extinction], ...]`` (values increasing; checked when
        rendering, with :class:`ArgumentError` naming the bad point)."""
        return cls([_floats(p, 5, "a transfer function point is [value, r, g, b, extinction]") for p in points])

    @classmethod
    def preset(cls, name: str) -> "TransferFunction":
        """A named preset (one of :data:`PRESETS`: ``grayscale``, ``bone``, ``cloud``, ``fire``, ...),
        scaled to the volume it renders; :meth:`presets` lists their points."""
        if name not in PRESETS:
            raise ArgumentError(f"unknown transfer function preset {name!r} (presets: {', '.join(PRESETS)})")
        return cls(name)

    @classmethod
    def from_file(cls, path: Union[str, "os.PathLike[str]"]) -> "TransferFunction":
        """A JSON file ``{"points": [[value, r, g, b, extinction], ...]}`` (read at render time), as
        ``gigavox render --tf FILE`` reads it."""
        return cls(os.fspath(path))

    @staticmethod
    def presets(volume: Optional["Volume"] = None) -> Dict[str, List[List[float]]]:
        """Every preset's control points, by name: scaled for ``volume`` (extinctions per its largest
        world extent), or for a volume one world unit across."""
        size = 1.0 if volume is None else max(volume.extent)
        return {name: [list(p) for p in _gigavox.preset_points(name, size)] for name in PRESETS}

    def points(self, volume: Optional["Volume"] = None) -> List[List[float]]:
        """The control points this transfer function renders with (a preset's scaled for ``volume`` as
        in :meth:`presets`)."""
        if isinstance(self._spec, str):
            if self._spec in PRESETS:
                return self.presets(volume)[self._spec]
            import json

            try:
                with builtins.open(self._spec) as f:
                    return [list(map(float, p)) for p in json.load(f)["points"]]
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise FileError(f"{self._spec}: not a transfer function file ({e})") from None
        return [list(p) for p in self._spec]

    def __repr__(self) -> str:
        return f"TransferFunction({self._spec!r})"


class Image(np.ndarray):
    """A rendered image: a numpy array (h, w, 4) — uint8 straight alpha, or float32 premultiplied —
    that notebooks display (``_repr_png_``) and :meth:`save` writes as PNG. Slices of it stay images
    where they still are one ((h, w) grey, (h, w, 3) RGB)."""

    def _rgba8(self) -> Optional[np.ndarray]:
        """The image as (h, w, 4) uint8 straight alpha, or None when this array is no image."""
        a = np.asarray(self)
        if a.ndim == 2:
            a = a[..., None]
        if a.ndim != 3 or a.shape[0] == 0 or a.shape[1] == 0 or a.shape[2] not in (1, 3, 4):
            return None
        if a.dtype != np.uint8:
            if not np.issubdtype(a.dtype, np.floating):
                return None
            a = a.astype(np.float32)
            if a.shape[2] == 4:
                alpha = np.clip(a[..., 3:4], 0.0, 1.0)
                with np.errstate(invalid="ignore", divide="ignore"):
                    rgb = np.where(alpha > 0, np.clip(a[..., :3] / alpha, 0.0, 1.0), 0.0)
                a = np.concatenate([rgb, alpha], axis=-1)
            a = (np.clip(a, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        if a.shape[2] == 1:
            a = np.repeat(a, 3, axis=2)
        if a.shape[2] == 3:
            a = np.concatenate([a, np.full(a.shape[:2] + (1,), 255, np.uint8)], axis=2)
        return np.ascontiguousarray(a)

    def _repr_png_(self) -> Optional[bytes]:
        rgba = self._rgba8()
        return None if rgba is None else _gigavox.encode_png(rgba)

    def save(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Writes the image as an RGBA PNG (a float image is un-premultiplied and quantised as for
        display). The file appears whole or not at all (written beside it, then renamed)."""
        target = os.fspath(path)
        if not target.lower().endswith(".png"):
            raise ArgumentError(f"Image.save writes PNG files; {target!r} does not end in .png")
        rgba = self._rgba8()
        if rgba is None:
            raise ArgumentError(f"an array of shape {self.shape} and dtype {self.dtype} is not an image")
        png = _gigavox.encode_png(rgba)
        folder = os.path.dirname(os.path.abspath(target))
        import tempfile

        try:
            fd, tmp = tempfile.mkstemp(prefix=".gigavox-", suffix=".png", dir=folder)
        except OSError as e:
            raise FileError(f"cannot write {target}: {e}") from None
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(png)
            os.replace(tmp, target)
        except OSError as e:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise FileError(f"cannot write {target}: {e}") from None


def _as_image(a: np.ndarray) -> Image:
    return a.view(Image)


def _convergence_message(stats: dict, max_passes: int) -> str:
    why = stats.get("convergence")
    passes = stats.get("passes")
    if why == "pass_limit":
        return (f"the still stopped at max_passes={max_passes} after {passes} passes with rays unfinished; "
                "pass a larger max_passes (small pools need more, cheaper passes)")
    return (f"the still stopped after {passes} passes: the brick or node pool is smaller than this view's "
            "working set; pass a larger brick_pool or node_pool to Renderer")


class Renderer:
    """Renders one volume. Its pools (``node_pool``, ``brick_pool``: bytes or sizes such as '256MiB')
    are fixed-size caches that persist between calls, so repeated :meth:`frame` calls stream like an
    interactive viewer; a still converges to the exact full-detail image with any brick pool that
    holds a few bricks (smaller pools take more passes).

    ``backend``: ``"auto"`` (a hardware GPU if there is one, else the CPU), ``"gpu"`` (any adapter,
    software ones included) or ``"cpu"``.

    A renderer may be shared by threads: calls take turns (one renders while the others wait, without
    holding the GIL), and :meth:`reset` waits for a render in progress.
    """

    def __init__(self, volume: Volume, backend: str = "auto", *, node_pool: Union[int, str] = "16MiB",
                 brick_pool: Union[int, str] = "256MiB") -> None:
        if not isinstance(volume, Volume):
            raise ArgumentError(f"Renderer needs a gigavox.Volume, got {type(volume).__name__}")
        self._volume = volume
        self._inner = _gigavox.Renderer(volume._inner, str(backend), _bytes(node_pool, "node_pool"),
                                        _bytes(brick_pool, "brick_pool"))

    @property
    def volume(self) -> Volume:
        return self._volume

    @property
    def backend(self) -> str:
        """The device the rays are cast on."""
        return self._inner.backend

    @property
    def stats(self) -> Optional[dict]:
        """Statistics of the last render or frame: the keys of ``gigavox render --stats`` (passes,
        convergence, rays and samples, bricks produced, pool use, ``bytes_read`` from disk, and
        ``reads``: calls of a lazy volume's slicing, None for other volumes)."""
        import json

        text = self._inner.stats_json
        return None if text is None else json.loads(text)

    def reset(self) -> None:
        """Empties the pools; the next render starts from the root."""
        self._inner.reset()

    def _call(self, interactive: bool, camera: Optional[Camera], size: Tuple[int, int], tf: Any, window: Any,
              shading: str, spp: int, lod_bias: float, step: float, termination: float, background: Any,
              depth_opacity: float, lights: Tuple[Any, Any, Any, Any, Any], lens: Tuple[Any, Any],
              max_passes: int, dtype: Any, depth: bool):
        if camera is not None and not isinstance(camera, Camera):
            raise ArgumentError(f"camera must be a gigavox.Camera, got {type(camera).__name__}")
        try:
            w, h = (int(v) for v in size)
        except (TypeError, ValueError):
            raise ArgumentError(f"size must be (width, height), got {size!r}") from None
        if isinstance(tf, TransferFunction):
            tf = tf._spec
        elif tf is not None and not isinstance(tf, (str, list, tuple)):
            raise ArgumentError(f"tf must be a TransferFunction, a preset name or a list of points, got {tf!r}")
        window = _window(window)
        light, ambient, phase, emission, shadow_cone = lights
        light = _light(light)
        ambient, phase, emission = (_number(v, k) for v, k in ((ambient, "ambient"), (phase, "phase"),
                                                                (emission, "emission")))
        shadow_cone = _shadow_cone(shadow_cone)
        aperture, focus = lens
        aperture = _number(aperture, "aperture")
        focus = None if focus is None else _number(focus, "focus")
        if background is not None:
            background = _floats(background, 4, "background must be (r, g, b, a) in [0, 1]")
        dt = np.dtype(dtype)
        if dt not in (np.dtype(np.uint8), np.dtype(np.float32)):
            raise ArgumentError(f"dtype must be uint8 or float32, got {dt}")
        view = None
        if camera is not None:
            # The renderer's box is [0, extent]; the volume's is moved by its origin.
            o = self._volume._offset()
            eye = tuple(camera.eye[i] - o[i] for i in range(3))
            target = tuple(camera.target[i] - o[i] for i in range(3))
            view = (eye, target, camera.up, camera.fov, camera.ortho)
        out = self._inner.render(view, (w, h), tf, window, str(shading), int(spp), float(lod_bias), float(step),
                                 float(termination), background, float(depth_opacity), light, ambient, phase,
                                 emission, shadow_cone, aperture, focus,
                                 int(max_passes), dt == np.float32, bool(depth), interactive)
        result = (_as_image(out[0]), out[1]) if depth else _as_image(out)
        if not interactive:
            stats = self.stats or {}
            if stats.get("convergence") != "converged":
                raise ConvergenceError(_convergence_message(stats, int(max_passes)), result, stats)
        return result

    def render(self, camera: Optional[Camera] = None, size: Tuple[int, int] = (512, 512), *, tf: Any = None,
               window: Optional[Tuple[float, float]] = None, shading: str = "phong", spp: int = 4,
               lod_bias: float = 1.0, step: float = 0.5, termination: float = 0.99,
               background: Optional[Sequence[float]] = None, depth_opacity: float = 0.5,
               light: Optional[Sequence[float]] = None, phase: float = _gigavox.DEFAULT_PHASE,
               ambient: float = _gigavox.DEFAULT_AMBIENT, emission: float = 0.0,
               shadow_cone: Union[None, float, str] = _gigavox.DEFAULT_SHADOW_CONE, aperture: float = 0.0,
               focus: Optional[float] = None, max_passes: int = 100_000, dtype: Any = np.uint8,
               depth: bool = False):
        """A still image converged to full detail: the very still ``gigavox render`` makes (the same
        bytes on the CPU backend). Each pass continues only the rays that stopped where data was not
        yet in the pools, until every ray is done; then ``spp`` jittered sub-pixel positions are
        converged the same way and averaged.

        Parameters:
            camera: a :class:`Camera` in world coordinates; default: :meth:`Camera.framing` of the volume.
            size: ``(width, height)`` in pixels, each 1–16384.
            tf: a :class:`TransferFunction`, a preset name, a JSON file or a list of points; default:
                the volume's ``default_tf``.
            window: ``(lo, hi)`` in data units, mapped onto the transfer function's [0, 1]; default: the
                volume's ``default_window``.
            shading: ``"phong"`` (lit by a headlight from the gradient), ``"none"`` (emission and
                absorption only) or ``"scatter"`` (single scattering of a directional light with soft
                shadows: clouds, smoke, fog; the transfer function's colour is the albedo). The next five
                keywords are scatter's (``gigavox render --shading scatter``'s flags of the same names).
            light: ``(x, y, z)``, the world direction towards the light, or ``(x, y, z, r, g, b)`` with
                its colour (radiance per channel, ≥ 0; white 1 lights an isotropic medium with its
                albedo); default: from over the viewer's right shoulder, white.
            phase: the Henyey–Greenstein phase function's asymmetry g in (-1, 1): 0 scatters evenly,
                > 0 forward (clouds glow against the light), < 0 backward.
            ambient: the unshadowed sky light, a fraction of the albedo, ≥ 0.
            emission: how strongly the transfer function's colour also emits light of its own, ≥ 0.
            shadow_cone: the light's angular size in degrees, in [0, 90): 0 hard shadows (the
                costliest), wider softer and cheaper; ``None`` or ``"off"``: no shadows.
            spp: sub-pixel rays per pixel, 1–1024 (anti-aliasing).
            lod_bias: level of detail: 1 samples voxels about a pixel wide; 2 coarser and faster, 0.5
                finer. Positive.
            step: the sampling step in voxels of the level sampled (0.5: two samples per voxel). Positive.
            termination: accumulated opacity in (0, 1] at which a ray stops (early ray termination).
            background: ``(r, g, b, a)`` in [0, 1], straight alpha, composited behind the volume;
                default transparent.
            depth_opacity: the opacity in [0, 1] at which a ray's depth is taken (with ``depth=True``).
            max_passes: the most passes the still may take; a still that needs more raises.
            dtype: ``numpy.uint8`` (straight alpha) or ``numpy.float32`` (premultiplied, unquantised).
            depth: also return the (h, w) float32 world distance at which each ray reached
                ``depth_opacity`` (inf: never).
            aperture: depth of field: the radius of a thin lens in world units, ≥ 0 (0: the pinhole
                camera, as ``--aperture``). A pixel's cone widens by the circle of confusion
                ``2·aperture·|t − focus|/focus``, so out-of-focus regions read coarser levels (a blur at
                no extra cost), and with ``spp`` > 1 the rays also spread over the lens.
            focus: the focus distance along the view direction in world units, positive; default: the
                distance from the camera's eye to its target (``--focus``).

        Returns an :class:`Image` (h, w, 4), or ``(image, depth)`` with ``depth=True``. ``stats`` then
        holds the render's statistics.

        Raises :class:`ArgumentError` for bad arguments (and pools too small for a still: fewer than
        three bricks), :class:`ConvergenceError` when the still stops unfinished (its ``image`` and
        ``stats`` attached), ``KeyboardInterrupt`` after the current pass on Ctrl-C.
        """
        return self._call(False, camera, size, tf, window, shading, spp, lod_bias, step, termination, background,
                          depth_opacity, (light, ambient, phase, emission, shadow_cone), (aperture, focus),
                          max_passes, dtype, depth)

    def frame(self, camera: Optional[Camera] = None, size: Tuple[int, int] = (512, 512), *, tf: Any = None,
              window: Optional[Tuple[float, float]] = None, shading: str = "phong", lod_bias: float = 1.0,
              step: float = 0.5, termination: float = 0.99, background: Optional[Sequence[float]] = None,
              depth_opacity: float = 0.5, light: Optional[Sequence[float]] = None,
              phase: float = _gigavox.DEFAULT_PHASE, ambient: float = _gigavox.DEFAULT_AMBIENT,
              emission: float = 0.0, shadow_cone: Union[None, float, str] = _gigavox.DEFAULT_SHADOW_CONE,
              aperture: float = 0.0, focus: Optional[float] = None, dtype: Any = np.uint8,
              depth: bool = False):
        """One interactive pass with what is resident (the finest resident ancestor where data is
        missing), then the bricks its rays asked for are produced: call it again (e.g. per displayed
        frame) and the image sharpens. ``stats["convergence"]`` is ``"converged"`` once nothing is
        missing. Parameters as for :meth:`render`."""
        return self._call(True, camera, size, tf, window, shading, 1, lod_bias, step, termination, background,
                          depth_opacity, (light, ambient, phase, emission, shadow_cone), (aperture, focus), 1,
                          dtype, depth)


class _TextBar:
    def __init__(self, desc: str) -> None:
        self.desc = desc

    def __call__(self, done: int, total: int) -> None:
        width = 30
        filled = int(width * done / max(total, 1))
        sys.stderr.write(f"\r{self.desc} [{'=' * filled}{' ' * (width - filled)}] {done}/{total}")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _progress_callback(progress: Union[bool, Callable[[int, int], None]]):
    if callable(progress):
        return progress, None
    if not progress:
        return None, None
    try:
        from tqdm.auto import tqdm  # notebooks and terminals
    except ImportError:
        return _TextBar("converting"), None
    bar = tqdm(total=0, unit="slice", desc="converting")

    def update(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.update(done - bar.n)

    return update, bar


def _is_array_like(value: Any) -> bool:
    return isinstance(value, np.ndarray) or (
        hasattr(value, "shape") and hasattr(value, "dtype") and hasattr(value, "__getitem__")
        and not isinstance(value, (str, bytes, os.PathLike)))


def convert(input: Any, output: Union[str, "os.PathLike[str]"], *,
            shape: Optional[Tuple[int, int, int]] = None, dtype: Optional[str] = None, endian: str = "little",
            spacing: Optional[Sequence[float]] = None, n: int = 2, brick: int = _DEFAULT_BRICK,
            compression: int = 3, shard: int = 4, threads: Optional[int] = None, force: bool = False,
            progress: Union[bool, Callable[[int, int], None]] = True, grid: Optional[str] = None,
            unit: Optional[str] = None, window: Optional[Tuple[float, float]] = None) -> dict:
    """Converts a volume into a gigavox OME-Zarr store (sharded, zstd-compressed, with per-brick
    statistics), as ``gigavox convert`` does.

    ``input`` is a file or folder (raw with ``shape``/``dtype``, .nrrd, .nii, .npy, .tif, .vdb with
    ``grid`` naming its grid, DICOM or TIFF folders, OME-Zarr), or an array: a numpy array or any array-like with ``shape``, ``dtype`` and
    slicing (dask, zarr-python, h5py, memmaps), read a slab of z-planes at a time (a dask array is
    computed slab by slab, never whole). The store is the same as from the array saved as ``.npy``.

    ``shape`` (raw files only) and ``spacing`` are in array order (z, y, x); ``dtype`` of a raw file is
    ``"u8"``, ``"u16"``, ``"i16"``, ``"f32"``, ...; ``n`` the tree's branching factor, ``brick`` the
    brick edge; ``compression`` the zstd level; ``shard`` bricks per shard edge; ``force`` replaces an
    existing output. ``progress``: True for a progress bar (tqdm when installed, else a text bar on
    stderr), False for none, or a callable ``(done, total)`` in slices. ``unit`` names the spacing's unit
    on the store's axes (``"millimeter"``, ``"micrometer"``, ``"nm"``, ...; default: the file's own, if
    it names one); ``window`` ``(lo, hi)`` in data units is the display window written in the store's
    ``omero`` block, which napari and other OME-Zarr viewers take for contrast limits (default: the
    data's 0.5th and 99.5th percentiles). Returns a summary dict (shape, dtype, levels, data_range,
    bytes_on_disk, seconds, ...).
    """
    display = (None if unit is None else str(unit), _window(window))
    callback, bar = _progress_callback(progress)
    try:
        if _is_array_like(input):
            if shape is not None or dtype is not None:
                raise ArgumentError("shape= and dtype= describe raw files; an array brings its own")
            if grid is not None:
                raise ArgumentError("grid= chooses a grid of an OpenVDB (.vdb) file, not of an array")
            array_shape = tuple(int(v) for v in input.shape)
            if len(array_shape) != 3:
                raise ArgumentError(f"expected a 3-D array (z, y, x), got shape {array_shape}")
            if 0 in array_shape:
                raise ArgumentError(f"array shape {array_shape} has an empty axis")
            dt = _check_dtype(input.dtype)

            def read(z0: int, z1: int) -> np.ndarray:
                block = input[z0:z1]
                if hasattr(block, "compute"):  # dask
                    block = block.compute()
                return np.ascontiguousarray(np.asarray(block), dtype=dt)

            return _gigavox.convert_array(
                read, array_shape, _DTYPES[dt], os.fspath(output),
                None if spacing is None else _spacing(spacing), int(n), int(brick), int(compression), int(shard),
                None if threads is None else int(threads), bool(force), callback, *display)
        return _gigavox.convert(
            os.fspath(input), os.fspath(output),
            None if shape is None else tuple(int(v) for v in shape), dtype, str(endian),
            None if spacing is None else _spacing(spacing), int(n), int(brick), int(compression), int(shard),
            None if threads is None else int(threads), bool(force), callback,
            None if grid is None else str(grid), *display)
    finally:
        if bar is not None:
            bar.close()


def _cli(command: Optional[str]) -> str:
    """The ``gigavox`` command line program: ``command``, else $GIGAVOX_BIN, else ``gigavox`` on PATH."""
    found = command or os.environ.get("GIGAVOX_BIN") or shutil.which("gigavox")
    if not found or not os.path.isfile(found):
        raise FileError("gigavox.view needs the gigavox command line program: install it with "
                        "`cargo install --path crates/gigavox-cli`, put it on PATH or set GIGAVOX_BIN"
                        + (f" (not found: {found})" if found else ""))
    return found


def _as_volume(source: Any, who: str) -> "Volume":
    """``source`` (a Volume, a numpy or lazy array) as a Volume; ``who`` names the caller in errors."""
    if isinstance(source, Volume):
        return source
    if isinstance(source, np.ndarray):
        return Volume.from_numpy(source)
    if _is_array_like(source):
        return Volume.from_array(source)
    raise ArgumentError(f"{who} needs a Volume, an array, a store path or URL, or a scene name; "
                        f"got {type(source).__name__}")


def _kept_source(volume: "Volume") -> Tuple[str, Any]:
    """Where a volume's voxels come from, for a process of its own to open: ``("store", path)``,
    ``("scene", (name, levels, n, brick, seed))``, ``("numpy", array)`` or ``("lazy", finest_level)``."""
    kept = volume._source
    if isinstance(kept, str):
        return "store", kept
    if isinstance(kept, tuple) and kept and kept[0] == "scene":
        return "scene", kept[1:]
    if isinstance(kept, tuple) and kept and kept[0] == "numpy":
        array = kept[1]()
        if array is None:
            raise ArgumentError("this volume's numpy array no longer exists; pass the array itself")
        return "numpy", array
    return "lazy", (kept if isinstance(kept, list) else [kept])[0]


def _temporary_store(array: Any, volume: "Volume", folder: str) -> str:
    """``array`` as a store in ``folder`` with ``volume``'s spacing and tree (slab by slab)."""
    store = os.path.join(folder, "volume.zarr")
    convert(array, store, spacing=volume.spacing, n=volume.tree["n"], brick=volume.tree["brick"], progress=False)
    return store


def _source_args(source: Any, folder: str) -> Tuple[List[str], Tuple[float, float, float]]:
    """The ``gigavox view`` arguments that open ``source``, and the world offset of its box (origin)."""
    if isinstance(source, (str, os.PathLike)):
        return [os.fspath(source)], (0.0, 0.0, 0.0)
    volume = _as_volume(source, "view")
    offset = volume._offset()
    kind, kept = _kept_source(volume)
    if kind == "store":
        return [kept], offset
    if kind == "scene":
        name, levels, n, brick, seed = kept
        args = [name, "--seed", str(seed)]
        for flag, value in (("--levels", levels), ("--n", n), ("--brick", brick)):
            if value is not None:
                args += [flag, str(value)]
        return args, offset
    if kind == "numpy":
        # A raw file: written at disk speed, where a store would build its pyramid first.
        array = np.ascontiguousarray(kept, dtype=_check_dtype(kept.dtype))
        path = os.path.join(folder, "volume.raw")
        array.tofile(path)
        zs, ys, xs = array.shape
        z, y, x = volume.spacing
        return [path, "--dims", f"{xs},{ys},{zs}", "--dtype", _DTYPES[array.dtype], "--spacing", f"{x!r},{y!r},{z!r}",
                "--n", str(volume.tree["n"]), "--brick", str(volume.tree["brick"])], offset
    return [_temporary_store(kept, volume, folder)], offset


def view(source: Any, *, camera: Optional[Camera] = None, tf: Any = None,
         window: Optional[Tuple[float, float]] = None, backend: str = "auto",
         brick_pool: Union[int, str, None] = None, node_pool: Union[int, str, None] = None,
         args: Sequence[str] = (), command: Optional[str] = None) -> Camera:
    """Opens the interactive viewer (``gigavox view``, in a process of its own) on ``source`` and waits
    until its window closes; returns the camera the user ended with, ready for :meth:`Renderer.render`.

    ``source``: a :class:`Volume`, a numpy or lazy array (z, y, x), a store path or URL, or a scene name.
    ``camera``, ``tf`` (preset, file, points or :class:`TransferFunction`), ``window``, ``backend`` and
    the pool sizes start the viewer as they would start :meth:`Renderer.render`; ``args`` are further
    ``gigavox view`` options (``gigavox view --help``). ``command`` is the ``gigavox`` program (default:
    $GIGAVOX_BIN, then ``gigavox`` on PATH). The viewer's ``C`` key prints the current view as a
    ``gigavox render`` command line.
    """
    program = _cli(command)
    with tempfile.TemporaryDirectory(prefix="gigavox-view-") as folder:
        argv, offset = _source_args(source, folder)
        argv = [program, "view", *argv, "--backend", str(backend)]
        if camera is not None:
            if not isinstance(camera, Camera):
                raise ArgumentError(f"camera must be a gigavox.Camera, got {type(camera).__name__}")
            eye = [camera.eye[i] - offset[i] for i in range(3)]
            target = [camera.target[i] - offset[i] for i in range(3)]
            argv += ["--eye", ",".join(map(repr, eye)), "--target", ",".join(map(repr, target)),
                     "--up", ",".join(map(repr, camera.up)), "--fov", repr(camera.fov)]
            if camera.ortho is not None:
                argv += ["--ortho", repr(camera.ortho)]
        if isinstance(tf, TransferFunction):
            tf = tf._spec
        if isinstance(tf, (list, tuple)):
            import json

            path = os.path.join(folder, "tf.json")
            with builtins.open(path, "w") as f:
                json.dump({"points": TransferFunction.from_points(tf)._spec}, f)
            tf = path
        if tf is not None:
            argv += ["--tf", os.fspath(tf)]
        window = _window(window)
        if window is not None:
            argv += ["--window", f"{window[0]!r},{window[1]!r}"]
        if brick_pool is not None:
            argv += ["--brick-pool", str(_bytes(brick_pool, "brick_pool"))]
        if node_pool is not None:
            argv += ["--node-pool", str(_bytes(node_pool, "node_pool"))]
        out = os.path.join(folder, "view.json")
        argv += [*map(str, args), "--camera-out", out]
        done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if done.returncode != 0:
            lines = [line for line in done.stderr.splitlines() if line.strip()]
            message = lines[-1] if lines else f"exit code {done.returncode}"
            kind = ArgumentError if done.returncode == 2 else Error
            raise kind(f"gigavox view: {message}")
        import json

        try:
            with builtins.open(out) as f:
                final = json.load(f)
        except (OSError, ValueError) as e:
            raise Error(f"gigavox view closed without reporting its camera ({e})") from None
    cam = final["camera"]
    projection = cam["projection"]
    fov = projection.get("Perspective", {}).get("fov_y_degrees", 30.0)
    ortho = projection.get("Orthographic", {}).get("width")
    return Camera([cam["eye"][i] + offset[i] for i in range(3)], [cam["target"][i] + offset[i] for i in range(3)],
                  cam["up"], fov, ortho=ortho)


class WebViewer:
    """The web viewer (the browser build of ``gigavox view``) on a volume, for a notebook cell: displays
    itself as an interactive frame (``_repr_html_``) whose page streams the volume from a ``gigavox serve``
    process this object runs on 127.0.0.1 (a free port) until :meth:`close` (or the end of the
    interpreter). Fly with the mouse as in the native viewer.

    ``source``: a :class:`Volume`, a numpy or lazy array (converted once to a store in a temporary
    folder), a store folder, a store's http(s):// URL (its server must allow cross-origin reads, as
    ``gigavox serve`` does), or a built-in scene name. ``camera``, ``tf`` (a preset name), ``window`` and
    ``size`` (the frame in pixels) and ``spp`` (sub-pixel rays of the converged view) start the view, as
    the page's URL parameters. The page needs a browser
    with WebGPU and the viewer built by ``web/build.sh`` (found beside the ``gigavox`` program, or given as
    ``web``). ``command`` is the ``gigavox`` program, as for :func:`view`.
    """

    def __init__(self, source: Any, *, camera: Optional[Camera] = None, tf: Any = None,
                 window: Optional[Tuple[float, float]] = None, size: Tuple[int, int] = (640, 480),
                 spp: Optional[int] = None, web: Union[str, "os.PathLike[str]", None] = None,
                 command: Optional[str] = None) -> None:
        from urllib.parse import quote, urlencode

        self._server: Optional[subprocess.Popen] = None
        self._folder: Optional[tempfile.TemporaryDirectory] = None
        program = _cli(command)
        try:
            w, h = (int(v) for v in size)
        except (TypeError, ValueError):
            raise ArgumentError(f"size must be (width, height), got {size!r}") from None
        if not (1 <= w <= 4096 and 1 <= h <= 4096):
            raise ArgumentError(f"size must be between (1, 1) and (4096, 4096), got ({w}, {h})")
        self.size = (w, h)
        stores: List[str] = []
        page_source, offset = self._source(source, stores)
        params = {"source": page_source, "size": f"{w}x{h}"}
        if camera is not None:
            if not isinstance(camera, Camera):
                raise ArgumentError(f"camera must be a gigavox.Camera, got {type(camera).__name__}")
            params["eye"] = ",".join(repr(camera.eye[i] - offset[i]) for i in range(3))
            params["target"] = ",".join(repr(camera.target[i] - offset[i]) for i in range(3))
            params["up"] = ",".join(map(repr, camera.up))
            if camera.ortho is not None:
                params["ortho"] = repr(camera.ortho)
            else:
                params["fov"] = repr(camera.fov)
        if isinstance(tf, TransferFunction):
            tf = tf._spec
        if tf is not None:
            if not (isinstance(tf, str) and tf in PRESETS):
                raise ArgumentError(f"the web viewer takes a transfer function preset ({', '.join(PRESETS)}), "
                                    f"got {tf!r}")
            params["tf"] = tf
        window = _window(window)
        if window is not None:
            params["window"] = f"{window[0]!r},{window[1]!r}"
        if spp is not None:
            params["spp"] = str(int(spp))
        argv = [program, "serve", *stores, "--port", "0"]
        if web is not None:
            argv += ["--web", os.fspath(web)]
        self._server = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines = []
        assert self._server.stdout is not None
        for _ in range(len(stores) + 1):
            line = self._server.stdout.readline()
            if not line:
                break
            lines.append(line.strip())
        root = next((line for line in lines if line.endswith("/") and line.count("/") == 3), None)
        if root is None:
            error = self._server.stderr.read() if self._server.poll() is not None and self._server.stderr else ""
            self.close()
            message = [line for line in error.splitlines() if line.strip()]
            raise FileError("gigavox serve did not start the web viewer"
                            + (f": {message[-1]}" if message else
                               " (build it with web/build.sh, or pass web=FOLDER)"))
        # stderr is not read from here on: let the server write it nowhere rather than fill a pipe.
        threading.Thread(target=self._drain, daemon=True).start()
        self.url = root + "?" + urlencode(params, quote_via=quote, safe="/,:")
        weakref.finalize(self, WebViewer._stop, self._server, self._folder)

    def _source(self, source: Any, stores: List[str]) -> Tuple[str, Tuple[float, float, float]]:
        if isinstance(source, (str, os.PathLike)):
            text = os.fspath(source)
            if text.startswith(("http://", "https://")) or text in SCENES:
                return text, (0.0, 0.0, 0.0)
            stores.append(text)
            return "/" + os.path.basename(os.path.abspath(text)), (0.0, 0.0, 0.0)
        volume = _as_volume(source, "WebViewer")
        offset = volume._offset()
        kind, kept = _kept_source(volume)
        if kind == "store":
            return self._source(kept, stores)[0], offset
        if kind == "scene":
            return kept[0], offset
        self._folder = tempfile.TemporaryDirectory(prefix="gigavox-web-")
        stores.append(_temporary_store(kept, volume, self._folder.name))
        return "/volume.zarr", offset

    def _drain(self) -> None:
        server = self._server
        if server is not None and server.stderr is not None:
            for _ in server.stderr:
                pass

    @staticmethod
    def _stop(server: Optional[subprocess.Popen], folder: Optional[tempfile.TemporaryDirectory]) -> None:
        if server is not None and server.poll() is None:
            server.terminate()
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                server.kill()
        if folder is not None:
            folder.cleanup()

    def close(self) -> None:
        """Stops the server (the frame in the notebook goes blank) and removes any temporary store."""
        WebViewer._stop(self._server, self._folder)
        self._server, self._folder = None, None

    def __enter__(self) -> "WebViewer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _repr_html_(self) -> str:
        import html

        w, h = self.size
        return (f'<iframe src="{html.escape(self.url, quote=True)}" width="{w + 20}" height="{h + 60}" '
                f'style="border:0" allow="fullscreen" title="gigavox"></iframe>')

    def __repr__(self) -> str:
        return f"<gigavox.WebViewer {self.url}>"
