"""Off-screen pictures and camera views named in patient terms (LPS)."""

from __future__ import annotations

import numpy as np
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the OpenGL implementations of the classes below)
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkRenderingCore import vtkRenderer, vtkRenderWindow, vtkWindowToImageFilter

from .._files import atomic_path
from ..errors import ParameterError
from .look import apply_lighting, default_look
from .volume import SpineVolume

__all__ = ["VIEWS", "set_view", "render_png"]

# (direction from the volume's centre to the camera, view up), in patient LPS axes
VIEWS = {
    "anterior": ((0, -1, 0), (0, 0, 1)),
    "posterior": ((0, 1, 0), (0, 0, 1)),
    "left": ((1, 0, 0), (0, 0, 1)),
    "right": ((-1, 0, 0), (0, 0, 1)),
    "superior": ((0, 0, 1), (0, -1, 0)),
    "inferior": ((0, 0, -1), (0, -1, 0)),
}


def set_view(renderer, bounds, view: str = "anterior", zoom: float = 1.0) -> None:
    """Point the renderer's camera at ``bounds`` from a patient direction.

    ``anterior`` looks from the patient's front (the patient's right on the screen's left, as
    radiologists read), ``superior`` from the head, and so on; the world is patient LPS mm.
    """
    if view not in VIEWS:
        raise ParameterError(f"view must be one of {sorted(VIEWS)}, got {view!r}")
    towards, up = (np.asarray(v, dtype=float) for v in VIEWS[view])
    bounds = np.asarray(bounds, dtype=float).reshape(3, 2)
    centre = bounds.mean(axis=1)
    radius = 0.5 * np.linalg.norm(bounds[:, 1] - bounds[:, 0])
    camera = renderer.GetActiveCamera()
    camera.SetFocalPoint(*centre)
    camera.SetPosition(*(centre + towards * radius * 4.0))
    camera.SetViewUp(*up)
    camera.SetViewAngle(30.0)
    renderer.ResetCamera(*bounds.ravel())
    camera.Zoom(zoom)
    renderer.ResetCameraClippingRange()


def render_png(
    image,
    path,
    mode: str | None = None,
    size=(800, 800),
    view: str = "anterior",
    zoom: float = 1.0,
    background=None,
    labels=None,
    **kwargs,
) -> np.ndarray:
    """Render ``image`` off-screen and write a PNG (atomically); returns the RGB pixels.

    Parameters
    ----------
    image : pyvista.ImageData
    path : str or os.PathLike
        The PNG to write; None writes nothing.
    mode, **kwargs
        Passed to :class:`SpineVolume` (``tf``, ``mask``, ``skip`` and any parameter). Without
        them, the default look (:func:`~spinevtk.render.look.default_look`): ``phong``, or
        ``spine_color`` where ``mask`` is given (each level in its colour for vertebra levels),
        with the ``ct-bone`` preset, under the light kit the viewers use.
    size : (int, int)
        Width and height in pixels.
    view : str
        One of :data:`VIEWS`, or ``"cpr"``: the spine straightened along its canal, its sagittal and
        coronal planes (thin, MIP, average) with the names of ``labels`` (required) beside them
        (:func:`~spinevtk.render.cpr.cpr_png`; ``size`` gives the height).
    zoom : float
        Camera zoom after fitting the volume.
    background : (float, float, float), optional
        Background colour, RGB in 0..1 (the look's: black).
    labels : VertebraLevels, optional
        Write each level's name beside it (see :func:`~spinevtk.render.labels.add_level_labels`);
        with ``mode="spine_color", mask=labels, levels=1`` the levels are coloured too.
    """
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        width = height = 0
    if width < 1 or height < 1:
        raise ParameterError(f"size must be (width, height) in pixels, got {size!r}")
    if not (np.isfinite(zoom) and zoom > 0):
        raise ParameterError(f"zoom must be a positive number, got {zoom!r}")
    if view == "cpr":  # the straightened spine (issue 27): planes composed with numpy, not rendered
        from .cpr import straightened_png

        return straightened_png(image, labels, path, height_px=height)
    # a bare VTK window: a PyVista plotter costs ~55 MB more RSS for the same picture
    window = vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(width, height)
    look = default_look(mode, kwargs.get("mask"))
    renderer = vtkRenderer()
    renderer.SetBackground(*(look.background if background is None else background))
    apply_lighting(renderer, look.lighting)
    window.AddRenderer(renderer)
    try:
        volume = SpineVolume(image, **look.volume_options(kwargs))
        renderer.AddVolume(volume.actor)
        set_view(renderer, volume.actor.GetBounds(), view, zoom)
        if labels is not None:
            from .labels import add_level_labels

            add_level_labels(renderer, labels)
        window.Render()
        volume.check()
        grab = vtkWindowToImageFilter()
        grab.SetInput(window)
        grab.SetInputBufferTypeToRGB()
        grab.ReadFrontBufferOff()
        grab.Update()
        pixels = (
            vtk_to_numpy(grab.GetOutput().GetPointData().GetScalars()).reshape(height, width, 3)[::-1].copy()
        )
        if path is not None:
            with atomic_path(path) as tmp:
                _write_png(tmp, pixels)
        return pixels
    finally:
        renderer.RemoveAllViewProps()
        window.Finalize()


def _write_png(path, pixels: np.ndarray) -> None:
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOImage import vtkPNGWriter

    height, width = pixels.shape[:2]
    data = vtkImageData()
    data.SetDimensions(width, height, 1)
    flat = np.ascontiguousarray(pixels[::-1]).reshape(-1, pixels.shape[2])
    data.GetPointData().SetScalars(numpy_to_vtk(flat, deep=True))
    writer = vtkPNGWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(data)
    writer.Write()
