"""The voxel under a point or a pixel, and the one line the status lines show for it."""

from __future__ import annotations

import numpy as np
import pyvista as pv

from ..render.volume import vec3

__all__ = ["describe_voxel", "probe_voxel", "pick_voxel"]


def probe_voxel(scene, point) -> dict | None:
    """:meth:`Scene.probe <spinevtk.viewer.Scene.probe>` of ``scene``: the voxel nearest ``point``."""
    point = np.asarray(vec3(point, "point"))
    origin, axes = _index_axes(scene.image)
    index = np.rint(np.linalg.solve(axes, point - origin)).astype(int)
    if (index < 0).any() or (index > np.asarray(scene.image.dimensions) - 1).any():
        return None
    centre, value = origin + axes @ index, _values_at(scene.image, index[None])[0]
    label = None
    if scene.mask is not None and tuple(scene.mask.dimensions) == tuple(scene.image.dimensions):
        label = int(_values_at(scene.mask, index[None])[0])
    voxel = {
        "index": tuple(int(v) for v in index),
        "position_mm": tuple(float(v) for v in centre),
        "value": float(value),
        "units": scene.image.active_scalars_name or "value",
        "label": label,
    }
    if scene.levels is not None:
        name = scene.levels.names.get(label) if label else None
        voxel["level"] = name if name is not None else (label or None)
    return voxel


def pick_voxel(scene, x: int, y: int) -> dict | None:
    """:meth:`Scene.readout_at <spinevtk.viewer.Scene.readout_at>` of ``scene`` at display pixel (x, y)."""
    if scene._picker is None:
        from vtkmodules.vtkRenderingVolume import vtkVolumePicker

        scene._picker = vtkVolumePicker()
        scene._picker.SetVolumeOpacityIsovalue(0.05)
        scene._picker.PickClippingPlanesOff()
    if not scene._picker.Pick(x, y, 0, scene.plotter.renderer):
        return None
    point = np.asarray(scene._picker.GetPickPosition())
    if scene._picker.GetProp3D() is not scene.volume.actor:
        return scene.probe(point)  # a slice or the surface
    # The picker interpolates opacity, not values, so it stops early in the cell where the
    # surface starts: name the visible corner of that cell nearest the hit.
    corners = np.asarray(scene._picker.GetCellIJK()) + np.array(list(np.ndindex(2, 2, 2)))
    image = scene.volume.image  # the grid the mapper draws (a block-averaged copy if too large)
    corners = np.minimum(corners, np.asarray(image.dimensions) - 1)
    origin, axes = _index_axes(image)
    centres = origin + corners @ axes.T
    shown = scene.volume._effective_tf()  # the density threshold included
    visible = shown.opacity_at(_values_at(image, corners)) > 0
    distance = np.linalg.norm(centres - point, axis=1)
    if visible.any():
        distance[~visible] = np.inf
    return scene.probe(centres[int(np.argmin(distance))])


def _index_axes(image: pv.ImageData) -> tuple[np.ndarray, np.ndarray]:
    """Origin and the 3x3 matrix whose columns are the i, j, k steps in patient mm."""
    axes = np.asarray(image.direction_matrix, dtype=float) * np.asarray(image.spacing)
    return np.asarray(image.origin, dtype=float), axes


def _values_at(image: pv.ImageData, indices: np.ndarray) -> np.ndarray:
    """The stored values at integer (i, j, k) rows of ``indices``."""
    nx, ny, _ = image.dimensions
    flat = (indices[:, 2] * ny + indices[:, 1]) * nx + indices[:, 0]
    return np.asarray(image.active_scalars)[flat]


def describe_voxel(voxel: dict, index: bool = True) -> str:
    """One line for a :meth:`Scene.probe` result: patient mm, the voxel index (``index``), the
    value, and the segmentation label where there is one."""
    x, y, z = voxel["position_mm"]
    parts = [f"LPS {x:.1f}, {y:.1f}, {z:.1f} mm"]
    if index:
        parts.append("voxel ({}, {}, {})".format(*voxel["index"]))
    parts.append(f"{voxel['value']:.0f} {voxel['units']}")
    if voxel.get("level") is not None:
        parts.append(str(voxel["level"]))
    elif voxel.get("label") is not None and "level" not in voxel:
        parts.append(f"label {voxel['label']}")
    return "  ".join(parts)
