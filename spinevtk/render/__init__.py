"""GPU ray marching through VTK's volume mapper, with modes as plugins and exact space leaping."""

from .vtk_output import choose_offscreen_window, route_vtk_messages

choose_offscreen_window()  # before any window is made: without a display, EGL without trying X

from .look import Look, apply_lighting, default_look
from .modes import COMMON_PARAMETERS, Mode, Parameter, get_mode, modes
from .offscreen import VIEWS, render_png, set_view
from .volume import SpineVolume, add_volume

__all__ = [
    "SpineVolume",
    "add_volume",
    "render_png",
    "set_view",
    "VIEWS",
    "Mode",
    "Parameter",
    "modes",
    "get_mode",
    "COMMON_PARAMETERS",
    "choose_offscreen_window",
    "route_vtk_messages",
    "default_look",
    "apply_lighting",
    "Look",
]
