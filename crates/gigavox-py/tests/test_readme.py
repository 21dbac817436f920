"""The README's Python example runs as written."""

import os
import pathlib
import re

import pytest

from conftest import REPO


def test_readme_example(tmp_path, monkeypatch):
    pytest.importorskip("zarr")
    text = (REPO / "README.md").read_text()
    section = text.split("## Python\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks, "README has no Python example"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    assert pathlib.Path("vol.zarr", "zarr.json").is_file() and os.path.exists("vol.npy")
