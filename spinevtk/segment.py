"""Spine segmentation: the paper's pipeline (sections IV.B / V.B, eqs. 3-5 and 13-15) and a bone one.

Two methods share one result type, :class:`Segmentation`:

``method="paper"``
    Exactly the paper: normalise to 0..255 (eq. 2), Otsu threshold on the normalised volume
    (:func:`skimage.filters.threshold_otsu`), ``V >= tau`` (eq. 3), the largest connected
    component (eq. 4), then a binary opening and a binary closing with a 3x3x3 box (eq. 5). On a
    body CT, Otsu separates air from tissue, so the largest component is the patient's body, not
    the spine; it is kept because it is what the paper specifies.

``method="bone"``
    What a radiologist calls the spine: bone voxels (a fixed HU floor refined by Otsu, see
    :func:`segment_spine`), the CT table and the bones that are not the vertebral column rejected,
    the paper's morphology, and the holes inside the bone filled.

The voxel-for-voxel contract of ``method="paper"`` is with the plain scipy/scikit-image pipeline
``normalize -> V > threshold_otsu(V) -> label -> largest -> binary_opening -> binary_closing``,
with the components of :func:`scipy.ndimage.label` (6-connected; ties between largest components
go to the first in raster order) and the closing computed on the mask padded with one layer of
background (see Notes of :func:`segment_spine`). The implementation gets there faster without changing a voxel: the
histogram replaces the normalised volume, connected components are found on runs of voxels, and
the morphology is done on the component's bounding box with separable 1-D passes.
"""

from __future__ import annotations

import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import partial
from numbers import Integral, Real
from typing import NamedTuple

import numpy as np
import pyvista as pv
from scipy import ndimage, sparse
from scipy.sparse import csgraph
from skimage.filters import threshold_otsu
from vtkmodules.vtkFiltersGeneral import vtkDiscreteFlyingEdges3D

from .errors import ParameterError, SpinevtkWarning
from .intensity import normalize

__all__ = ["segment_spine", "mask_to_surface", "dice", "Segmentation", "Threshold", "METHODS"]

METHODS = ("paper", "bone")

BONE_FLOOR_HU = 150.0
"""Default lower bone threshold (HU): above soft tissue, discs and blood (<= ~100 HU) by more than
2.5 sigma of typical CT noise, below cancellous bone (~150-300 HU)."""

AIR_HU = -500.0
"""Air/tissue level (HU) used by ``method="bone"`` to find the patient's body."""

_FINE_MM = 1.5  # axes with a spacing up to this get 3 voxels in the bone method's element
_SMALL_INTS = (np.dtype(np.int8), np.dtype(np.uint8), np.dtype(np.int16), np.dtype(np.uint16))
_MAX_RUN_FRACTION = 1 / 24  # above this many runs per voxel, scipy's labelling is faster


class Threshold(NamedTuple):
    """The threshold a segmentation used.

    Attributes
    ----------
    hu : float
        Voxels with a value >= ``hu`` (input units, HU for CT) passed the threshold. For
        ``method="paper"`` this is the smallest input level whose normalised value reaches
        ``normalized``; for ``method="bone"`` it is the dense-bone threshold.
    normalized : float
        The same level on the 0..255 scale of eq. (2). For "paper" it is eq. (3)'s tau: the
        lowest level of Otsu's upper class, i.e. ``skimage.filters.threshold_otsu`` of the
        normalised volume plus one (skimage returns the top of the lower class and takes
        ``V > t`` as foreground; ``V >= t`` would put the threshold's own level in the upper
        class, and on a two-valued image select everything).
    low_hu : float or None
        ``method="bone"`` only: the bone floor (HU); bone at or above it is kept where it is
        not the partial-volume rim of denser bone.
    """

    hu: float
    normalized: float
    low_hu: float | None = None


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Result of :func:`segment_spine`.

    Attributes
    ----------
    mask : pyvista.ImageData
        Point array ``"mask"`` (uint8, 0/1, active scalars) with the input's dimensions,
        spacing, origin and direction matrix.
    method : str
        ``"paper"`` or ``"bone"``.
    threshold : Threshold
        The threshold in HU and on the normalised 0..255 scale.
    components : int
        Connected components after thresholding ("paper") or after the opening ("bone").
    kept : int
        How many of them are in the mask (1 for "paper"; the column's pieces for "bone").
    timings : dict of str to float
        Seconds per step, in order, and ``"total"``.
    warnings : list of str
        What was repaired or odd (also issued as :class:`~spinevtk.errors.SpinevtkWarning`).
    parameters : dict
        The options in effect (connectivity, structuring element shape, hole filling, ...).
    """

    mask: pv.ImageData
    method: str
    threshold: Threshold
    components: int
    kept: int
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    parameters: dict = field(default_factory=dict)

    @property
    def array(self) -> np.ndarray:
        """The mask as a (nz, ny, nx) uint8 view."""
        nx, ny, nz = self.mask.dimensions
        return np.asarray(self.mask.point_data["mask"]).reshape(nz, ny, nx)

    @property
    def voxels(self) -> int:
        """Number of voxels in the mask."""
        return int(np.count_nonzero(self.array))

    @property
    def empty(self) -> bool:
        """True when the mask holds no voxel."""
        return self.voxels == 0

    def __repr__(self):
        return (f"Segmentation(method={self.method!r}, voxels={self.voxels}, threshold={self.threshold}, "
                f"components={self.components}, kept={self.kept}, "
                f"total={self.timings.get('total', float('nan')):.3f} s, warnings={len(self.warnings)})")


# --------------------------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------------------------
def segment_spine(img, method="bone", *, connectivity=1, structure=None, roi=None, threshold=None,
                  fill_holes=None) -> Segmentation:
    """Segment the spine of a CT volume.

    Parameters
    ----------
    img : pyvista.ImageData or ndarray
        The volume in HU (active point scalars of an ImageData, as from
        :func:`~spinevtk.read_dicom`), or an array of shape (nz, ny, nx) (then spacing 1 mm,
        origin 0, identity direction). Any real dtype. NaN and +-inf voxels are left out of the
        histogram and never pass the threshold; like any other one-voxel hole, the closing or
        the hole filling may still cover them.
    method : {"bone", "paper"}
        ``"bone"`` (default): the vertebral column. ``"paper"``: the paper's pipeline exactly
        (on a body CT this is the body; see the module docstring).
    connectivity : {1, 2, 3}
        Neighbourhood of the connected components, as in :func:`scipy.ndimage.generate_binary_structure`
        (1: 6 faces, the default of :func:`scipy.ndimage.label`; 2: 18; 3: 26).
    structure : array_like of bool, optional
        3-D structuring element of the opening and closing, array order (z, y, x). Default for
        "paper": ``np.ones((3, 3, 3))`` (eq. 5). Default for "bone": 3 voxels along each axis
        whose spacing is at most 1.5 mm and 1 voxel along coarser axes, so the element stays
        about 2-4.5 mm wide on thick-slice CT instead of 9 mm along z.
    roi : tuple of 3 slices, or bool array / ImageData of the image's shape, optional
        Region of interest: (z, y, x) index slices, or a mask (nonzero = inside). Only voxels
        inside it are thresholded (the histogram, eq. 2's range and Otsu use only them) and
        only they can be in the mask.
    threshold : float or (float, float), optional
        ``method="bone"`` only, in HU. A number: a plain threshold (floor = dense-bone level).
        A pair (floor, dense): both levels. Default: the floor is 150 HU and the dense level is
        Otsu's threshold on the voxels at or above it.
    fill_holes : bool, optional
        Fill the cavities of the mask (3-D, the volume's faces count as outside, as in
        :func:`scipy.ndimage.binary_fill_holes`). Default True for "bone", False for "paper".

    Returns
    -------
    Segmentation
        The mask (uint8 ImageData with the input's geometry), threshold, component counts,
        per-step timings and warnings. An empty result (a warning says why) is returned for a
        constant volume, a volume without finite values, or when nothing survives a step.

    Raises
    ------
    ParameterError
        If an argument is not one of the documented values (the message names it).

    Notes
    -----
    *Bone threshold.* Voxels at or above the floor (150 HU) are bone; at the edge of dense
    cortical bone, blur makes a rim of voxels outside the bone cross the floor, so where a voxel
    is below the dense level it must also have all its in-plane neighbours at or above the floor
    (an erosion of the floor mask by the default element's in-plane part). The dense level
    (Otsu on the voxels >= the floor) lands halfway between soft tissue and cortical bone,
    where a blurred edge crosses the true surface.

    *Choosing the column.* The body is the largest component of the voxels above -500 HU
    (on a coarse grid); components whose centre lies outside it (the CT table, across its air
    gap) are dropped, and so are wide flat ones (a table touching the body). The column is the
    components that straddle the body's left-right midline in its posterior half (in LPS
    patient coordinates: x left, y posterior), together with those whose centre lies inside the
    in-plane box of these (detached processes). Ribs, the iliac wings and the sternum are
    lateral or anterior, so they are not chosen; bones fused to the column at the threshold
    (ribs at their joints) are kept.

    *Borders.* The opening treats voxels outside the volume as background (scipy's default).
    The closing is computed on the mask padded with background as wide as the element's radius,
    so it never removes voxels (closing is extensive); scipy's ``binary_closing`` without
    padding erodes the mask where it touches the volume's border (for a body CT, the first and
    last slices of the body), which is an artefact of the array's end, not of the anatomy.

    Examples
    --------
    >>> from spinevtk.data import spine_phantom
    >>> from spinevtk.segment import segment_spine, dice
    >>> img, truth = spine_phantom((12, 128, 128), spacing=(3.0, 3.0, 3.0))
    >>> seg = segment_spine(img)
    >>> seg.mask.dimensions == img.dimensions
    True
    >>> dice(seg.mask, truth) > 0.9
    True
    """
    timer, log = _Timer(), []
    with timer.step("input"):
        method = _check_method(method)
        vol = _Volume.from_input(img)
        values, inside, offset = _apply_roi(vol, roi)
        opts, notes = _Options.check(method, vol, values.shape, connectivity, structure, threshold,
                                     fill_holes)
    for note in notes:
        _warn(log, note)
    if method == "paper":
        mask_box, thr, ncomp, kept = _paper(values, inside, opts, timer, log)
    else:
        mask_box, thr, ncomp, kept = _bone(values, inside, vol, offset, opts, timer, log)
    with timer.step("output"):
        mask = _output(vol, mask_box, offset)
    timer.times["total"] = sum(timer.times.values())
    return Segmentation(mask=mask, method=method, threshold=thr, components=ncomp, kept=kept,
                        timings=timer.times, warnings=log, parameters=opts.as_dict())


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
        warnings.warn(f"mask_to_surface: no voxel has the label {value}; the surface is empty",
                      SpinevtkWarning, stacklevel=2)
        return pv.PolyData()
    padded = pv.ImageData(dimensions=tuple(n + 2 for n in mask.dimensions), spacing=mask.spacing,
                          origin=vol.world(np.array([[-1.0, -1.0, -1.0]]))[0],
                          direction_matrix=mask.direction_matrix)
    padded.point_data["labels"] = np.pad(labels.view(np.uint8), 1).ravel()
    flying = vtkDiscreteFlyingEdges3D()
    flying.SetInputData(padded)
    flying.SetValue(0, 1)
    flying.ComputeNormalsOn()
    flying.Update()
    return pv.wrap(flying.GetOutput())


def dice(a, b) -> float:
    """Dice coefficient ``2 |A & B| / (|A| + |B|)`` of two masks (1.0 when both are empty).

    Parameters
    ----------
    a, b : pyvista.ImageData, Segmentation or ndarray
        Masks of the same number of voxels (nonzero = inside).

    Examples
    --------
    >>> import numpy as np
    >>> dice(np.array([1, 1, 0, 0]), np.array([1, 0, 0, 0]))
    0.6666666666666666
    """
    x, y = _flat_mask(a), _flat_mask(b)
    if x.size != y.size:
        raise ParameterError(f"dice: the masks have {x.size} and {y.size} voxels")
    total = int(np.count_nonzero(x)) + int(np.count_nonzero(y))
    return 1.0 if total == 0 else 2.0 * int(np.count_nonzero(x & y)) / total


# --------------------------------------------------------------------------------------------
# Input, options, output
# --------------------------------------------------------------------------------------------
class _Timer:
    def __init__(self):
        self.times = {}

    @contextmanager
    def step(self, name):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - start


def _warn(log, message):
    log.append(message)
    warnings.warn(message, SpinevtkWarning, stacklevel=4)


@dataclass(frozen=True)
class _Volume:
    """The input's values as a (nz, ny, nx) array and its geometry."""

    values: np.ndarray
    spacing: tuple
    origin: tuple
    direction: np.ndarray

    @classmethod
    def from_input(cls, img, name="img"):
        if isinstance(img, pv.ImageData):
            scalars = img.active_scalars
            if scalars is None:
                raise ParameterError(f"{name}: the image has no active point scalars")
            scalars = np.asarray(scalars)
            if scalars.ndim != 1:
                raise ParameterError(f"{name}: the active scalars have {scalars.shape[1]} components, need 1")
            nx, ny, nz = img.dimensions
            return cls(_check_dtype(scalars, name).reshape(nz, ny, nx), tuple(map(float, img.spacing)),
                       tuple(map(float, img.origin)), np.asarray(img.direction_matrix, dtype=float))
        values = np.asarray(img)
        if values.ndim != 3 or 0 in values.shape:
            raise ParameterError(f"{name}: need a 3-D array (nz, ny, nx) or a pyvista.ImageData, "
                                 f"got shape {values.shape}")
        return cls(_check_dtype(values, name), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), np.eye(3))

    @property
    def shape(self):
        return self.values.shape

    def world(self, xyz):
        """World mm of (n, 3) voxel indices given as (x, y, z)."""
        return np.asarray(self.origin) + (np.asarray(xyz, float) * self.spacing) @ self.direction.T


def _check_dtype(values, name):
    if values.dtype == np.bool_:
        return values.view(np.uint8)
    if not (np.issubdtype(values.dtype, np.integer) or np.issubdtype(values.dtype, np.floating)):
        raise ParameterError(f"{name}: needs real numbers, got dtype {values.dtype}")
    return values


def _check_method(method):
    if method not in METHODS:
        raise ParameterError(f"segment_spine: method must be one of {METHODS}, got {method!r}")
    return method


@dataclass(frozen=True)
class _Options:
    connectivity: int
    structure: np.ndarray
    threshold: tuple | None
    fill_holes: bool
    halo: tuple  # element of the bone method's rim erosion: the in-plane part of its default

    @classmethod
    def check(cls, method, vol, shape, connectivity, structure, threshold, fill_holes):
        """(options, notes to warn about)."""
        if not (isinstance(connectivity, Integral) and not isinstance(connectivity, bool)
                and 1 <= connectivity <= 3):
            raise ParameterError(f"segment_spine: connectivity must be 1, 2 or 3, got {connectivity!r}")
        if fill_holes is None:
            fill_holes = method == "bone"
        elif not isinstance(fill_holes, (bool, np.bool_)):
            raise ParameterError(f"segment_spine: fill_holes must be True, False or None, got {fill_holes!r}")
        levels = _check_threshold(method, threshold)
        bone = _bone_element(vol.spacing, shape)
        notes = []
        if structure is not None:
            element = _check_structure(structure)
        elif method == "paper":
            element = np.ones((3, 3, 3), bool)
        else:
            element = bone
            fine = _bone_element(vol.spacing, (3, 3, 3))
            notes = [f"the volume is {n} voxel{'s' if n > 1 else ''} thick along {axis}; the structuring "
                     f"element is 1 voxel along it" for axis, n, k, j in
                     zip("zyx", shape, element.shape, fine.shape) if k < j]
        return cls(int(connectivity), element, levels, bool(fill_holes), (1,) + bone.shape[1:]), notes

    def as_dict(self):
        return {"connectivity": self.connectivity, "structure_shape": self.structure.shape,
                "structure_is_box": bool(self.structure.all()), "threshold": self.threshold,
                "fill_holes": self.fill_holes}


def _bone_element(spacing, shape):
    """3 voxels along axes of spacing <= 1.5 mm and at least 3 voxels, else 1; (z, y, x)."""
    sx, sy, sz = spacing
    return np.ones(tuple(3 if s <= _FINE_MM and n >= 3 else 1 for s, n in zip((sz, sy, sx), shape)), bool)


def _check_structure(structure):
    element = np.asarray(structure)
    if element.ndim != 3 or 0 in element.shape or not element.any():
        raise ParameterError("segment_spine: structure must be a 3-D array (z, y, x) with at least one "
                             f"True voxel, got shape {element.shape}")
    if any(n % 2 == 0 for n in element.shape):
        raise ParameterError(f"segment_spine: structure needs an odd size along each axis (a centre voxel), "
                             f"got shape {element.shape}")
    return element.astype(bool)


def _check_threshold(method, threshold):
    if threshold is None:
        return None
    if method == "paper":
        raise ParameterError("segment_spine: threshold is for method='bone'; method='paper' uses Otsu (eq. 3)")
    pair = (threshold, threshold) if isinstance(threshold, Real) else tuple(np.ravel(threshold))
    if len(pair) != 2 or not all(isinstance(v, Real) and np.isfinite(v) for v in pair) or pair[0] > pair[1]:
        raise ParameterError("segment_spine: threshold must be a finite number of HU or a pair "
                             f"(floor, dense) with floor <= dense, got {threshold!r}")
    return float(pair[0]), float(pair[1])


def _apply_roi(vol, roi):
    """(values, inside, offset): the ROI's bounding box of the volume, a mask in it or None."""
    shape = vol.shape
    if roi is None:
        return vol.values, None, (0, 0, 0)
    if isinstance(roi, tuple) and len(roi) == 3 and all(isinstance(s, slice) for s in roi):
        box = []
        for s, n in zip(roi, shape):
            start, stop, step = s.indices(n)
            if step != 1 or stop <= start:
                raise ParameterError(f"segment_spine: roi slices need step 1 and at least one voxel, got {roi!r}")
            box.append(slice(start, stop))
        return vol.values[tuple(box)], None, tuple(s.start for s in box)
    inside = _Volume.from_input(roi, name="roi").values if isinstance(roi, pv.ImageData) else np.asarray(roi)
    if inside.shape != shape:
        raise ParameterError(f"segment_spine: roi mask has shape {inside.shape}, the image {shape}")
    inside = inside != 0
    box = _bbox(inside)
    if box is None:
        raise ParameterError("segment_spine: roi mask is empty")
    return vol.values[box], inside[box], tuple(s.start for s in box)


def _bbox(mask):
    """Slices of the bounding box of a bool array, or None when it is empty."""
    box = []
    for axis in range(mask.ndim):
        hit = np.flatnonzero(mask.any(axis=tuple(a for a in range(mask.ndim) if a != axis)))
        if hit.size == 0:
            return None
        box.append(slice(int(hit[0]), int(hit[-1]) + 1))
    return tuple(box)


def _output(vol, box_mask, offset):
    """Full-size uint8 ImageData with the input's geometry; box_mask = (slices, bool array) or None."""
    nz, ny, nx = vol.shape
    out = np.zeros(vol.shape, np.uint8)
    if box_mask is not None:
        box, piece = box_mask
        box = tuple(slice(s.start + o, s.stop + o) for s, o in zip(box, offset))
        out[box] = piece
    image = pv.ImageData(dimensions=(nx, ny, nz), spacing=vol.spacing, origin=vol.origin,
                         direction_matrix=vol.direction)
    image.point_data["mask"] = out.reshape(-1)
    image.set_active_scalars("mask")
    return image


def _flat_mask(a):
    if isinstance(a, Segmentation):
        a = a.mask
    if isinstance(a, pv.ImageData):
        a = a.active_scalars
        if a is None:
            raise ParameterError("dice: the image has no active point scalars")
    return np.asarray(a).reshape(-1) != 0


def _empty(log, why, thr):
    _warn(log, why)
    return None, thr, 0, 0


# --------------------------------------------------------------------------------------------
# Slabs, histograms and thresholds
# --------------------------------------------------------------------------------------------
def _slabs(values, inside):
    """(z0, values slab, inside slab or None) over slabs of about 4 M voxels: small temporaries."""
    nz, ny, nx = values.shape
    step = max(1, (1 << 22) // (ny * nx))
    for z0 in range(0, nz, step):
        yield z0, values[z0:z0 + step], None if inside is None else inside[z0:z0 + step]


@dataclass(frozen=True)
class _Histogram:
    """Counts of the finite values: ``counts[i]`` voxels at ``levels[i]`` (ascending)."""

    levels: np.ndarray
    counts: np.ndarray

    def upper_class(self):
        """First level of Otsu's upper class, or None with fewer than two distinct values.

        :func:`skimage.filters.threshold_otsu` returns the top of the lower class (its
        foreground is ``image > threshold``); eq. (3) reads ``V >= tau``, so tau is the next level.
        """
        used = np.flatnonzero(self.counts)
        if used.size < 2:
            return None
        levels, counts = self.levels[used[0]:used[-1] + 1], self.counts[used[0]:used[-1] + 1]
        top = threshold_otsu(hist=(counts, levels))
        return levels[np.searchsorted(levels, top) + 1]


def _small_int_histogram(values, inside):
    """Histogram over every level of an 8/16-bit integer dtype, slab by slab."""
    info = np.iinfo(values.dtype)
    unsigned = np.dtype(f"u{values.itemsize}")
    counts = np.zeros(1 << (8 * values.itemsize), np.int64)
    for _, chunk, keep in _slabs(values, inside):
        chunk = np.ascontiguousarray(chunk if keep is None else chunk[keep])
        counts += np.bincount(chunk.view(unsigned).ravel(), minlength=counts.size)
    if info.min < 0:  # the unsigned view puts the negative values in the upper half
        counts = np.roll(counts, -(counts.size // 2))
    return _Histogram(np.arange(info.min, info.max + 1), counts)


def _finite_range(values, inside):
    """(min, max, number of NaN/inf voxels) of the finite values; min is None when there are none."""
    low, high, bad = np.inf, -np.inf, 0
    for _, chunk, keep in _slabs(values, inside):
        flat = chunk.reshape(-1) if keep is None else chunk[keep]
        if np.issubdtype(flat.dtype, np.floating):
            finite = np.isfinite(flat)
            if not finite.all():
                bad += flat.size - int(np.count_nonzero(finite))
                flat = flat[finite]
        if flat.size:
            low, high = min(low, float(flat.min())), max(high, float(flat.max()))
    return (None, None, bad) if low > high else (low, high, bad)


def _finite(chunk):
    return np.isfinite(chunk) if np.issubdtype(chunk.dtype, np.floating) else np.ones(chunk.shape, bool)


def _paper_threshold(values, inside, log):
    """(predicate on a slab, Threshold, None) or (None, Threshold, why the mask is empty)."""
    hist, low, high, empty = _value_range(values, inside, log)
    if empty:
        return None, _nan_threshold(), empty
    if values.dtype in _SMALL_INTS:
        table = normalize(hist.levels.astype(values.dtype), vmin=low, vmax=high)
        norm = np.bincount(table, weights=hist.counts, minlength=256).astype(np.int64)
        tau = _Histogram(np.arange(256), norm).upper_class()
        level = hist.levels[np.flatnonzero(table >= tau)[0]]
        return (lambda chunk: chunk >= level), Threshold(float(level), float(tau)), None
    norm = np.zeros(256, np.int64)
    for _, chunk, keep in _slabs(values, inside):
        finite = _finite(chunk) if keep is None else _finite(chunk) & keep
        norm += np.bincount(normalize(chunk, vmin=low, vmax=high)[finite], minlength=256)
    tau = _Histogram(np.arange(256), norm).upper_class()
    level = low + (float(tau) - 0.5) * (high - low) / 255.0  # where rounding reaches tau
    return ((lambda chunk: (normalize(chunk, vmin=low, vmax=high) >= tau) & _finite(chunk)),
            Threshold(level, float(tau)), None)


def _value_range(values, inside, log):
    """(histogram for small integer types or None, low, high, why the mask must be empty or None)."""
    hist = None
    if values.dtype in _SMALL_INTS:
        hist = _small_int_histogram(values, inside)
        used = np.flatnonzero(hist.counts)
        low, high = float(hist.levels[used[0]]), float(hist.levels[used[-1]])
    else:
        low, high, bad = _finite_range(values, inside)
        if bad:
            _warn(log, f"{bad} NaN/inf voxels are left out of the histogram and the threshold")
        if low is None:
            return None, None, None, "no finite voxel; the mask is empty"
    if high <= low:
        return hist, low, high, _constant_message(low)
    return hist, low, high, None


def _nan_threshold():
    return Threshold(float("nan"), float("nan"))


def _constant_message(value):
    return f"the volume is constant ({value:g}); there is nothing to separate and the mask is empty"


def _bone_levels(values, inside, opts, log):
    """((floor, dense, vmin, vmax) in HU, why the mask is empty or None)."""
    floor = BONE_FLOOR_HU if opts.threshold is None else opts.threshold[0]
    hist, low, high, empty = _value_range(values, inside, log)
    if empty:
        return None, empty
    if high < floor:
        return (floor, max(floor, opts.threshold[1] if opts.threshold else floor), low, high), \
            f"no voxel reaches the bone floor of {floor:g} HU; the mask is empty"
    if opts.threshold is not None:
        dense = opts.threshold[1]
    else:
        bone = hist if hist is not None else _float_bone_histogram(values, inside, floor, high)
        upper = _Histogram(bone.levels[bone.levels >= floor], bone.counts[bone.levels >= floor]).upper_class()
        dense = floor if upper is None else float(upper)
    return (float(floor), float(dense), low, high), None


def _float_bone_histogram(values, inside, floor, high):
    """Bins of 1 HU from the floor up (at most 4096), labelled by their left edge."""
    nbins = int(min(4096, np.floor(high - floor) + 1))
    top = floor + nbins if nbins < 4096 else high
    counts = np.zeros(nbins, np.int64)
    for _, chunk, keep in _slabs(values, inside):
        sel = chunk >= floor
        if keep is not None:
            sel &= keep
        counts += np.histogram(chunk[sel], bins=nbins, range=(floor, top))[0]
    return _Histogram(np.linspace(floor, top, nbins + 1)[:-1], counts)


# --------------------------------------------------------------------------------------------
# Connected components on runs of voxels
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Runs:
    """Maximal runs of True voxels along x in an array of ``shape``, in raster order.

    ``row`` is z * ny + y; ``x0``/``x1`` are the first and one-past-last x. After :meth:`link`,
    ``comp`` numbers the connected components in the raster order of their first voxel, as
    :func:`scipy.ndimage.label` numbers its labels.
    """

    shape: tuple
    row: np.ndarray
    x0: np.ndarray
    x1: np.ndarray
    comp: np.ndarray | None = None
    count: int = 0

    @classmethod
    def of(cls, mask):
        return cls.from_bounds(*_run_bounds(mask), mask.shape)

    @classmethod
    def from_slabs(cls, values, inside, predicate):
        """Runs of ``predicate(slab) & inside`` without a full-size temporary."""
        nz, ny, nx = values.shape
        starts, ends = [], []
        for z0, chunk, keep in _slabs(values, inside):
            mask = predicate(chunk)
            if keep is not None:
                mask &= keep
            s, e = _run_bounds(mask)
            starts.append(s + z0 * ny * nx)
            ends.append(e + z0 * ny * nx)
        return cls.from_bounds(np.concatenate(starts), np.concatenate(ends), values.shape)

    @classmethod
    def from_bounds(cls, starts, ends, shape):
        row = starts // shape[-1]
        return cls(tuple(shape), row, starts - row * shape[-1], ends - row * shape[-1])

    @property
    def size(self):
        return self.row.size

    @property
    def length(self):
        return self.x1 - self.x0

    @property
    def starts(self):
        return self.row * self.shape[-1] + self.x0

    def link(self, connectivity):
        """The same runs with their connected components."""
        if self.size > _MAX_RUN_FRACTION * np.prod(self.shape):
            mask = _fill_spans(self.starts, self.starts + self.length, int(np.prod(self.shape)))
            labels, count = ndimage.label(mask.reshape(self.shape),
                                          ndimage.generate_binary_structure(3, connectivity))
            return replace(self, comp=labels.reshape(-1)[self.starts] - 1, count=int(count))
        count, comp = _link_runs(self.row, self.x0, self.x1, self.shape, connectivity)
        return replace(self, comp=comp, count=count)

    def sizes(self):
        return np.bincount(self.comp, weights=self.length, minlength=self.count).astype(np.int64)

    def stats(self):
        """Per component: voxels, centroid (x, y, z) and index bounding box (lo, hi) as (x, y, z)."""
        z, y = np.divmod(self.row, self.shape[1])
        n = self.length.astype(float)
        size = np.bincount(self.comp, weights=n, minlength=self.count)
        centre = np.column_stack([np.bincount(self.comp, weights=n * c, minlength=self.count) / size
                                  for c in ((self.x0 + self.x1 - 1) / 2, y, z)])
        lo = np.full((self.count, 3), np.iinfo(np.int64).max)
        hi = np.full((self.count, 3), -1)
        for k, (first, last) in enumerate(((self.x0, self.x1 - 1), (y, y), (z, z))):
            np.minimum.at(lo[:, k], self.comp, first)
            np.maximum.at(hi[:, k], self.comp, last)
        return size.astype(np.int64), centre, lo, hi

    def paint(self, keep, pad):
        """(box, bool array of the box padded by ``pad``) holding the runs of the kept components."""
        sel = slice(None) if keep is None else keep[self.comp]
        row, x0, x1 = self.row[sel], self.x0[sel], self.x1[sel]
        z, y = np.divmod(row, self.shape[1])
        lo = np.array([z.min(), y.min(), x0.min()])
        hi = np.array([z.max() + 1, y.max() + 1, x1.max()])
        shape = tuple(int(h - l + 2 * p) for l, h, p in zip(lo, hi, pad))
        start = ((z - lo[0] + pad[0]) * shape[1] + (y - lo[1] + pad[1])) * shape[2] + (x0 - lo[2] + pad[2])
        work = _fill_spans(start, start + (x1 - x0), int(np.prod(shape))).reshape(shape)
        return tuple(slice(int(l), int(h)) for l, h in zip(lo, hi)), work


def _run_bounds(mask):
    """Flat start and end (exclusive) of the runs of True along the last axis."""
    nx = mask.shape[-1]
    flat = mask.reshape(-1).view(np.int8)
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    rising = flat[change].astype(bool)
    starts, ends = change[rising], change[~rising]
    if flat[0]:
        starts = np.r_[0, starts]
    if flat[-1]:
        ends = np.r_[ends, flat.size]
    rows = mask.reshape(-1, nx)
    crossing = (np.flatnonzero(rows[:-1, -1] & rows[1:, 0]) + 1) * nx  # a run wrapping into the next row
    if crossing.size:
        starts, ends = np.sort(np.r_[starts, crossing]), np.sort(np.r_[ends, crossing])
    return starts, ends


def _complement(starts, ends, size, nx):
    """Runs of False of a flat array of ``size`` (rows of ``nx``) whose runs of True are given."""
    gap_start, gap_end = np.r_[0, ends], np.r_[starts, size]
    edges = np.arange(nx, size, nx)
    split = edges[~(_contains(starts, edges) | _contains(ends, edges))]  # a row edge inside a gap cuts it
    gap_start, gap_end = np.sort(np.r_[gap_start, split]), np.sort(np.r_[gap_end, split])
    nonempty = gap_end > gap_start
    return gap_start[nonempty], gap_end[nonempty]


def _contains(sorted_values, queries):
    """Whether each query is one of the sorted values (np.isin, without hashing)."""
    if sorted_values.size == 0:
        return np.zeros(queries.shape, bool)
    pos = np.minimum(np.searchsorted(sorted_values, queries), sorted_values.size - 1)
    return sorted_values[pos] == queries


def _link_runs(row, x0, x1, shape, connectivity):
    """Connected components of runs: runs in neighbouring rows touch if their x ranges overlap."""
    nz, ny, nx = shape
    n = row.size
    if n == 0:
        return 0, np.zeros(0, np.intp)
    width = nx + 2  # keys of different rows never interleave, even with a tolerance of 1
    start_key, end_key = row * width + x0, row * width + (x1 - 1)
    z, y = np.divmod(row, ny)
    src, dst = [np.zeros(0, np.intp)], [np.zeros(0, np.intp)]
    for dz, dy in ((0, 1), (1, -1), (1, 0), (1, 1)):
        steps = abs(dz) + abs(dy)
        if steps > connectivity:
            continue
        tol = 1 if steps < connectivity else 0  # diagonal neighbours along x
        ok = (z + dz < nz) & (y + dy >= 0) & (y + dy < ny)
        target = (row + dz * ny + dy) * width
        lo = np.searchsorted(end_key, target + x0 - tol, side="left")
        hi = np.searchsorted(start_key, target + (x1 - 1) + tol, side="right")
        count = np.where(ok, np.maximum(hi - lo, 0), 0)
        total = int(count.sum())
        if total:
            src.append(np.repeat(np.arange(n), count))
            dst.append(np.repeat(lo - (np.cumsum(count) - count), count) + np.arange(total))
    src, dst = np.concatenate(src), np.concatenate(dst)
    graph = sparse.coo_matrix((np.ones(src.size, np.int8), (src, dst)), shape=(n, n)).tocsr()
    count, comp = csgraph.connected_components(graph, directed=False)
    return int(count), comp  # numbered from node 0 up: the raster order of the first run


def _fill_spans(start, stop, size):
    """Flat bool array of ``size`` with [start, stop) True; spans sorted and disjoint."""
    if start.size == 0:
        return np.zeros(size, bool)
    counts = np.empty(2 * start.size + 1, np.int64)
    counts[0] = start[0]
    counts[1:-1:2] = stop - start
    counts[2:-1:2] = start[1:] - stop[:-1]
    counts[-1] = size - stop[-1]
    pattern = np.zeros(counts.size, bool)
    pattern[1::2] = True
    return np.repeat(pattern, counts)


# --------------------------------------------------------------------------------------------
# Morphology on padded boxes
# --------------------------------------------------------------------------------------------
def _pad_for(element):
    return tuple(max(1, n // 2) for n in element.shape)


def _erode(work, element):
    return _morph(work, element, np.logical_and, ndimage.binary_erosion)


def _dilate(work, element):
    return _morph(work, element, np.logical_or, ndimage.binary_dilation)


def _morph(work, element, op, scipy_op):
    """Erosion/dilation of a padded array (overwritten); outside the array is background.

    A box is 1-D passes of width 3 (one per voxel of radius) on the flat array: with padding at
    least as wide as the radius on every axis, a pass that runs off one row into the next only
    mixes pad voxels, and after r passes that damage has not reached the interior.
    """
    if not element.all():
        return scipy_op(work, element, border_value=0)
    src, dst = work.reshape(-1), np.empty(work.size, bool)
    strides = (work.shape[1] * work.shape[2], work.shape[2], 1)
    for size, step in zip(element.shape, strides):
        for _ in range(size // 2):
            _pass3(src, dst, step, op)
            src, dst = dst, src
    return src.reshape(work.shape)


def _pass3(src, dst, s, op):
    op(src[:-2 * s], src[2 * s:], out=dst[s:-s])
    op(dst[s:-s], src[s:-s], out=dst[s:-s])
    op(src[:s], src[s:2 * s], out=dst[:s])
    op(src[-s:], src[-2 * s:-s], out=dst[-s:])


def _unpad(work, pad):
    return work[tuple(slice(p, n - p) for p, n in zip(pad, work.shape))]


def _fill_cavities(work, pad):
    """scipy's binary_fill_holes of the inside of a padded box (overwritten), on runs of background.

    With the pad cleared to background all round, everything connected to the border is one
    component, the one of the run starting at voxel 0; the other background components are holes.
    """
    for axis, p in enumerate(pad):
        index = [slice(None)] * 3
        index[axis] = np.r_[0:p, work.shape[axis] - p:work.shape[axis]]
        work[tuple(index)] = False
    flat = work.reshape(-1)
    starts, ends = _complement(*_run_bounds(work), flat.size, work.shape[-1])
    background = _Runs.from_bounds(starts, ends, work.shape).link(1)
    hole = background.comp != background.comp[0]
    for a, b in zip(starts[hole].tolist(), ends[hole].tolist()):
        flat[a:b] = True
    return work


# --------------------------------------------------------------------------------------------
# The two methods
# --------------------------------------------------------------------------------------------
def _paper(values, inside, opts, timer, log):
    with timer.step("threshold"):
        predicate, thr, why = _paper_threshold(values, inside, log)
    if predicate is None:
        return _empty(log, why, thr)
    with timer.step("label"):
        runs = _Runs.from_slabs(values, inside, predicate).link(opts.connectivity)
    with timer.step("largest"):
        keep = np.zeros(runs.count, bool)
        keep[np.argmax(runs.sizes())] = True  # ties: the first in raster order, as argmax of bincount
        pad = _pad_for(opts.structure)
        box, work = runs.paint(keep, pad)
    with timer.step("opening"):
        work = _dilate(_erode(work, opts.structure), opts.structure)
    with timer.step("closing"):
        work = _erode(_dilate(work, opts.structure), opts.structure)
    if opts.fill_holes:
        with timer.step("fill"):
            work = _fill_cavities(work, pad)
    piece = _unpad(work, pad)
    if not piece.any():
        return _empty(log, "the opening removed every voxel of the largest component"
                      f"{_thin_note(values.shape, opts.structure)}; the mask is empty", thr)
    return (box, piece), thr, runs.count, 1


def _bone(values, inside, vol, offset, opts, timer, log):
    with timer.step("threshold"):
        levels, why = _bone_levels(values, inside, opts, log)
    thr = _nan_threshold() if levels is None else _bone_threshold(levels)
    if why:
        return _empty(log, why, thr)
    pad = _pad_for(opts.structure)
    with timer.step("core"):
        core = _Runs.from_slabs(values, inside, partial(_bone_core, levels[0], levels[1], opts.halo))
    if core.size == 0:
        return _empty(log, f"no bone left at {levels[0]:g}/{levels[1]:g} HU once the rim of dense bone "
                      "is removed; the mask is empty", thr)
    with timer.step("opening"):
        box, work = core.paint(None, pad)
        opened = _dilate(_erode(work, opts.structure), opts.structure)
    with timer.step("label"):
        runs = _Runs.of(opened).link(opts.connectivity)
    if runs.count == 0:
        return _empty(log, "the opening removed every bone voxel"
                      f"{_thin_note(values.shape, opts.structure)}; the mask is empty", thr)
    corner = tuple(b.start - p for b, p in zip(box, pad))  # of the opened array, in the sub-volume
    with timer.step("select"):
        keep = _select_column(runs, vol, tuple(o + c for o, c in zip(offset, corner)), log)
    with timer.step("closing"):
        sub, work = runs.paint(keep, pad)
        work = _erode(_dilate(work, opts.structure), opts.structure)
    if opts.fill_holes:
        with timer.step("fill"):
            work = _fill_cavities(work, pad)
    whole = tuple(slice(c + s.start, c + s.stop) for c, s in zip(corner, sub))
    piece = _unpad(work, pad)
    if inside is not None:
        piece &= inside[whole]
    return (whole, piece), thr, runs.count, int(np.count_nonzero(keep))


def _thin_note(shape, element):
    thin = [f"{n} voxel{'s' if n > 1 else ''} along {axis}" for axis, n, k in zip("zyx", shape, element.shape)
            if n < k]
    return f" (the volume is {', '.join(thin)}, thinner than the structuring element)" if thin else ""


def _bone_threshold(levels):
    floor, dense, vmin, vmax = levels
    return Threshold(dense, (dense - vmin) / (vmax - vmin) * 255.0 if vmax > vmin else float("nan"), floor)


def _bone_core(floor, dense, halo, chunk):
    """Bone of one slab: dense bone, and floor-level bone off the partial-volume rim of dense bone."""
    low = chunk >= floor
    if dense <= floor or halo == (1, 1, 1):
        return low
    rim = np.ones(halo, bool)
    pad = _pad_for(rim)
    work = np.zeros(tuple(n + 2 * p for n, p in zip(low.shape, pad)), bool)
    work[tuple(slice(p, p + n) for p, n in zip(pad, low.shape))] = low
    core = np.ascontiguousarray(_unpad(_erode(work, rim), pad))
    core |= (chunk >= dense) & low
    return core


# --------------------------------------------------------------------------------------------
# Which components are the vertebral column
# --------------------------------------------------------------------------------------------
def _select_column(runs, vol, base, log):
    """Per component: True where it belongs to the vertebral column (see segment_spine Notes)."""
    size, centre, lo, hi = runs.stats()
    shift = np.array(base[::-1])  # (x, y, z) of the runs' array in the input volume
    centre, lo, hi = centre + shift, lo + shift, hi + shift
    body = _Body.find(vol)
    if body is None:
        _warn(log, f"no body found above {AIR_HU:g} HU; the column is chosen among all bone")
    world = vol.world(centre)
    xr, yr = _world_ranges(vol, lo, hi)
    inside = np.ones(runs.count, bool) if body is None else body.contains(centre) & ~_slab_like(xr, yr, body)
    mid = world[np.argmax(size)] if body is None else body.centre
    column = inside & (xr[:, 0] <= mid[0]) & (xr[:, 1] >= mid[0]) & (world[:, 1] >= mid[1])
    if not column.any():
        pool = inside if inside.any() else np.ones(runs.count, bool)
        column[np.flatnonzero(pool)[np.argmax(size[pool])]] = True
        _warn(log, "no bone straddles the body's midline in its posterior half; kept the largest "
                   "bone component in the body and the pieces inside its box")
    x_lo, x_hi = xr[column, 0].min(), xr[column, 1].max()
    y_lo, y_hi = yr[column, 0].min(), yr[column, 1].max()
    near = inside & (world[:, 0] >= x_lo) & (world[:, 0] <= x_hi) & (world[:, 1] >= y_lo) & (world[:, 1] <= y_hi)
    return column | near


def _slab_like(xr, yr, body):
    """Wide, flat components (a CT table that touches the body): over half the body's width and
    less than a seventh as deep as wide."""
    width, depth = xr[:, 1] - xr[:, 0], yr[:, 1] - yr[:, 0]
    return (width > 0.5 * body.width) & (depth < width / 7)


def _world_ranges(vol, lo, hi):
    """World x and y ranges (n, 2) of index boxes [lo, hi] (x, y, z), over their 8 corners."""
    corners = np.stack([np.where(np.array(bits, bool), hi, lo) for bits in np.ndindex(2, 2, 2)], axis=1)
    world = vol.world(corners.reshape(-1, 3)).reshape(-1, 8, 3)
    return (np.stack([world[..., 0].min(1), world[..., 0].max(1)], 1),
            np.stack([world[..., 1].min(1), world[..., 1].max(1)], 1))


@dataclass(frozen=True)
class _Body:
    """The patient's body on a coarse in-plane grid: the largest component above -500 HU."""

    mask: np.ndarray  # (nz, ceil(ny / step), ceil(nx / step)), holes filled slice by slice
    step: int
    centre: np.ndarray  # world mm (x, y, z)
    width: float  # world mm along x

    @classmethod
    def find(cls, vol):
        sx, sy, _ = vol.spacing
        step = max(1, min(int(round(3.0 / min(sx, sy))), min(vol.shape[1:]) // 32))
        coarse = np.ascontiguousarray(vol.values[:, ::step, ::step]) > AIR_HU
        if not coarse.any():
            return None
        runs = _Runs.of(coarse).link(1)
        keep = np.zeros(runs.count, bool)
        keep[np.argmax(runs.sizes())] = True
        box, work = runs.paint(keep, (1, 1, 1))
        body = np.zeros(coarse.shape, bool)
        body[box] = _unpad(_fill_slices(work), (1, 1, 1))
        z, y, x = np.nonzero(body)
        centre = vol.world(np.array([[x.mean() * step, y.mean() * step, z.mean()]]))[0]
        xr, _ = _world_ranges(vol, np.array([[x.min() * step, y.min() * step, z.min()]]),
                              np.array([[x.max() * step, y.max() * step, z.max()]]))
        return cls(body, step, centre, float(xr[0, 1] - xr[0, 0]))

    def contains(self, centre_xyz):
        """Whether each (x, y, z) voxel position lies in the body."""
        idx = np.rint(centre_xyz / (self.step, self.step, 1)).astype(int)
        idx = np.clip(idx, 0, np.array(self.mask.shape[::-1]) - 1)
        return self.mask[idx[:, 2], idx[:, 1], idx[:, 0]]


def _fill_slices(work):
    """Holes filled slice by slice (bowel gas, lungs), so a centre inside the body counts as in it.

    ``work`` is padded with background in y and x, so each slice's outside touches its border.
    """
    background = ~work
    in_plane = np.zeros((3, 3, 3), bool)
    in_plane[1] = ndimage.generate_binary_structure(2, 1)
    labels, _ = ndimage.label(background, in_plane)
    border = np.r_[labels[:, 0, :].ravel(), labels[:, -1, :].ravel(), labels[:, :, 0].ravel(),
                   labels[:, :, -1].ravel()]
    return work | (background & ~np.isin(labels, np.unique(border)))
