"""Lazy array-likes stream brick by brick through their slicing interface."""

import numpy as np
import pytest

import gigavox
from conftest import ramp_volume

zarr = pytest.importorskip("zarr")


class Counting:
    """An array-like that records every slice it is asked for (and delegates to `inner`)."""

    def __init__(self, inner, chunk):
        self.inner, self.chunk = inner, chunk
        self.shape, self.dtype = inner.shape, inner.dtype
        self.boxes = []

    def __getitem__(self, key):
        self.boxes.append(tuple((k.start, k.stop) for k in key))
        return self.inner[key]

    def chunks_read(self):
        c = self.chunk
        out = set()
        for box in self.boxes:
            ranges = [range(lo // c, (hi - 1) // c + 1) for lo, hi in box]
            out |= {(a, b, d) for a in ranges[0] for b in ranges[1] for d in ranges[2]}
        return out


def test_zarr_array_renders_as_numpy(tmp_path):
    data = ramp_volume(shape=(40, 48, 56), dtype=np.uint16)
    z = zarr.create_array(tmp_path / "a.zarr", shape=data.shape, chunks=(16, 16, 16), dtype=data.dtype)
    z[:] = data
    lazy_vol = gigavox.Volume.from_array(zarr.open_array(tmp_path / "a.zarr", mode="r"), brick=16)
    dense_vol = gigavox.Volume.from_numpy(data, brick=16)
    args = dict(size=(40, 32), spp=1, window=(10000, 60000))
    a = np.asarray(gigavox.Renderer(lazy_vol, backend="cpu").render(**args))
    b = np.asarray(gigavox.Renderer(dense_vol, backend="cpu").render(**args))
    assert b[..., 3].any()
    # Same voxels at every level; only empty-space classification differs (the lazy volume has no
    # statistics), which may move a sample by a rounding step.
    diff = np.abs(a.astype(int) - b.astype(int))
    assert diff.max() <= 2 and (diff == 0).mean() > 0.95


def test_float32_memmap_and_dask(tmp_path):
    data = ramp_volume(shape=(20, 24, 28), dtype=np.float32)
    path = tmp_path / "m.f32"
    data.tofile(path)
    mm = np.memmap(path, dtype=np.float32, mode="r", shape=data.shape)
    vol = gigavox.Volume.from_array(mm, brick=16)
    assert vol.value_range == (float(data.min()), float(data.max()))
    args = dict(size=(24, 24), spp=1)
    a = np.asarray(gigavox.Renderer(vol, backend="cpu").render(**args))
    b = np.asarray(gigavox.Renderer(gigavox.Volume.from_numpy(data, brick=16), backend="cpu").render(**args))
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 2
    dask = pytest.importorskip("dask.array")
    c = np.asarray(gigavox.Renderer(gigavox.Volume.from_array(dask.from_array(data, chunks=16), brick=16),
                                    backend="cpu").render(**args))
    np.testing.assert_array_equal(a, c)


def test_only_chunks_under_the_rays_bricks_are_read():
    # A 128³ pyramid (levels 128, 64, 32 with M = 16 chunks), looked at from close up at one corner: the
    # finest level is read only where the rays go.
    fine = ramp_volume(shape=(128, 128, 128), dtype=np.uint8)
    levels = [fine, fine[::2, ::2, ::2].copy(), fine[::4, ::4, ::4].copy(), fine[::8, ::8, ::8].copy()]
    wrapped = [Counting(level, 16) for level in levels]
    vol = gigavox.Volume.from_array(wrapped, brick=16)
    assert vol.tree["levels"] == 4
    cam = gigavox.Camera((8, 8, -30), (8, 8, 0), ortho=14)
    r = gigavox.Renderer(vol, backend="cpu")
    img = r.render(cam, size=(32, 32), spp=1, lod_bias=0.5)
    assert img[..., 3].any()
    read = wrapped[0].chunks_read()
    total = (128 // 16) ** 3
    assert read, "the finest level was never read"
    # Rays stay within 1 < x, y < 15 (one brick column, plus its border voxel), through all z.
    assert all(cx <= 1 and cy <= 1 for (_, cy, cx) in read), sorted(read)
    assert len(read) < total // 8
    assert r.stats["convergence"] == "converged"


def test_read_errors_are_raised():
    class Broken:
        shape, dtype = (32, 32, 32), np.dtype(np.uint8)

        def __getitem__(self, key):
            raise RuntimeError("disk on fire")

    r = gigavox.Renderer(gigavox.Volume.from_array(Broken(), brick=16), backend="cpu")
    with pytest.raises(RuntimeError, match="disk on fire"):
        r.render(size=(16, 16), spp=1)


def test_cached_blocks_classify_nodes_so_empty_space_is_skipped():
    # 128³ of air with one 20³ cube of material in a corner (585 nodes in the tree). The lazy volume reads
    # every block once for its root brick, and the blocks' ranges then classify the nodes below: rays
    # skip the air instead of asking for the bricks of every node they cross.
    data = np.zeros((128, 128, 128), np.uint8)
    data[10:30, 12:32, 14:34] = 200
    args = dict(size=(128, 128), spp=1, tf="bone", lod_bias=0.25)
    dense = gigavox.Renderer(gigavox.Volume.from_numpy(data, brick=16), backend="cpu")
    a = np.asarray(dense.render(**args)).astype(int)
    lazy = gigavox.Renderer(gigavox.Volume.from_array(data, brick=16), backend="cpu")
    b = np.asarray(lazy.render(**args)).astype(int)
    assert a[..., 3].any()
    produced = lazy.stats["bricks_produced"]
    assert produced < 585 // 4, produced
    # Block ranges are coarser than a numpy volume's exact statistics: a few more nodes are data there,
    # which changes the level-of-detail blend at the cube's edges only.
    assert (np.abs(a - b) > 2).mean() < 0.02
