"""Where VTK draws and what it says: straight to EGL (or OSMesa) without a display, and VTK's
own messages into Python logging instead of the terminal.

On Linux without DISPLAY a plain ``vtkRenderWindow`` first tries X, logs "bad X server
connection", and only then falls back to EGL. VTK 9 reads ``VTK_DEFAULT_OPENGL_WINDOW`` each
time it makes a window, so naming the off-screen class there skips X altogether.
"""

from __future__ import annotations

import ctypes.util
import logging
import os
import sys

__all__ = ["LOGGER", "choose_offscreen_window", "route_vtk_messages"]

LOGGER = logging.getLogger("spinevtk.vtk")
WINDOW_VARIABLE = "VTK_DEFAULT_OPENGL_WINDOW"
_OFFSCREEN_CLASSES = (("EGL", "vtkEGLRenderWindow"), ("OSMesa", "vtkOSOpenGLRenderWindow"))
_installed: list = []  # the output window and its observers, kept alive


def has_display() -> bool:
    """Whether an X or Wayland display is there to draw on (always True off Linux)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_offscreen_window() -> str | None:
    """Make VTK's windows EGL ones (else OSMesa) when there is no display.

    Nothing changes where a display exists, where ``VTK_DEFAULT_OPENGL_WINDOW`` is already set
    (the user's choice wins), or where neither library is installed (VTK then finds its own way).

    Returns
    -------
    str or None
        The VTK window class now in ``VTK_DEFAULT_OPENGL_WINDOW``, or None.
    """
    if os.environ.get(WINDOW_VARIABLE):
        return os.environ[WINDOW_VARIABLE]
    if has_display():
        return None
    for library, window_class in _OFFSCREEN_CLASSES:
        if ctypes.util.find_library(library):
            os.environ[WINDOW_VARIABLE] = window_class
            return window_class
    return None


def route_vtk_messages(debug: bool = False) -> None:
    """Send VTK's errors, warnings and text to the ``spinevtk.vtk`` logger, not to stderr.

    VTK's output window becomes a ``vtkStringOutputWindow`` whose events are logged (errors as
    ERROR, warnings as WARNING, the rest as DEBUG), and VTK's own logger stops writing to stderr.
    Without ``debug`` the ``spinevtk.vtk`` logger keeps the messages to itself (no handler, no
    propagation); with ``debug`` it writes everything to stderr and VTK's logger prints its
    warnings too. Safe to call more than once; the last call decides.

    Parameters
    ----------
    debug : bool
        Show VTK's messages on stderr (the command line's ``--debug``).
    """
    from vtkmodules.vtkCommonCore import vtkLogger, vtkOutputWindow, vtkStringOutputWindow

    if not _installed:
        window = vtkStringOutputWindow()
        vtkOutputWindow.SetInstance(window)
        _installed.append(window)
        for event, level in (
            ("ErrorEvent", logging.ERROR),
            ("WarningEvent", logging.WARNING),
            ("TextEvent", logging.DEBUG),
            ("MessageEvent", logging.DEBUG),
        ):
            observer = _Observer(level)
            window.AddObserver(event, observer)
            _installed.append(observer)
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_WARNING if debug else vtkLogger.VERBOSITY_OFF)
    for handler in [h for h in LOGGER.handlers if getattr(h, "_spinevtk", False)]:
        LOGGER.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr) if debug else logging.NullHandler()
    handler._spinevtk = True
    if debug:
        handler.setFormatter(logging.Formatter("vtk: %(levelname)s: %(message)s"))
    LOGGER.addHandler(handler)
    LOGGER.setLevel(logging.DEBUG)
    LOGGER.propagate = False


class _Observer:
    """A VTK event callback that logs the event's text (VTK passes it as a C string)."""

    CallDataType = "string0"

    def __init__(self, level: int):
        self.level = level

    def __call__(self, _caller, _event, text=None) -> None:
        LOGGER.log(self.level, "%s", (text or "").strip())
