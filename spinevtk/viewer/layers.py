"""The scene's layers besides the volume: the segmentation surface, three slices and the
outline, and what they are drawn from (a label image made binary, the grey window)."""

from __future__ import annotations

import numpy as np
import pyvista as pv

__all__ = ["LAYERS", "oriented_outline"]

LAYERS = ("volume", "surface", "slices", "outline")


def oriented_outline(image: pv.ImageData) -> pv.PolyData:
    """The 12 edges of the image's voxel-centre box in patient mm, along its own axes (a tilted
    or oblique image gets a tilted box, not the axis-aligned box around it)."""
    box = pv.ImageData(dimensions=image.dimensions, spacing=image.spacing).outline()
    direction = np.asarray(image.direction_matrix, dtype=float)
    box.points = np.asarray(box.points) @ direction.T + np.asarray(image.origin, dtype=float)
    return box


def _is_levels(mask) -> bool:
    """A VertebraLevels (a label image with level names), not a plain mask."""
    return hasattr(mask, "names") and isinstance(getattr(mask, "image", None), pv.ImageData)


def _binary(labels: pv.ImageData) -> pv.ImageData:
    """A 0/1 mask on a label image's grid (the surface of the whole spine, not of label 1)."""
    out = pv.ImageData(
        dimensions=labels.dimensions,
        spacing=labels.spacing,
        origin=labels.origin,
        direction_matrix=labels.direction_matrix,
    )
    out.point_data["mask"] = (np.asarray(labels.active_scalars) > 0).astype(np.uint8)
    out.set_active_scalars("mask")
    return out


def _window(image) -> tuple[float, float]:
    """Grey window from the DICOM header (centre, width) if known, else the data range."""
    from ..io import get_metadata

    window = get_metadata(image).get("window")
    if window:
        centre, width = window
        return centre - width / 2, centre + width / 2
    low, high = image.get_data_range()
    return float(low), float(high)
