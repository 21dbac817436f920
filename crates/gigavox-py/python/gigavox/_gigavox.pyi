"""Type stubs of the native module ``gigavox._gigavox`` (Rust, PyO3). Users call the wrappers in
``gigavox`` (``__init__.py``), which normalise arguments and document them; this module takes them
already normalised, positionally."""

from typing import Any, Callable, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
PRESETS: List[str]
DEFAULT_PHASE: float
DEFAULT_AMBIENT: float
DEFAULT_SHADOW_CONE: float
SCENES: List[str]

class Error(Exception):
    """Base class of the errors gigavox raises."""

class ArgumentError(Error, ValueError):
    """A bad argument: wrong dtype, shape, camera, transfer function, pool size, ..."""

class FileError(Error, OSError):
    """A file, store or URL that cannot be read or written."""

class ConvergenceError(Error):
    """A still that stopped unfinished; ``image`` and ``stats`` hold what it made."""

    image: Any
    stats: Optional[dict]

class Volume:
    """A producer with its default look (transfer function, window, view direction)."""

    @property
    def shape(self) -> Tuple[int, int, int]:
        """Voxels per axis (z, y, x)."""
    @property
    def spacing(self) -> Tuple[float, float, float]:
        """Voxel size per axis (z, y, x), world units."""
    @property
    def extent(self) -> Tuple[float, float, float]:
        """World size (x, y, z)."""
    @property
    def name(self) -> str: ...
    @property
    def value_range(self) -> Tuple[float, float]:
        """Data values that normalised 0 and 1 stand for."""
    @property
    def default_window(self) -> Tuple[float, float]: ...
    @property
    def unit(self) -> Optional[str]: ...
    @property
    def contrast_limits(self) -> Tuple[float, float]: ...
    @property
    def level_shapes(self) -> List[Tuple[int, int, int]]:
        """Each level's shape (z, y, x), finest first."""
    def read_level(self, level: int, z: Tuple[int, int], y: Tuple[int, int],
                   x: Tuple[int, int]) -> "np.ndarray":
        """Level ``level``'s (0 finest) voxels in the box, float32 (z, y, x), data units."""
    @property
    def default_tf(self) -> str: ...
    @property
    def view_direction(self) -> Tuple[float, float, float]:
        """World direction from the centre towards the default camera."""
    @property
    def tree(self) -> dict:
        """``{"n": N, "brick": M, "levels": D}``."""

_CameraTuple = Tuple[Sequence[float], Sequence[float], Sequence[float], float, Optional[float]]

class Renderer:
    def __init__(self, volume: Volume, backend: str, node_pool: int, brick_pool: int) -> None:
        """``backend`` is "auto", "cpu" or "gpu"; pool sizes in bytes. Raises ArgumentError for pools too
        small for one tile/brick and for an unknown backend (or no GPU adapter with "gpu")."""
    @property
    def backend(self) -> str:
        """Description of the device the rays are cast on."""
    @property
    def volume(self) -> Volume: ...
    @property
    def stats_json(self) -> Optional[str]:
        """Statistics of the last render/frame as JSON, keys of ``gigavox render --stats``."""
    @property
    def reads(self) -> Optional[int]:
        """Calls of a lazy volume's read callback so far; None for other volumes."""
    def reset(self) -> None:
        """Drops the pools (waits for a render in progress on another thread)."""
    def render(
        self,
        camera: Optional[_CameraTuple],
        size: Tuple[int, int],
        tf: Union[None, str, Sequence[Sequence[float]]],
        window: Optional[Tuple[float, float]],
        shading: str,
        spp: int,
        lod_bias: float,
        step: float,
        termination: float,
        background: Optional[Sequence[float]],
        depth_opacity: float,
        light: Optional[Sequence[float]],
        ambient: float,
        phase: float,
        emission: float,
        shadow_cone: Optional[float],
        aperture: float,
        focus: Optional[float],
        max_passes: int,
        float: bool,
        depth: bool,
        interactive: bool,
    ) -> Union[npt.NDArray[Any], Tuple[npt.NDArray[Any], npt.NDArray[np.float32]]]:
        """A converged still (or one pass with ``interactive``): (h, w, 4) uint8 straight alpha, or
        float32 premultiplied with ``float``; with ``depth`` also (h, w) float32 distances. The GIL is
        released; calls from several threads take turns; Ctrl-C raises KeyboardInterrupt after the
        current pass. A still's convergence is in ``stats_json`` (the wrapper raises on it).
        ``shading`` is "none", "phong" or "scatter"; the light's arguments are scatter's: ``light`` three
        (direction) or six (direction, colour) floats or None (over the viewer's shoulder),
        ``shadow_cone`` degrees or None (no shadows)."""

def from_numpy(
    array: npt.NDArray[Any], spacing: Tuple[float, float, float], n: int, brick: int, name: str
) -> Volume:
    """Dense volume from a C-contiguous 3-D uint8/uint16/int16/float32 array (z, y, x)."""

def from_array(
    read: Callable[[int, int, int, int, int, int, int], npt.NDArray[Any]],
    levels: Sequence[Tuple[int, int, int]],
    blocks: Sequence[Tuple[int, int, int]],
    cache_bytes: int,
    dtype: str,
    spacing: Tuple[float, float, float],
    n: int,
    brick: int,
    value_range: Optional[Tuple[float, float]],
    name: str,
) -> Volume:
    """Lazy volume: ``read(level, z0, z1, y0, y1, x0, x1)`` returns that box of pyramid level ``level``
    (0 finest) as a C-contiguous array of ``dtype``; ``levels`` are the levels' shapes (z, y, x), read in
    aligned ``blocks`` (z, y, x) of which at most ``cache_bytes`` are kept."""

def open_store(location: str) -> Volume:
    """An OME-Zarr store (folder or http(s):// URL)."""

def open_vdb(path: str, grid: Optional[str], n: int, brick: int) -> Volume:
    """A grid of an OpenVDB file, read whole into a dense volume with tree (n, brick)."""

def scene(name: str, levels: Optional[int] = None, n: Optional[int] = None, brick: Optional[int] = None,
          seed: int = 1) -> Volume:
    """A built-in procedural scene with ``gigavox render``'s defaults."""

def convert(
    input: str,
    output: str,
    dims: Optional[Tuple[int, int, int]],
    dtype: Optional[str],
    endian: str,
    spacing: Optional[Tuple[float, float, float]],
    n: int,
    brick: int,
    compression: int,
    shard: int,
    threads: Optional[int],
    force: bool,
    progress: Optional[Callable[[int, int], None]],
    grid: Optional[str] = None,
    unit: Optional[str] = None,
    window: Optional[Tuple[float, float]] = None,
) -> dict:
    """``gigavox convert`` of a file or folder into a store; ``progress(done, total)`` is called on the
    calling thread as slices complete. Returns the summary."""

def convert_array(
    read: Callable[[int, int], npt.NDArray[Any]],
    shape: Tuple[int, int, int],
    dtype: str,
    output: str,
    spacing: Optional[Tuple[float, float, float]],
    n: int,
    brick: int,
    compression: int,
    shard: int,
    threads: Optional[int],
    force: bool,
    progress: Optional[Callable[[int, int], None]],
    unit: Optional[str] = None,
    window: Optional[Tuple[float, float]] = None,
) -> dict:
    """``convert`` of an array: ``read(z0, z1)`` returns planes ``[z0, z1)`` as a C-contiguous
    (z1 − z0, Y, X) array of ``dtype`` ("u8", "u16", "i16", "f32"); ``shape`` is (z, y, x)."""

def encode_png(rgba: npt.NDArray[np.uint8]) -> bytes:
    """PNG bytes of an (h, w, 4) uint8 RGBA image."""

def framing(extent: Sequence[float], direction: Sequence[float], up: Sequence[float],
            fov: float) -> Tuple[Tuple[float, float, float], Tuple[float, float, float]]:
    """``(eye, target)`` of the library's framing rule for a box of ``extent`` at the origin."""

def parse_bytes(text: str) -> int:
    """A byte size in the CLI's syntax (``4096``, ``64KiB``, ``16MiB``, ``2GiB``)."""

def preset_points(name: str, scene_size: float) -> List[List[float]]:
    """A preset's control points for a volume whose largest world extent is ``scene_size``."""
