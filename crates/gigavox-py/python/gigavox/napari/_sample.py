"""File > Open Sample: gigavox's procedural scenes (``gigavox.SCENES``) as multiscale layers, one npe2
``sample_data`` command each (``napari.yaml`` lists them: a command cannot take the scene's name)."""

from __future__ import annotations

from typing import Callable, List

import gigavox

from ._reader import LayerData, layer_data


def _sample(name: str) -> Callable[[], List[LayerData]]:
    def sample() -> List[LayerData]:
        return [layer_data({"kind": "scene", "name": name})]

    sample.__name__ = sample.__qualname__ = name
    sample.__doc__ = f"gigavox's procedural scene {name!r}, with `gigavox render`'s defaults."
    return sample


# One module attribute per scene: napari.yaml's commands name them (``gigavox.napari._sample:sponge``).
globals().update({name: _sample(name) for name in gigavox.SCENES})
