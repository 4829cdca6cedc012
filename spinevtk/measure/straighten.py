"""The straightened spine: a curved planar reformation along the spinal canal.

The canal's centre line (:mod:`.centreline`) becomes the straight line x = y = 0 of a new grid whose
z is the arc length along it (mm, 0 at the column's inferior end). Each z is the plane across the
line there, with x along the patient's left made perpendicular to the line and y completing a
right-handed frame (posterior for a column running up the body): x left, y posterior, z superior
as in the patient's LPS axes, with the curve taken out.

That frame is the rotation-minimising one of a planar curve (a lordosis, a kyphosis, a coronal
scoliosis curve) and is held to the patient's left-right on a curve in three dimensions, so the
picture never twists. Both maps are exact: a point (x, y, z) of the grid is ``C(z) + x e_x(z) +
y e_y(z)`` in patient mm with C a cubic spline through the line, parametrised by its arc length;
a patient point goes back by solving ``(p - C(s)) . C'(s) = 0`` for s (Newton from the nearest
sample of the line).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Real

import numpy as np
import pyvista as pv
from scipy import ndimage
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from ..errors import ParameterError
from ._input import Grid, label_array, values_of
from .centreline import _sideways, canal_centreline

__all__ = ["StraightenedSpine", "straighten"]

DEFAULT_WIDTH_MM = 100.0
"""Side of the straightened grid's cross-section (mm): a lumbar body and the spinous process."""

_SLAB = 24  # planes resampled at a time (small temporaries)


class _Curve:
    """A centre line as a cubic spline of its arc length, with the frame across it."""

    def __init__(self, points):
        points = np.asarray(points, float)
        seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
        points = points[np.concatenate([[True], seg > 1e-6])]
        if len(points) < 2:
            raise ParameterError("seg_or_levels: the centre line has fewer than 2 distinct points")
        s = np.concatenate([[0.0], np.cumsum(seg[seg > 1e-6])])
        spline = CubicSpline(s, points, bc_type="natural")
        # re-measure the spline's own length so that z is arc length to well under 0.01 mm
        fine = np.linspace(0.0, s[-1], 20 * len(s))
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(spline(fine), axis=0), axis=1))])
        knots = np.interp(np.arange(0.0, arc[-1] - 0.25, 0.5), arc, fine)
        knots = np.append(knots, s[-1])
        lengths = np.interp(knots, fine, arc)
        self.spline = CubicSpline(lengths, spline(knots), bc_type="natural")
        self.length = float(lengths[-1])
        self._samples = np.linspace(0.0, self.length, max(2, int(np.ceil(self.length / 0.5)) + 1))
        self._tree = cKDTree(self.spline(self._samples))

    def frame(self, s):
        """(centre, tangent, x axis, y axis), each (n, 3), at arc lengths s (n,)."""
        s = np.atleast_1d(np.asarray(s, float))
        tangent = self.spline(s, 1)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        lateral, front_back = _sideways(tangent)
        return self.spline(s), tangent, lateral, front_back

    def to_patient(self, xyz):
        c, _, ex, ey = self.frame(xyz[:, 2])
        return c + xyz[:, :1] * ex + xyz[:, 1:2] * ey

    def from_patient(self, points):
        _, nearest = self._tree.query(points)
        s = self._samples[nearest].copy()
        for _ in range(8):
            d = points - self.spline(s)
            velocity = self.spline(s, 1)
            g = (d * velocity).sum(axis=1)
            slope = (d * self.spline(s, 2)).sum(axis=1) - (velocity * velocity).sum(axis=1)
            step = np.where(np.abs(slope) > 1e-9, -g / np.where(slope == 0, 1.0, slope), 0.0)
            s = s + np.clip(step, -2.0, 2.0)
            if np.abs(step).max(initial=0.0) < 1e-7:
                break
        c, _, ex, ey = self.frame(s)
        d = points - c
        return np.column_stack([(d * ex).sum(axis=1), (d * ey).sum(axis=1), s])


@dataclass(frozen=True, eq=False)
class StraightenedSpine:
    """The result of :func:`straighten`.

    Attributes
    ----------
    image : pyvista.ImageData
        The straightened CT: point array ``"HU"`` (float32, active), identity direction; x
        (left-right) and y (front-back) in mm from the canal's centre line, which is x = y = 0
        (the middle of the grid); z the arc length along it in mm, 0 at its inferior end.
    centreline_mm : ndarray (n, 3)
        The canal's centre line in patient mm (LPS), inferior to superior, about 0.5 mm apart.
    length_mm : float
        Its length.
    source : Grid
        The grid of the image it was cut from (:meth:`resample` takes images on it).
    curve : object
        The centre line as a cubic spline of its arc length with the frame across it (what
        :meth:`to_patient` and :meth:`from_patient` evaluate).
    info : dict
        How the line was found (``closed_fraction``, ``coarse_mm``; empty for a given line).
    """

    image: pv.ImageData
    centreline_mm: np.ndarray
    length_mm: float
    source: Grid
    curve: _Curve = field(repr=False)
    info: dict = field(default_factory=dict)

    def to_patient(self, points):
        """Patient mm (LPS) of straightened points.

        Parameters
        ----------
        points : array_like (n, 3) or (3,)
            (x, y, z) in the straightened image's mm: x, y from the centre line, z its arc length.

        Returns
        -------
        ndarray of the same shape, patient mm (LPS).
        """
        p = _points(points, "points")
        return self.curve.to_patient(p.reshape(-1, 3)).reshape(p.shape)

    def from_patient(self, points):
        """Straightened (x, y, z) mm of patient points (LPS mm): the inverse of :meth:`to_patient`.

        A point is put on the plane across the centre line that holds it, the one nearest the
        line's nearest sample where planes cross (inside a bend tighter than the point's distance).
        """
        p = _points(points, "points")
        return self.curve.from_patient(p.reshape(-1, 3)).reshape(p.shape)

    def resample(self, other, order=None, cval=None):
        """Carry an image or mask on the source grid onto the straightened grid.

        Parameters
        ----------
        other : pyvista.ImageData or ndarray (nz, ny, nx)
            On the grid of the image that was straightened (labels, a mask, another series
            resampled onto it).
        order : int, optional
            Spline order: by default 0 (nearest) for integer and bool values (labels stay
            labels), 1 (linear) otherwise.
        cval : float, optional
            Value outside the source (default 0; -1024 for the HU image itself).

        Returns
        -------
        pyvista.ImageData
            On :attr:`image`'s grid, the array named as ``other``'s (``"values"`` for an array).
        """
        if isinstance(other, pv.ImageData):
            name = other.active_scalars_name or "values"
            if not Grid.of(other, "other").same_as(self.source):
                raise ParameterError("resample: other is not on the grid of the straightened image")
            values = values_of(other, "other")
        else:
            name = "values"
            values = np.asarray(other)
            if values.shape != tuple(self.source.shape):
                raise ParameterError(
                    f"resample: other has shape {values.shape} (z, y, x); the source has {self.source.shape}"
                )
        integer = values.dtype == np.bool_ or np.issubdtype(values.dtype, np.integer)
        if order is None:
            order = 0 if integer else 1
        if order not in (0, 1, 2, 3, 4, 5):
            raise ParameterError(f"resample: order must be 0-5, got {order!r}")
        dtype = values.dtype if (integer and order == 0) else np.float32
        out = _sample(self, values, order, 0.0 if cval is None else float(cval), dtype)
        return _grid_image(self.image, out, name)


def straighten(img, seg_or_levels, *, width_mm=DEFAULT_WIDTH_MM, spacing=None) -> StraightenedSpine:
    """Straighten the spine along its canal: a curved planar reformation.

    Parameters
    ----------
    img : pyvista.ImageData
        The CT in HU (LPS mm; any direction matrix: flipped, prone, oblique).
    seg_or_levels : VertebraLevels, Segmentation, ImageData, ndarray
        The spine on the image's grid (levels, a mask, a label map; nonzero = spine), whose canal
        is followed; or an array (n, 3) of centre-line points in patient mm (LPS), inferior first.
    width_mm : float or (float, float)
        Size of the cross-section (left-right, front-back) in mm, centred on the canal.
    spacing : float or (float, float, float), optional
        Voxel size of the straightened grid (x, y, z) in mm; by default the image's smallest.

    Returns
    -------
    StraightenedSpine
        ``.image`` (the canal at x = y = 0, z = arc length), ``.to_patient``,
        ``.from_patient``, ``.resample``.

    Raises
    ------
    ParameterError
        A bad width or spacing, a mask not on the image's grid, an empty mask.

    Examples
    --------
    >>> import spinevtk as sv
    >>> img, truth = sv.data.spine_levels_phantom()
    >>> cpr = sv.straighten(img, truth)
    >>> cpr.image.dimensions[:2]
    (51, 51)
    """
    grid = Grid.of(img)
    hu = values_of(img)
    width = _pair(width_mm, "width_mm")
    step = _spacing(spacing, grid)
    info = {}
    given = isinstance(seg_or_levels, (np.ndarray, list, tuple)) and np.ndim(seg_or_levels) == 2
    if given and np.shape(seg_or_levels)[1] == 3:
        points = np.asarray(seg_or_levels, float)
        if len(points) < 2 or not np.all(np.isfinite(points)):
            raise ParameterError("seg_or_levels: a centre line needs 2 or more finite points (n, 3) mm")
    else:
        labels, _ = label_array(seg_or_levels, grid, "seg_or_levels")
        points, info = canal_centreline(labels != 0, grid)
    curve = _Curve(points)
    counts = [2 * int(round(w / (2 * s))) + 1 for w, s in zip(width, step[:2])]
    nz = int(np.floor(curve.length / step[2] + 1e-9)) + 1
    image = pv.ImageData(
        dimensions=(counts[0], counts[1], nz),
        spacing=step,
        origin=(-(counts[0] - 1) / 2 * step[0], -(counts[1] - 1) / 2 * step[1], 0.0),
    )
    result = StraightenedSpine(
        image,
        curve.spline(np.linspace(0, curve.length, max(2, int(curve.length / 0.5) + 1))),
        curve.length,
        grid,
        curve,
        info,
    )
    cval = (
        -1024.0 if np.issubdtype(hu.dtype, np.signedinteger) or np.issubdtype(hu.dtype, np.floating) else 0.0
    )
    image.point_data["HU"] = _sample(result, hu, 1, cval, np.float32).reshape(-1)
    image.set_active_scalars("HU")
    return result


def _sample(result, values, order, cval, dtype):
    """The source's values at every point of the straightened grid, (nz, ny, nx)."""
    nx, ny, nz = result.image.dimensions
    sx, sy, sz = result.image.spacing
    x = (np.arange(nx) - (nx - 1) / 2) * sx
    y = (np.arange(ny) - (ny - 1) / 2) * sy
    source = result.source
    inverse = np.linalg.inv(source.matrix)
    if order > 1:
        values = ndimage.spline_filter(values.astype(np.float64), order=order)
    out = np.empty((nz, ny, nx), dtype)
    for k0 in range(0, nz, _SLAB):
        s = np.arange(k0, min(nz, k0 + _SLAB)) * sz
        c, _, ex, ey = result.curve.frame(s)
        # index (x, y, z) = inverse @ (c + x ex + y ey - origin), linear in x and y
        base = (c - source.origin) @ inverse.T
        ax, ay = ex @ inverse.T, ey @ inverse.T
        coords = (
            base[:, None, None, :]
            + y[None, :, None, None] * ay[:, None, None, :]
            + x[None, None, :, None] * ax[:, None, None, :]
        )
        zyx = np.moveaxis(coords[..., ::-1], -1, 0)
        out[k0 : k0 + len(s)] = ndimage.map_coordinates(
            values, zyx, order=order, cval=cval, prefilter=False, output=dtype
        )
    return out


def _grid_image(template, values, name):
    out = pv.ImageData(dimensions=template.dimensions, spacing=template.spacing, origin=template.origin)
    out.point_data[name] = values.reshape(-1)
    out.set_active_scalars(name)
    return out


def _points(points, name):
    p = np.asarray(points, dtype=float)
    if p.shape[-1:] != (3,) or p.ndim > 2 or not np.all(np.isfinite(p)):
        raise ParameterError(f"{name}: need finite (x, y, z) mm as (3,) or (n, 3), got shape {p.shape}")
    return p


def _pair(value, name):
    if isinstance(value, Real):
        value = (value, value)
    try:
        pair = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        pair = ()
    if len(pair) != 2 or not all(np.isfinite(v) and 5.0 <= v <= 1000.0 for v in pair):
        raise ParameterError(
            f"{name}: need a width (or left-right, front-back widths) of 5-1000 mm, got {value!r}"
        )
    return pair


def _spacing(value, grid):
    if value is None:
        return (min(grid.spacing),) * 3
    if isinstance(value, Real):
        value = (value,) * 3
    try:
        step = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        step = ()
    if len(step) != 3 or not all(np.isfinite(v) and 0.05 <= v <= 20.0 for v in step):
        raise ParameterError(f"spacing: need 1 or 3 voxel sizes of 0.05-20 mm, got {value!r}")
    return step
