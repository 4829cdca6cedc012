"""Vertebra names written beside each level in a 3-D view: one billboard text per level, placed
to the screen's right of the level's centroid, in the level's colour."""

from __future__ import annotations

import numpy as np
import vtkmodules.vtkRenderingFreeType  # noqa: F401  (the text rendering behind the actors below)
from vtkmodules.vtkRenderingCore import vtkBillboardTextActor3D

__all__ = ["add_level_labels"]


def add_level_labels(renderer, levels, font_size=18, gap_mm=12.0):
    """Add the name of each level of ``levels`` to ``renderer``, beside the level.

    Call it after the camera is placed: the labels go to the screen's right of each level's
    centroid, ``gap_mm`` beyond the level's own extent that way. Returns the text actors.

    Parameters
    ----------
    renderer : vtkRenderer
    levels : VertebraLevels
        From :func:`~spinevtk.label_vertebrae`; unnamed levels show their number.
    font_size : int
        Points.
    gap_mm : float
    """
    from ..segment.levels.result import level_colours

    camera = renderer.GetActiveCamera()
    forward = np.asarray(camera.GetDirectionOfProjection(), float)
    up = np.asarray(camera.GetViewUp(), float)
    right = np.cross(forward, up)
    right /= max(np.linalg.norm(right), 1e-9)
    colours = level_colours(levels.names)
    # the spine's voxels only (not the whole grid's points), projected on the screen's right
    image = levels.image
    flat = np.flatnonzero(levels.array)
    values_at = levels.array.reshape(-1)[flat]
    k, j, i = np.unravel_index(flat, levels.array.shape)
    axes = np.asarray(image.direction_matrix, float) * np.asarray(image.spacing, float)  # index -> mm
    along = (np.column_stack([i, j, k]) @ axes.T + np.asarray(image.origin, float)) @ right
    actors = []
    for value, name in sorted(levels.names.items()):
        key = name if name is not None else value
        if key not in levels.centroids:
            continue
        centre = np.asarray(levels.centroids[key])
        inside = along[values_at == value]
        reach = float(inside.max() - centre @ right) if inside.size else 0.0
        actor = vtkBillboardTextActor3D()
        actor.SetInput(str(key))
        actor.SetPosition(*(centre + right * (reach + gap_mm)))
        prop = actor.GetTextProperty()
        prop.SetFontSize(int(font_size))
        prop.SetBold(True)
        prop.SetShadow(True)
        prop.SetColor(*colours[value])
        prop.SetJustificationToLeft()
        prop.SetVerticalJustificationToCentered()
        renderer.AddActor(actor)
        actors.append(actor)
    return actors
