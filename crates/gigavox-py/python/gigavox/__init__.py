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

import math
import os
import sys
from typing import Any, Callable, Optional, Sequence, Tuple, Union

import numpy as np

from . import _gigavox
from ._gigavox import ArgumentError, Error, FileError

__all__ = [
    "Error",
    "ArgumentError",
    "FileError",
    "Volume",
    "Renderer",
    "Camera",
    "TransferFunction",
    "Image",
    "open",
    "scene",
    "convert",
    "PRESETS",
    "SCENES",
]

#: Transfer function presets (their extinctions scale with the volume's size).
PRESETS: Tuple[str, ...] = tuple(_gigavox.PRESETS)
#: Built-in procedural scenes.
SCENES: Tuple[str, ...] = tuple(_gigavox.SCENES)

_DTYPES = {np.dtype(np.uint8): "u8", np.dtype(np.uint16): "u16", np.dtype(np.int16): "i16", np.dtype(np.float32): "f32"}
_DEFAULT_BRICK = 32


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
        t = value.strip()
        units = {"": 1, "b": 1, "k": 1 << 10, "kb": 1 << 10, "kib": 1 << 10, "m": 1 << 20, "mb": 1 << 20,
                 "mib": 1 << 20, "g": 1 << 30, "gb": 1 << 30, "gib": 1 << 30}
        i = len(t)
        while i > 0 and not (t[i - 1].isdigit() or t[i - 1] == "."):
            i -= 1
        try:
            number = float(t[:i])
            scale = units[t[i:].strip().lower()]
        except (ValueError, KeyError):
            raise ArgumentError(f"{what}: expected a size such as '256MiB', got {value!r}") from None
        return int(number * scale)
    raise ArgumentError(f"{what} must be a byte count or a size such as '256MiB', got {value!r}")


class Volume:
    """A volume ready to render. Build one with :meth:`from_numpy`, :meth:`from_array`,
    :func:`gigavox.open` or :func:`gigavox.scene`."""

    __slots__ = ("_inner", "_source")

    def __init__(self, inner: "_gigavox.Volume", source: Any = None) -> None:
        self._inner = inner
        self._source = source  # keeps a lazy array-like alive

    @classmethod
    def from_numpy(cls, array: np.ndarray, spacing: Sequence[float] = (1.0, 1.0, 1.0), *, n: int = 2,
                   brick: int = _DEFAULT_BRICK, name: str = "numpy array") -> "Volume":
        """A dense in-memory volume from a 3-D array (z, y, x) of uint8, uint16, int16 or float32.

        A read-only C-contiguous array (``np.load(path, mmap_mode="r")``, or after
        ``a.setflags(write=False)``) is read in place, never copied: only the coarser levels of the
        pyramid (1/7 of its size for ``n=2``) are made. A writable array is copied once (a renderer must
        not see voxels change under it); a non-contiguous one is made contiguous first. The image equals
        ``gigavox render`` of the same bytes as a raw file, bit for bit.
        ``spacing`` is the voxel size per array axis (z, y, x) in world units; ``n`` the tree's branching
        factor, ``brick`` the brick edge M.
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
        return cls(_gigavox.from_numpy(array, _spacing(spacing), int(n), int(brick), str(name)))

    @classmethod
    def from_array(cls, array: Any, spacing: Sequence[float] = (1.0, 1.0, 1.0), *, n: int = 2,
                   brick: int = _DEFAULT_BRICK, value_range: Optional[Tuple[float, float]] = None,
                   name: Optional[str] = None) -> "Volume":
        """A lazy volume over any array-like with ``shape``, ``dtype`` and slicing (zarr-python arrays,
        dask arrays, h5py datasets, numpy memmaps): bricks are read on demand, each through one slice
        ``array[z0:z1, y0:y1, x0:x1]`` of the brick's box (with its 1-voxel border), as the rays ask.

        ``array`` may also be a sequence of levels, finest first, each reduced by ``n`` per axis (an
        OME-Zarr multiscale's arrays): coarse bricks then read the coarse levels. Levels coarser than the
        coarsest given one are box-filtered from it brick by brick — with a single array the root brick
        reads the whole array once, slab by slab (never all in memory).

        Integer data is normalised over its type's range; float32 needs ``value_range=(lo, hi)`` or it
        is computed by scanning the coarsest given level slab by slab.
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
        inner = _gigavox.from_array(read, shapes, _DTYPES[dtype],
                                    _spacing(spacing), int(n), int(brick),
                                    None if value_range is None else (float(value_range[0]), float(value_range[1])),
                                    str(name))
        return cls(inner, levels)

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
    def name(self) -> str:
        return self._inner.name

    @property
    def value_range(self) -> Tuple[float, float]:
        """The data values normalised 0 and 1 stand for."""
        return self._inner.value_range

    @property
    def default_window(self) -> Tuple[float, float]:
        return self._inner.default_window

    @property
    def default_tf(self) -> str:
        return self._inner.default_tf

    @property
    def tree(self) -> dict:
        """``{"n": N, "brick": M, "levels": D}``."""
        return self._inner.tree

    def __repr__(self) -> str:
        return self._inner.__repr__()


def open(location: Union[str, "os.PathLike[str]"]) -> Volume:  # noqa: A001 - the package's verb
    """An OME-Zarr store made by ``gigavox convert`` (or another writer): a folder or an http(s):// URL.
    Bricks stream from it as the rays ask."""
    return Volume(_gigavox.open_store(os.fspath(location)))


def scene(name: str, *, levels: Optional[int] = None, n: Optional[int] = None, brick: Optional[int] = None,
          seed: int = 1) -> Volume:
    """A built-in procedural scene (``sponge``, ``noise``, ``sphere``, ``torus``) with ``gigavox render``'s
    defaults; ``levels`` is the tree depth (virtual resolution M·N^(levels−1))."""
    return Volume(_gigavox.scene(str(name), levels, n, brick, int(seed)))


class Camera:
    """A pinhole (or orthographic, with ``ortho`` = frame width in world units) camera; right-handed,
    ``fov`` vertical in degrees; positions in world (x, y, z)."""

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
        """A camera ``distance`` from ``target``, turned ``azimuth`` degrees about the y axis (0 looks
        along −z) and raised ``elevation`` degrees."""
        t = _triple(target, "target")
        d = float(distance)
        if not (d > 0 and math.isfinite(d)):
            raise ArgumentError(f"distance must be positive and finite, got {distance!r}")
        az, el = math.radians(float(azimuth)), math.radians(float(elevation))
        offset = (d * math.cos(el) * math.sin(az), d * math.sin(el), d * math.cos(el) * math.cos(az))
        return cls(tuple(t[i] + offset[i] for i in range(3)), t, up, fov)

    @classmethod
    def framing(cls, volume: Volume, direction: Sequence[float] = (0.55, 0.45, 0.7), fov: float = 30.0) -> "Camera":
        """A camera looking at the volume's centre from ``direction`` that frames all of it."""
        ext = volume.extent
        centre = tuple(e * 0.5 for e in ext)
        radius = math.sqrt(sum(e * e for e in ext)) * 0.5
        dx = _triple(direction, "direction")
        norm = math.sqrt(sum(v * v for v in dx))
        if norm == 0:
            raise ArgumentError("direction must not be zero")
        dist = radius / math.sin(math.radians(fov) * 0.5) * 1.02
        return cls(tuple(centre[i] + dx[i] / norm * dist for i in range(3)), centre, (0.0, 1.0, 0.0), fov)

    def _tuple(self):
        return (self.eye, self.target, self.up, self.fov, self.ortho)

    def __repr__(self) -> str:
        extra = f", ortho={self.ortho}" if self.ortho is not None else ""
        return f"Camera(eye={self.eye}, target={self.target}, up={self.up}, fov={self.fov}{extra})"


class TransferFunction:
    """Control points ``[value, r, g, b, extinction]`` (value in [0, 1] over the window; extinction per
    world unit), linearly interpolated; or a named preset (see :data:`PRESETS`) whose extinctions scale
    with the volume's size."""

    __slots__ = ("_spec",)

    def __init__(self, spec: Union[str, list]) -> None:
        self._spec = spec

    @classmethod
    def from_points(cls, points: Sequence[Sequence[float]]) -> "TransferFunction":
        pts = []
        for p in points:
            try:
                q = [float(v) for v in p]
            except (TypeError, ValueError):
                raise ArgumentError(f"a transfer function point is [value, r, g, b, extinction], got {p!r}") from None
            if len(q) != 5:
                raise ArgumentError(f"a transfer function point is [value, r, g, b, extinction], got {p!r}")
            pts.append(q)
        return cls(pts)

    @classmethod
    def preset(cls, name: str) -> "TransferFunction":
        if name not in PRESETS:
            raise ArgumentError(f"unknown transfer function preset {name!r} (presets: {', '.join(PRESETS)})")
        return cls(name)

    @classmethod
    def from_file(cls, path: Union[str, "os.PathLike[str]"]) -> "TransferFunction":
        """A JSON file ``{"points": [[value, r, g, b, extinction], ...]}`` (read at render time)."""
        return cls(os.fspath(path))

    def __repr__(self) -> str:
        return f"TransferFunction({self._spec!r})"


class Image(np.ndarray):
    """A rendered image: a numpy array (h, w, 4) — uint8 straight alpha, or float32 premultiplied —
    that notebooks display (``_repr_png_``)."""

    def _repr_png_(self) -> bytes:
        a = np.asarray(self)
        if a.dtype != np.uint8:
            alpha = np.clip(a[..., 3:4], 0.0, 1.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                rgb = np.where(alpha > 0, np.clip(a[..., :3] / alpha, 0.0, 1.0), 0.0)
            a = (np.concatenate([rgb, alpha], axis=-1) * 255.0 + 0.5).astype(np.uint8)
        return _gigavox.encode_png(np.ascontiguousarray(a))


def _as_image(a: np.ndarray) -> Image:
    return a.view(Image)


class Renderer:
    """Renders one volume. Its pools (``node_pool``, ``brick_pool``: bytes or sizes such as '256MiB')
    persist between calls, so repeated :meth:`frame` calls stream like an interactive viewer.

    ``backend``: ``"auto"`` (a hardware GPU if there is one, else the CPU), ``"gpu"`` (any adapter,
    software ones included) or ``"cpu"``.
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
        """Statistics of the last render or frame: the keys of ``gigavox render --stats``."""
        import json

        text = self._inner.stats_json
        return None if text is None else json.loads(text)

    def reset(self) -> None:
        """Empties the pools; the next render starts from the root."""
        self._inner.reset()

    def _call(self, interactive: bool, camera: Optional[Camera], size: Tuple[int, int], tf: Any, window: Any,
              shading: str, spp: int, lod_bias: float, step: float, termination: float, background: Any,
              depth_opacity: float, max_passes: int, dtype: Any, depth: bool):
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
        if window is not None:
            try:
                lo, hi = (float(v) for v in window)
            except (TypeError, ValueError):
                raise ArgumentError(f"window must be (lo, hi), got {window!r}") from None
            window = (lo, hi)
        if background is not None:
            background = list(_triple(background[:3], "background")) + [float(background[3])] \
                if len(background) == 4 else None
            if background is None:
                raise ArgumentError("background must be (r, g, b, a)")
        dt = np.dtype(dtype)
        if dt not in (np.dtype(np.uint8), np.dtype(np.float32)):
            raise ArgumentError(f"dtype must be uint8 or float32, got {dt}")
        out = self._inner.render(None if camera is None else camera._tuple(), (w, h), tf, window, str(shading),
                                 int(spp), float(lod_bias), float(step), float(termination), background,
                                 float(depth_opacity), int(max_passes), dt == np.float32, bool(depth),
                                 interactive)
        if depth:
            return _as_image(out[0]), out[1]
        return _as_image(out)

    def render(self, camera: Optional[Camera] = None, size: Tuple[int, int] = (512, 512), *, tf: Any = None,
               window: Optional[Tuple[float, float]] = None, shading: str = "phong", spp: int = 4,
               lod_bias: float = 1.0, step: float = 0.5, termination: float = 0.99,
               background: Optional[Sequence[float]] = None, depth_opacity: float = 0.5, max_passes: int = 100_000,
               dtype: Any = np.uint8, depth: bool = False):
        """A still image converged to full detail: repeated passes until no ray asks for more, then
        ``spp`` jittered sub-pixel rays per pixel averaged (as ``gigavox render``).

        Returns an :class:`Image` (h, w, 4): uint8 straight alpha, or float32 premultiplied with
        ``dtype=numpy.float32``; with ``depth=True`` a tuple ``(image, depth)`` where depth (h, w)
        float32 is the world distance at which each ray reached ``depth_opacity`` (inf: never).
        ``camera`` defaults to one framing the whole volume; ``tf`` to the volume's preset; ``window``
        (data units, mapped onto the transfer function's [0, 1]) to the data's range.
        """
        return self._call(False, camera, size, tf, window, shading, spp, lod_bias, step, termination, background,
                          depth_opacity, max_passes, dtype, depth)

    def frame(self, camera: Optional[Camera] = None, size: Tuple[int, int] = (512, 512), *, tf: Any = None,
              window: Optional[Tuple[float, float]] = None, shading: str = "phong", lod_bias: float = 1.0,
              step: float = 0.5, termination: float = 0.99, background: Optional[Sequence[float]] = None,
              depth_opacity: float = 0.5, dtype: Any = np.uint8, depth: bool = False):
        """One interactive pass with what is resident, then the bricks its rays asked for are produced:
        call it again (e.g. per displayed frame) and the image sharpens. ``stats["convergence"]`` is
        ``"converged"`` once nothing is missing."""
        return self._call(True, camera, size, tf, window, shading, 1, lod_bias, step, termination, background,
                          depth_opacity, 1, dtype, depth)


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


def convert(input: Union[str, "os.PathLike[str]"], output: Union[str, "os.PathLike[str]"], *,
            shape: Optional[Tuple[int, int, int]] = None, dtype: Optional[str] = None, endian: str = "little",
            spacing: Optional[Sequence[float]] = None, n: int = 2, brick: int = _DEFAULT_BRICK,
            compression: int = 3, shard: int = 4, threads: Optional[int] = None, force: bool = False,
            progress: Union[bool, Callable[[int, int], None]] = True) -> dict:
    """Converts a volume file or folder (raw with ``shape``/``dtype``, .nrrd, .nii, .npy, .tif, DICOM or
    TIFF folders, OME-Zarr) into a gigavox OME-Zarr store, as ``gigavox convert`` does.

    ``shape`` and ``spacing`` are in array order (z, y, x). ``progress``: True for a progress bar (tqdm
    when installed, else a text bar on stderr), False for none, or a callable ``(done, total)`` in
    slices. Returns a summary dict (shape, dtype, levels, data_range, bytes_on_disk, seconds, ...).
    """
    callback, bar = _progress_callback(progress)
    try:
        return _gigavox.convert(
            os.fspath(input), os.fspath(output),
            None if shape is None else tuple(int(v) for v in shape), dtype, str(endian),
            None if spacing is None else _spacing(spacing), int(n), int(brick), int(compression), int(shard),
            None if threads is None else int(threads), bool(force), callback)
    finally:
        if bar is not None:
            bar.close()
