"""What the measure stage accepts: an image's geometry (index <-> patient mm), and levels or a spine
mask given as a :class:`~spinevtk.VertebraLevels`, a :class:`~spinevtk.Segmentation`, a label or
mask ImageData or array on the image's grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyvista as pv

from ..errors import ParameterError
from ..segment._input import image_values as values_of  # the active scalars as (nz, ny, nx)


@dataclass(frozen=True)
class Grid:
    """An image's grid: shape (nz, ny, nx) and the affine between voxel indices and patient mm.

    ``world = origin + matrix @ (i, j, k)`` with (i, j, k) the (x, y, z) voxel index; ``matrix``
    is the direction matrix times the spacing.
    """

    shape: tuple
    spacing: tuple
    origin: np.ndarray
    direction: np.ndarray

    @classmethod
    def of(cls, img, name="img"):
        if not isinstance(img, pv.ImageData):
            raise ParameterError(f"{name}: need a pyvista.ImageData (HU, LPS mm), got {type(img).__name__}")
        nx, ny, nz = img.dimensions
        spacing = tuple(float(s) for s in img.spacing)
        if min(spacing) <= 0 or min(nx, ny, nz) < 1:
            raise ParameterError(f"{name}: spacing must be positive, got {spacing}")
        return cls((nz, ny, nx), spacing, np.array(img.origin, float), np.array(img.direction_matrix, float))

    @property
    def matrix(self):
        return self.direction @ np.diag(self.spacing)

    def to_world(self, ijk):
        """Patient mm (n, 3) of voxel indices (n, 3) given as (x, y, z)."""
        return self.origin + np.asarray(ijk, float) @ self.matrix.T

    def to_index(self, points):
        """Voxel indices (n, 3), (x, y, z), of patient points (n, 3) mm."""
        return (np.asarray(points, float) - self.origin) @ np.linalg.inv(self.matrix).T

    def same_as(self, other, tol=1e-4):
        return (
            self.shape == other.shape
            and np.allclose(self.spacing, other.spacing, atol=tol)
            and np.allclose(self.origin, other.origin, atol=1e-3)
            and np.allclose(self.direction, other.direction, atol=tol)
        )

    def image(self, values, name):
        """An ImageData on this grid holding ``values`` (nz, ny, nx)."""
        nz, ny, nx = self.shape
        out = pv.ImageData(
            dimensions=(nx, ny, nz), spacing=self.spacing, origin=self.origin, direction_matrix=self.direction
        )
        out.point_data[name] = np.ascontiguousarray(values).reshape(-1)
        out.set_active_scalars(name)
        return out


def label_array(levels, grid, name="levels"):
    """(labels (nz, ny, nx) integer array, names {value: name} or None) of a levels-or-mask input.

    Accepts a VertebraLevels, a Segmentation (its mask), an ImageData on the image's grid or an
    array of the image's shape (z, y, x).
    """
    names = None
    if hasattr(levels, "names") and hasattr(levels, "image") and isinstance(levels.image, pv.ImageData):
        names = dict(levels.names)
        levels = levels.image
    elif hasattr(levels, "mask") and isinstance(getattr(levels, "mask"), pv.ImageData):
        levels = levels.mask
    if isinstance(levels, pv.ImageData):
        other = Grid.of(levels, name)
        if not other.same_as(grid):
            raise ParameterError(
                f"{name}: not on the image's grid (dimensions {levels.dimensions}, spacing {levels.spacing}, "
                f"origin {tuple(levels.origin)}); resample it onto the image first"
            )
        array = values_of(levels, name)
    elif isinstance(levels, np.ndarray):
        array = levels
    else:
        raise ParameterError(
            f"{name}: need VertebraLevels, a Segmentation, a label ImageData or a (z, y, x) array, "
            f"got {type(levels).__name__}"
        )
    if array.shape != tuple(grid.shape):
        raise ParameterError(f"{name}: has shape {array.shape} (z, y, x); the image has {tuple(grid.shape)}")
    if array.dtype == np.bool_:
        array = array.view(np.uint8)
    if not np.issubdtype(array.dtype, np.integer):
        if not np.issubdtype(array.dtype, np.floating) or not np.all(np.isfinite(array)):
            raise ParameterError(f"{name}: labels must be integers, got dtype {array.dtype}")
        if np.any(array != np.round(array)):
            raise ParameterError(f"{name}: labels must be whole numbers")
        array = array.astype(np.int32)
    return array, names
