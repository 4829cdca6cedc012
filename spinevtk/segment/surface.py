"""Mask to mesh: :func:`mask_to_surface`, the closed triangle surface of a label mask in world
millimetres (discrete flying edges on the mask padded with background)."""

from __future__ import annotations

import warnings

import numpy as np
import pyvista as pv
from vtkmodules.vtkFiltersGeneral import vtkDiscreteFlyingEdges3D

from ..errors import ParameterError, SpinevtkWarning
from ._input import _Volume
from .result import Segmentation


def mask_to_surface(mask, *, value=1) -> pv.PolyData:
    """Closed triangle surface of a label mask, in world (patient) millimetres.

    Uses discrete flying edges (:class:`vtkDiscreteFlyingEdges3D`), which honours the image's
    direction matrix, on the mask padded with one layer of background so the surface is closed
    where the mask touches the volume's border. Vertices lie halfway between a voxel inside and
    one outside.

    Parameters
    ----------
    mask : pyvista.ImageData or Segmentation
        A label image (active point scalars; voxels equal to ``value`` are inside).
    value : int, default 1
        The label to extract.

    Returns
    -------
    pyvista.PolyData
        Triangles with point normals; empty (with a SpinevtkWarning) when no voxel has the label.
        Save with ``surface.save("spine.stl")`` (or .ply/.vtp).

    Examples
    --------
    >>> import numpy as np, pyvista as pv
    >>> img = pv.ImageData(dimensions=(4, 4, 4))
    >>> img.point_data["mask"] = np.pad(np.ones((2, 2, 2), np.uint8), 1).ravel()
    >>> [float(b) for b in mask_to_surface(img).bounds]
    [0.5, 2.5, 0.5, 2.5, 0.5, 2.5]
    """
    if isinstance(mask, Segmentation):
        mask = mask.mask
    if not isinstance(mask, pv.ImageData):
        raise ParameterError("mask_to_surface: mask must be a pyvista.ImageData or a Segmentation")
    vol = _Volume.from_input(mask, name="mask")
    labels = np.asarray(vol.values) == value
    if not labels.any():
        warnings.warn(
            f"mask_to_surface: no voxel has the label {value}; the surface is empty",
            SpinevtkWarning,
            stacklevel=2,
        )
        return pv.PolyData()
    padded = pv.ImageData(
        dimensions=tuple(n + 2 for n in mask.dimensions),
        spacing=mask.spacing,
        origin=vol.world(np.array([[-1.0, -1.0, -1.0]]))[0],
        direction_matrix=mask.direction_matrix,
    )
    padded.point_data["labels"] = np.pad(labels.view(np.uint8), 1).ravel()
    flying = vtkDiscreteFlyingEdges3D()
    flying.SetInputData(padded)
    flying.SetValue(0, 1)
    flying.ComputeNormalsOn()
    flying.Update()
    return pv.wrap(flying.GetOutput())
