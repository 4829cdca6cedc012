"""The straightened spine beside the 3D view, linked to it: the CPR panel's picture, a click on it
mapped to the patient point and level under it, and the camera and slices moved there. GUI-free:
the desktop window and the web page draw the panel and pass their clicks to the
:class:`~spinevtk.viewer.scene.Scene` methods that call these.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..render.cpr import PLANES, SLABS, slab_label
from ..render.volume import vec3

__all__ = ["CPR_WIDTH_MM", "CPR_WIDE_MM", "CPR_PANEL_HEIGHT_PX", "CPR_VIEWS", "cpr_view_label"]

CPR_WIDTH_MM = (6.0, 120.0)
"""Cross-section of the scene's straightened grid (left-right, front-back mm) for the thin
mid-sagittal plane, the panel's first view: a few mm across are all that is resampled."""

CPR_WIDE_MM = (120.0, 120.0)
"""Cross-section of the straightened grid the other views need (a slab across the sagittal plane,
the coronal plane through the bodies), made when one is first shown."""

CPR_VIEWS = tuple((plane, slab) for plane in PLANES for slab in SLABS)
"""The panel's views, (plane, slab), in the order the desktop's key ``V`` steps through them."""

CPR_PANEL_HEIGHT_PX = 600
"""Height of the panel's picture (the front ends scale it to their room)."""


def straightened_for(scene):
    """The straightened spine of the scene's levels as wide as the panel's view needs, made on
    first use and kept (the thin sagittal plane's few mm, or CPR_WIDE_MM)."""
    width = CPR_WIDTH_MM if scene.cpr_view == CPR_VIEWS[0] else CPR_WIDE_MM
    if width not in scene._straightened:
        if scene.levels is None:
            raise ParameterError("the CPR panel needs mask= vertebra levels (spinevtk.label_vertebrae)")
        from ..measure import straighten

        scene._straightened[width] = straighten(scene.image, scene.levels, width_mm=width)
    return scene._straightened[width]


def panel_for(scene, height_px: int):
    """The scene's :class:`~spinevtk.render.cpr.CprPanel` of its view at ``height_px``, made once."""
    from ..render.cpr import cpr_panel

    height_px = int(height_px)
    if height_px < 50:
        raise ParameterError(f"the CPR panel needs a height of at least 50 pixels, got {height_px!r}")
    key = (scene.cpr_view, height_px)
    cached = scene._cpr_panels.get(key)
    if cached is None:
        plane, slab = scene.cpr_view
        cached = cpr_panel(straightened_for(scene), scene.levels, plane=plane, slab=slab, height_px=height_px)
        scene._cpr_panels = {key: cached}  # one kept: the one a front end shows
    return cached


def cpr_view_label(view) -> str:
    """A view's name for a menu: "sagittal", "coronal MIP 10 mm", "sagittal average 10 mm"."""
    plane, slab = view
    return plane if slab == "thin" else f"{plane} {slab_label(slab)}"


def view_of(plane, slab) -> tuple:
    """(plane, slab) checked against CPR_VIEWS."""
    if (plane, slab) not in CPR_VIEWS:
        raise ParameterError(
            f"cpr view: plane must be 'sagittal' or 'coronal' and slab 'thin', 'mip' or 'average', "
            f"got plane={plane!r}, slab={slab!r}"
        )
    return (plane, slab)


def pick(scene, pixel=None, cpr_mm=None, height_px: int = CPR_PANEL_HEIGHT_PX) -> dict:
    """The patient point and level under a click on the panel (see :meth:`Scene.cpr_pick`)."""
    if (pixel is None) == (cpr_mm is None):
        raise ParameterError("cpr_pick: give pixel=(column, row) or cpr_mm=(x, y, z), one of them")
    panel = panel_for(scene, height_px)
    if pixel is not None:
        column, row = _pair(pixel, "pixel")
        cpr_point = panel.to_cpr_mm(column, row)
        value = panel.label_at(column, row)
        if value == 0 and column < panel.gutter_px:  # the names' gutter: the name nearest the click
            value = _nearest_mark(panel, row)
    else:
        cpr_point = np.asarray(vec3(cpr_mm, "cpr_mm"), float)
        value = panel.label_at(*panel.to_pixel(cpr_point))
    cpr = straightened_for(scene)
    name = scene.levels.names.get(value) if value else None
    level = (name if name is not None else value) if value else None
    return {
        "cpr_mm": tuple(float(v) for v in cpr_point),
        "patient_mm": tuple(float(v) for v in cpr.to_patient(cpr_point)),
        "level": level,
    }


def focus_point(scene, point_mm) -> None:
    """The camera's focal point on ``point_mm`` (its direction and distance kept), the slices
    through it (held inside the image's bounds)."""
    point = np.asarray(vec3(point_mm, "point_mm"), float)
    renderer = scene.plotter.renderer
    camera = renderer.GetActiveCamera()
    shift = point - np.asarray(camera.GetFocalPoint())
    camera.SetFocalPoint(*point)
    camera.SetPosition(*(np.asarray(camera.GetPosition()) + shift))
    renderer.ResetCameraClippingRange()
    scene.plotter.camera_set = True
    low, high = np.reshape(scene.image.bounds, (3, 2)).T
    scene.move_slices(np.clip(point, low, high))  # a point beyond the image: the slices at its edge


def level_centre(scene, name) -> tuple:
    """A level's centroid (patient mm) by its name, or its label value where unnamed."""
    if scene.levels is None:
        raise ParameterError("focus_level needs mask= vertebra levels (spinevtk.label_vertebrae)")
    centroids = scene.levels.centroids
    if name not in centroids:
        raise ParameterError(f"no level {name!r}; the levels are {list(centroids)}")
    return tuple(float(v) for v in centroids[name])


def _nearest_mark(panel, row) -> int:
    if not panel.marks:
        return 0
    rows = np.array([m[2] for m in panel.marks], float)
    nearest = int(np.argmin(np.abs(rows - row)))
    spacing = np.median(np.abs(np.diff(np.sort(rows)))) if len(rows) > 1 else np.inf
    return panel.marks[nearest][0] if abs(rows[nearest] - row) <= 0.5 * spacing else 0


def _pair(value, name):
    try:
        pair = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        pair = ()
    if len(pair) != 2 or not all(np.isfinite(pair)):
        raise ParameterError(f"cpr_pick: {name} must be (column, row) pixels, got {value!r}")
    return pair
