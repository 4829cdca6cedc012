"""The slice-based binary shell (paper section IV.C / V.C, eqs. 6-7 and 16).

A :class:`BinaryShell` keeps, for each slice z of a mask, only the (x, y) of its surface voxels,
stored compactly: one offsets array and one array of int16 (x, y) pairs. Two definitions:

``kind="paper"``
    Eq. (6)/(16): ``S(x, y, z) = 1`` and ``S(x, y, z - 1) = 0``, the voxels whose lower
    neighbour along z is outside. Slice z = 0 has no lower neighbour; it is taken as outside
    (the volume is surrounded by background), so every mask voxel of slice 0 is in the shell.
    This is the surface seen from below (-z) only.
``kind="surface"``
    The full boundary: mask voxels with at least one of their 6 face neighbours outside the mask,
    voxels beyond the volume counting as outside. It is what a renderer needs to skip empty
    space from any direction.

Both are subsets of the mask and are computed from exactly the voxels the mask holds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pyvista as pv

from .errors import ParameterError

__all__ = ["binary_shell", "BinaryShell", "ShellSlices", "ShellStats", "Projection", "KINDS"]

KINDS = ("paper", "surface")
_AXES = {"x": 2, "y": 1, "z": 0}


class ShellStats(NamedTuple):
    """Voxel counts of a shell: the data reduction of the paper's section IV.C.

    Attributes
    ----------
    shell_voxels, mask_voxels, total_voxels : int
        Voxels in the shell, in the mask, and in the whole volume.
    """

    shell_voxels: int
    mask_voxels: int
    total_voxels: int

    @property
    def of_mask(self) -> float:
        """Shell voxels per mask voxel (0 for an empty mask)."""
        return self.shell_voxels / self.mask_voxels if self.mask_voxels else 0.0

    @property
    def of_volume(self) -> float:
        """Shell voxels per voxel of the volume."""
        return self.shell_voxels / self.total_voxels


class Projection(NamedTuple):
    """A 2-D image of the shell seen along a direction (eq. 7).

    Attributes
    ----------
    image : ndarray of int64, shape (nv, nu)
        Number of shell voxels that project onto each pixel.
    origin : ndarray (3,)
        World position (mm) of the centre of pixel (0, 0), in the plane through the first voxel.
    u, v : ndarray (3,)
        World unit vectors along the image's columns (u, index 1) and rows (v, index 0).
    spacing : tuple of float
        Pixel size (du, dv) in mm.
    """

    image: np.ndarray
    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    spacing: tuple


class ShellSlices(Sequence):
    """Per slice z, the (x, y) voxel indices of its shell voxels, in raster order (y, then x).

    ``shell.slices[z]`` is an (n_z, 2) view of :attr:`xy`; :attr:`offsets` has ``nz + 1``
    entries and slice z is ``xy[offsets[z]:offsets[z + 1]]``.
    """

    def __init__(self, offsets: np.ndarray, xy: np.ndarray):
        self.offsets = offsets
        self.xy = xy

    def __len__(self):
        return self.offsets.size - 1

    def __getitem__(self, z):
        if isinstance(z, slice):
            return [self[k] for k in range(*z.indices(len(self)))]
        k = range(len(self))[z]  # negative indices and IndexError as for a list
        return self.xy[self.offsets[k] : self.offsets[k + 1]]

    @property
    def counts(self) -> np.ndarray:
        """Shell voxels per slice."""
        return np.diff(self.offsets)

    @property
    def nbytes(self) -> int:
        """Bytes of the compact storage (offsets and pairs)."""
        return self.offsets.nbytes + self.xy.nbytes

    def __repr__(self):
        return f"ShellSlices({len(self)} slices, {self.xy.shape[0]} voxels, {self.xy.dtype} pairs)"


@dataclass(frozen=True, eq=False)
class BinaryShell:
    """Surface voxels of a mask, slice by slice (see the module docstring and :func:`binary_shell`).

    Attributes
    ----------
    kind : str
        ``"paper"`` or ``"surface"``.
    shape : tuple of int
        (nz, ny, nx) of the mask.
    slices : ShellSlices
        The (x, y) of the shell voxels of each slice.
    mask_voxels : int
        Voxels in the mask the shell was made from.
    spacing, origin : tuple of float
        The mask's geometry (mm), VTK order (x, y, z).
    direction : ndarray (3, 3)
        The mask's direction matrix.
    """

    kind: str
    shape: tuple
    slices: ShellSlices
    mask_voxels: int
    spacing: tuple = (1.0, 1.0, 1.0)
    origin: tuple = (0.0, 0.0, 0.0)
    direction: np.ndarray = None

    @property
    def stats(self) -> ShellStats:
        """Shell, mask and volume voxel counts."""
        return ShellStats(int(self.slices.xy.shape[0]), self.mask_voxels, int(np.prod(self.shape)))

    def voxels(self) -> np.ndarray:
        """(n, 3) int64 voxel indices (x, y, z) of the shell, slice by slice."""
        z = np.repeat(np.arange(len(self.slices)), self.slices.counts)
        return np.column_stack([self.slices.xy.astype(np.int64), z])

    def points(self) -> np.ndarray:
        """(n, 3) world positions (mm) of the shell voxels' centres."""
        return np.asarray(self.origin) + (self.voxels() * self.spacing) @ self._direction().T

    def to_mask(self) -> np.ndarray:
        """The shell as a (nz, ny, nx) bool array."""
        out = np.zeros(self.shape, bool)
        idx = self.voxels()
        out[idx[:, 2], idx[:, 1], idx[:, 0]] = True
        return out

    def to_image(self) -> pv.ImageData:
        """The shell as a uint8 ImageData (point array "shell") with the mask's geometry."""
        nz, ny, nx = self.shape
        image = pv.ImageData(
            dimensions=(nx, ny, nz),
            spacing=self.spacing,
            origin=self.origin,
            direction_matrix=self._direction(),
        )
        image.point_data["shell"] = self.to_mask().view(np.uint8).reshape(-1)
        return image

    def projection(self, direction="z", *, pixel=None) -> Projection:
        """Eq. (7): ``I(u, v) = sum_z P(S(z))``, the shell voxels projected along a direction.

        Parameters
        ----------
        direction : {"x", "y", "z"} (optionally with a sign) or array_like (3,)
            An axis of the volume (the projection is then exact per voxel: ``"z"`` gives the
            (ny, nx) image of shell voxels per column), or a world direction (mm space), for which
            voxel centres are projected orthographically onto the perpendicular plane and counted
            in pixels of size ``pixel``. A sum does not depend on the direction's sign.
        pixel : float, optional
            Pixel size (mm) for a world direction; default the smallest voxel spacing.

        Returns
        -------
        Projection
            Counts per pixel; ``image.sum()`` is the number of shell voxels.

        Examples
        --------
        >>> import numpy as np
        >>> shell = binary_shell(np.ones((3, 2, 2), bool), kind="paper")
        >>> shell.projection("z").image
        array([[1, 1],
               [1, 1]])
        """
        if isinstance(direction, str):
            return self._axis_projection(direction)
        return self._world_projection(direction, pixel)

    def _direction(self):
        return np.eye(3) if self.direction is None else np.asarray(self.direction, float)

    def _axis_projection(self, name):
        axis = _AXES.get(name.lstrip("+-").lower())
        if axis is None or len(name.lstrip("+-")) != 1:
            raise ParameterError(f"projection: direction must be 'x', 'y', 'z' or a 3-vector, got {name!r}")
        keep = [a for a in (2, 1, 0) if a != axis]  # array axes kept, as (u, v) = (fast, slow)
        idx = self.voxels()[:, [2 - a for a in keep]]  # (x, y, z) columns of the kept axes
        size = [self.shape[a] for a in keep]
        image = np.bincount(idx[:, 1] * size[0] + idx[:, 0], minlength=size[0] * size[1])
        matrix = self._direction()
        return Projection(
            image.reshape(size[1], size[0]).astype(np.int64),
            np.asarray(self.origin, float),
            matrix[:, 2 - keep[0]],
            matrix[:, 2 - keep[1]],
            (self.spacing[2 - keep[0]], self.spacing[2 - keep[1]]),
        )

    def _world_projection(self, direction, pixel):
        d = np.asarray(direction, float).reshape(-1)
        if d.size != 3 or not np.all(np.isfinite(d)) or not np.linalg.norm(d):
            raise ParameterError(
                f"projection: direction must be a non-zero finite 3-vector, got {direction!r}"
            )
        pixel = min(self.spacing) if pixel is None else pixel
        if not (np.isfinite(pixel) and pixel > 0):
            raise ParameterError(f"projection: pixel must be a positive number of mm, got {pixel!r}")
        d = d / np.linalg.norm(d)
        u, v = _plane_axes(d, self._direction())
        origin = np.asarray(self.origin, float)
        corners = np.array(list(np.ndindex(2, 2, 2))) * (np.array(self.shape[::-1]) - 1)
        extent = (corners * self.spacing) @ self._direction().T
        lo = np.array([(extent @ u).min(), (extent @ v).min()])
        n = np.floor((np.array([(extent @ u).max(), (extent @ v).max()]) - lo) / pixel).astype(int) + 1
        rel = self.points() - origin
        iu = np.clip(np.rint((rel @ u - lo[0]) / pixel).astype(np.int64), 0, n[0] - 1)
        iv = np.clip(np.rint((rel @ v - lo[1]) / pixel).astype(np.int64), 0, n[1] - 1)
        image = np.bincount(iv * n[0] + iu, minlength=n[0] * n[1]).reshape(n[1], n[0])
        return Projection(image.astype(np.int64), origin + lo[0] * u + lo[1] * v, u, v, (pixel, pixel))

    def __repr__(self):
        s = self.stats
        return (
            f"BinaryShell(kind={self.kind!r}, shape={self.shape}, shell_voxels={s.shell_voxels}, "
            f"mask_voxels={s.mask_voxels}, {self.slices.nbytes} bytes)"
        )


def _plane_axes(d, matrix):
    """Unit vectors u, v with (u, v, d) right-handed; u as close as can be to the image's x axis."""
    for candidate in (matrix[:, 0], matrix[:, 1]):
        u = candidate - (candidate @ d) * d
        if np.linalg.norm(u) > 1e-6:
            u = u / np.linalg.norm(u)
            return u, np.cross(d, u)
    raise ParameterError("projection: the direction is degenerate")  # pragma: no cover


def binary_shell(mask, kind="paper") -> BinaryShell:
    """The slice-based binary shell of a mask.

    Parameters
    ----------
    mask : pyvista.ImageData or ndarray
        The mask: an ImageData (its active point scalars, any name) or a bool/integer array of
        shape (nz, ny, nx); nonzero voxels are inside.
    kind : {"paper", "surface"}
        ``"paper"``: eq. (6), voxels inside whose neighbour at z - 1 is outside (slice 0: all its
        mask voxels, as z = -1 is outside the volume). ``"surface"``: voxels inside with at least
        one of their 6 face neighbours outside (beyond the volume counts as outside).

    Returns
    -------
    BinaryShell
        ``.slices`` (offsets + int16 (x, y) pairs; int32 when the slices are wider than 32767
        voxels), ``.stats``, ``.projection(direction)``, ``.to_mask()``, ``.points()``.

    Raises
    ------
    ParameterError
        If ``kind`` is unknown or ``mask`` is not a 3-D volume.

    Examples
    --------
    >>> import numpy as np
    >>> cube = np.zeros((5, 5, 5), bool); cube[1:4, 1:4, 1:4] = True
    >>> binary_shell(cube, kind="paper").stats
    ShellStats(shell_voxels=9, mask_voxels=27, total_voxels=125)
    >>> binary_shell(cube, kind="surface").stats.shell_voxels
    26
    """
    if kind not in KINDS:
        raise ParameterError(f"binary_shell: kind must be one of {KINDS}, got {kind!r}")
    inside, geometry = _as_mask(mask)
    shell = _lower_face(inside) if kind == "paper" else _boundary(inside)
    z, y, x = np.nonzero(shell)
    dtype = np.int16 if max(inside.shape[1:]) <= np.iinfo(np.int16).max + 1 else np.int32
    offsets = np.zeros(inside.shape[0] + 1, np.int64)
    np.cumsum(np.bincount(z, minlength=inside.shape[0]), out=offsets[1:])
    xy = np.column_stack([x, y]).astype(dtype)
    return BinaryShell(
        kind, inside.shape, ShellSlices(offsets, xy), int(np.count_nonzero(inside)), **geometry
    )


def _as_mask(mask):
    """(bool array (nz, ny, nx), geometry keywords) of an ImageData or array mask."""
    if isinstance(mask, pv.ImageData):
        values = mask.active_scalars
        if values is None:
            raise ParameterError("binary_shell: the mask image has no active point scalars")
        values = np.asarray(values)
        if values.ndim != 1:
            raise ParameterError("binary_shell: the mask's active scalars must have one component")
        nx, ny, nz = mask.dimensions
        geometry = {
            "spacing": tuple(map(float, mask.spacing)),
            "origin": tuple(map(float, mask.origin)),
            "direction": np.asarray(mask.direction_matrix, float),
        }
        return values.reshape(nz, ny, nx) != 0, geometry
    values = np.asarray(mask)
    if values.ndim != 3 or 0 in values.shape:
        raise ParameterError(
            f"binary_shell: need a 3-D mask (nz, ny, nx) or an ImageData, got shape {values.shape}"
        )
    if not (values.dtype == np.bool_ or np.issubdtype(values.dtype, np.number)):
        raise ParameterError(f"binary_shell: the mask must be bool or numbers, got dtype {values.dtype}")
    return (values if values.dtype == np.bool_ else values != 0), {}


def _lower_face(inside):
    """S(z) and not S(z - 1), with z = -1 outside."""
    shell = np.empty_like(inside)
    shell[0] = inside[0]
    np.greater(inside[1:], inside[:-1], out=shell[1:])  # True > False: inside here, outside below
    return shell


def _boundary(inside):
    """Voxels inside with a 6-neighbour outside; beyond the volume is outside."""
    core = np.zeros_like(inside)
    if min(inside.shape) >= 3:
        mid = (slice(1, -1),) * 3
        np.copyto(core[mid], inside[mid])
        for axis in range(3):
            for neighbour in (slice(None, -2), slice(2, None)):
                index = [slice(1, -1)] * 3
                index[axis] = neighbour
                core[mid] &= inside[tuple(index)]
    return inside & ~core
