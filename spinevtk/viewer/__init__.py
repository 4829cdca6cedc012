"""The viewer: one scene (:mod:`.scene`, no GUI) and two front ends over it, the desktop window
(:mod:`.desktop`) and the web page (:mod:`.web`, ``spinevtk serve``, also in Jupyter).

``spinevtk.viewer.Viewer`` and the names below stay where they were before the package.
"""

from .desktop import KEYS, Viewer, help_text, view, window_title
from .editor import TransferFunctionEditor, transfer_function_from_vtk
from .layout import DEFAULT_WINDOW, overlaps, viewer_layout, window_size_for_screen
from .scene import INTERACTIVE_QUALITY, LAYERS, VIEWS, Scene, describe_voxel, oriented_outline
from .sources import load_image, load_session

__all__ = [
    "Viewer",
    "view",
    "KEYS",
    "TransferFunctionEditor",
    "transfer_function_from_vtk",
    "Scene",
    "LAYERS",
    "VIEWS",
    "INTERACTIVE_QUALITY",
    "describe_voxel",
    "load_image",
    "load_session",
    "oriented_outline",
    "help_text",
    "window_title",
    "viewer_layout",
    "overlaps",
    "DEFAULT_WINDOW",
    "window_size_for_screen",
]
