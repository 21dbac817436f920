"""Shared fixtures. The CLI binary comes from $GIGAVOX_BIN (CI sets it), else the cargo target dir."""

import os
import pathlib
import subprocess

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


def _cli_path():
    env = os.environ.get("GIGAVOX_BIN")
    if env:
        return pathlib.Path(env)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "release" / "gigavox"


@pytest.fixture(scope="session")
def cli():
    """Runs `gigavox ARGS...`; fails instead of skipping with GIGAVOX_REQUIRE_CLI=1."""
    path = _cli_path()
    if not path.is_file():
        if os.environ.get("GIGAVOX_REQUIRE_CLI") == "1":
            pytest.fail(f"gigavox CLI not found at {path} (set GIGAVOX_BIN)")
        pytest.skip(f"gigavox CLI not found at {path} (set GIGAVOX_BIN)")

    def run(*args):
        env = dict(os.environ)
        env.setdefault("XDG_RUNTIME_DIR", "/tmp")
        out = subprocess.run([str(path), *map(str, args)], capture_output=True, text=True, env=env)
        assert out.returncode == 0, out.stderr
        return out

    return run


def ramp_volume(shape=(40, 48, 56), dtype=np.uint8):
    """A deterministic volume with structure at every scale (not constant anywhere)."""
    z, y, x = np.indices(shape, dtype=np.float64)
    v = 0.5 + 0.25 * np.sin(x * 0.31) * np.cos(y * 0.23) + 0.25 * np.sin(z * 0.17 + x * 0.05)
    if dtype == np.float32:
        return (v * 3.0 - 1.0).astype(np.float32)
    info = np.iinfo(dtype)
    return (info.min + v * (info.max - info.min)).round().astype(dtype)


def read_png(path):
    """RGBA8 pixels of a PNG through zlib only (no imaging library needed)."""
    import struct
    import zlib

    data = pathlib.Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, w, h = 8, b"", 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert (depth, colour) == (8, 6), "expected RGBA8"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = w * 4
    out = np.zeros((h, stride), np.uint8)
    prev = np.zeros(stride, np.int32)
    for r in range(h):
        f = raw[r * (stride + 1)]
        line = np.frombuffer(raw, np.uint8, stride, r * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, np.int32)
        for i in range(stride):
            a = cur[i - 4] if i >= 4 else 0
            b = prev[i]
            c = prev[i - 4] if i >= 4 else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[i] = (line[i] + p) & 255
        out[r] = cur
        prev = cur
    return out.reshape(h, w, 4)
