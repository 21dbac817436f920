"""The napari reader: what gigavox opens, as one multiscale image layer.

Sources are small JSON-able dicts (``{"kind": "store", "location": ...}``; kinds ``store``, ``vdb``,
``raw``, ``scene``), kept in the layer's ``metadata["gigavox"]`` so that the render widget reopens the
very volume the layer shows (:func:`open_source`, which keeps the last few volumes open).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections import OrderedDict
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

import gigavox
from gigavox import ArgumentError, FileError

Source = Dict[str, Any]
LayerData = Tuple[Any, Dict[str, Any], str]

#: Raw sidecars' ``dtype`` names.
RAW_DTYPES = {"uint8": "u1", "u8": "u1", "uint16": "u2", "u16": "u2", "int16": "i2", "i16": "i2",
              "float32": "f4", "f32": "f4"}
_URL = re.compile(r"^https?://", re.IGNORECASE)


def napari_get_reader(path: Union[str, Sequence[str]]) -> Optional[Callable[[Any], List[LayerData]]]:
    """npe2's reader hook: a function reading ``path`` (or every path of a list), or None when some
    path is not something gigavox opens."""
    paths = [path] if isinstance(path, (str, os.PathLike)) else list(path)
    sources = [source_of(os.fspath(p)) for p in paths]
    if not sources or any(s is None for s in sources):
        return None
    return lambda _path: [layer_data(s) for s in sources]  # type: ignore[arg-type]


def source_of(path: str) -> Optional[Source]:
    """The gigavox source ``path`` names, or None: an OME-Zarr store (a folder holding ``zarr.json``, or
    an http(s) URL ending in ``.zarr``), an OpenVDB file, or a raw volume with a JSON sidecar (the raw
    file, ``X.raw`` or ``X.raw.zst`` beside ``X.json``, or the sidecar itself)."""
    if _URL.match(path):
        return {"kind": "store", "location": path} if path.rstrip("/").lower().endswith(".zarr") else None
    if os.path.isdir(path):
        if os.path.isfile(os.path.join(path, "zarr.json")):
            return {"kind": "store", "location": os.path.abspath(path)}
        return None
    if not os.path.isfile(path):
        return None
    lower = path.lower()
    if lower.endswith(".vdb"):
        return {"kind": "vdb", "location": os.path.abspath(path)}
    sidecar = _sidecar_of(path)
    return None if sidecar is None else {"kind": "raw", "location": os.path.abspath(sidecar)}


def _read_json(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _is_sidecar(meta: Any) -> bool:
    return isinstance(meta, dict) and "dims_xyz" in meta and "dtype" in meta


def _sidecar_of(path: str) -> Optional[str]:
    """The JSON sidecar describing the raw volume at ``path`` (or ``path`` itself when it is one)."""
    lower = path.lower()
    if lower.endswith(".json"):
        return path if _is_sidecar(_read_json(path)) else None
    for ending in (".raw", ".raw.zst"):
        if lower.endswith(ending):
            beside = path[: -len(ending)] + ".json"
            if _is_sidecar(_read_json(beside)):
                return beside
            # Or a sidecar of another name that names this file (``"file": ...``, as the CT bunny's).
            folder, name = os.path.split(os.path.abspath(path))
            for entry in sorted(os.listdir(folder)):
                if entry.lower().endswith(".json"):
                    candidate = os.path.join(folder, entry)
                    meta = _read_json(candidate)
                    if _is_sidecar(meta) and meta.get("file") == name:
                        return candidate
    return None


class RawVolume:
    """A raw volume's sidecar, checked: ``shape`` and ``spacing`` in array order (z, y, x)."""

    def __init__(self, sidecar: str) -> None:
        meta = _read_json(sidecar)
        if not _is_sidecar(meta):
            raise FileError(f"{sidecar}: not a raw volume's sidecar (needs dims_xyz and dtype)")
        self.sidecar = sidecar
        self.name = str(meta.get("name") or os.path.splitext(os.path.basename(sidecar))[0])
        try:
            dims = [int(d) for d in meta["dims_xyz"]]
        except (TypeError, ValueError):
            dims = []
        if len(dims) != 3 or min(dims) < 1:
            raise FileError(f"{sidecar}: dims_xyz must be three positive integers, got {meta['dims_xyz']!r}")
        self.shape = (dims[2], dims[1], dims[0])
        code = RAW_DTYPES.get(str(meta["dtype"]).lower())
        if code is None:
            raise FileError(f"{sidecar}: dtype {meta['dtype']!r} is not one of {', '.join(RAW_DTYPES)}")
        endian = str(meta.get("endianness", meta.get("endian", "little"))).lower()
        if endian not in ("little", "big"):
            raise FileError(f"{sidecar}: endianness must be little or big, got {endian!r}")
        self.dtype = np.dtype(code).newbyteorder("<" if endian == "little" else ">")
        spacing_key = "spacing_mm_xyz" if "spacing_mm_xyz" in meta else "spacing_xyz"
        try:
            spacing = [float(s) for s in meta.get(spacing_key, (1.0, 1.0, 1.0))]
        except (TypeError, ValueError):
            spacing = []
        if len(spacing) != 3 or not all(s > 0 and math.isfinite(s) for s in spacing):
            raise FileError(f"{sidecar}: {spacing_key} must be three positive numbers")
        self.spacing = (spacing[2], spacing[1], spacing[0])
        self.unit = "millimeter" if spacing_key == "spacing_mm_xyz" else meta.get("unit")
        self.path = self._data_path(meta)

    def _data_path(self, meta: Dict[str, Any]) -> str:
        folder = os.path.dirname(os.path.abspath(self.sidecar))
        if "file" in meta:
            path = os.path.join(folder, str(meta["file"]))
            if not os.path.isfile(path):
                raise FileError(f"{self.sidecar}: its data file {meta['file']!r} does not exist")
            return path
        stem = os.path.splitext(os.path.abspath(self.sidecar))[0]
        for ending in (".raw", ".raw.zst"):
            if os.path.isfile(stem + ending):
                return stem + ending
        raise FileError(f"{self.sidecar}: no data file beside it ({stem}.raw or {stem}.raw.zst; or name it "
                        "with \"file\")")

    def array(self) -> np.ndarray:
        """The voxels, read-only (z, y, x): memory-mapped when uncompressed, decompressed once for ``.zst``."""
        count = math.prod(self.shape)
        expected = count * self.dtype.itemsize
        if self.path.lower().endswith(".zst"):
            try:
                import zstandard
            except ImportError:
                raise FileError(f"{self.path}: reading .zst needs the zstandard package "
                                "(pip install zstandard), or decompress it with `zstd -d`") from None
            array = np.empty(count, self.dtype)
            buffer = memoryview(array.view(np.uint8))
            filled = 0
            with open(self.path, "rb") as f, zstandard.ZstdDecompressor().stream_reader(f) as reader:
                while filled < expected:
                    got = reader.readinto(buffer[filled:])
                    if got == 0:
                        break
                    filled += got
                extra = reader.read(1)
            if filled != expected or extra:
                raise FileError(f"{self.path}: decompresses to {'more than ' if extra else ''}{filled} bytes, "
                                f"but dims_xyz and dtype in {self.sidecar} make {expected}")
            array = array.reshape(self.shape)
        else:
            size = os.path.getsize(self.path)
            if size != expected:
                raise FileError(f"{self.path}: {size} bytes, but dims_xyz and dtype in {self.sidecar} make "
                                f"{expected}")
            array = np.memmap(self.path, self.dtype, "r", shape=self.shape)
        if not self.dtype.isnative:
            array = array.astype(self.dtype.newbyteorder("="))
        array.setflags(write=False)  # gigavox reads a read-only array in place
        return array

    def volume(self) -> gigavox.Volume:
        return gigavox.Volume.from_numpy(self.array(), self.spacing, name=self.name)


_OPEN: "OrderedDict[str, gigavox.Volume]" = OrderedDict()
_KEEP_OPEN = 4


def open_source(source: Source) -> gigavox.Volume:
    """The gigavox volume of a source (``metadata["gigavox"]`` of a layer this plugin made); the last
    few stay open, so the render widget finds the reader's volume rather than reading it again."""
    key = json.dumps(source, sort_keys=True)
    volume = _OPEN.get(key)
    if volume is None:
        kind = source.get("kind")
        if kind in ("store", "vdb"):
            volume = gigavox.open(source["location"])
        elif kind == "raw":
            volume = RawVolume(source["location"]).volume()
        elif kind == "scene":
            volume = gigavox.scene(source["name"])
        else:
            raise ArgumentError(f"not a gigavox source: {source!r}")
        _OPEN[key] = volume
        while len(_OPEN) > _KEEP_OPEN:
            _OPEN.popitem(last=False)
    _OPEN.move_to_end(key)
    return volume


def _name(source: Source, volume: gigavox.Volume) -> str:
    if source["kind"] == "scene":
        return str(source["name"])
    location = str(source["location"]).rstrip("/")
    base = location.rsplit("/", 1)[-1]
    if source["kind"] == "raw":
        return os.path.splitext(base)[0]
    return base or volume.name


def layer_data(source: Source) -> LayerData:
    """The multiscale image layer of a source: ``Volume.levels``, finest first, placed by level 0's
    transform (napari derives the coarser ones from the shapes), the volume's contrast limits and unit."""
    volume = open_source(source)
    scale, translate = volume.level_transforms[0]
    unit = volume.unit
    if unit is None and source["kind"] == "raw":
        unit = RawVolume(source["location"]).unit
    kwargs: Dict[str, Any] = {
        "name": _name(source, volume),
        "multiscale": True,
        "scale": tuple(scale),
        "translate": tuple(translate),
        "contrast_limits": tuple(float(c) for c in volume.contrast_limits),
        "metadata": {"gigavox": dict(source)},
    }
    if unit is not None:
        kwargs["units"] = (unit,) * 3
    return (volume.levels, kwargs, "image")
