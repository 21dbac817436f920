"""gigavox in napari: a reader for what gigavox opens (OME-Zarr stores, OpenVDB files, raw volumes with a
JSON sidecar), gigavox's scenes as sample data, and a dock widget that renders napari's 3D view of an
image layer with gigavox at full detail (napari's own 3D draws a multiscale layer's coarsest level).

The npe2 manifest is ``gigavox/napari.yaml`` (entry point ``napari.manifest``); docs/napari.md has the
details. Importing this module needs napari's Qt stack only for :class:`RenderWidget`.
"""

from ._camera import View, layer_placement, map_camera, napari_view
from ._reader import layer_data, napari_get_reader, open_source, source_of

__all__ = ["napari_get_reader", "source_of", "open_source", "layer_data", "View", "map_camera", "napari_view",
           "layer_placement", "RenderWidget"]


def __getattr__(name: str):
    # The widget imports Qt; the reader and the camera mapping do not need it.
    if name == "RenderWidget":
        from ._widget import RenderWidget

        return RenderWidget
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
