"""What every method shares around its own steps: the input volume and its geometry
(:class:`_Volume`), the checked options (:class:`_Options`), the region of interest, the step timer
and the warning log, reading the volume in slabs, and the full-size output mask (or an empty
result, with the reason)."""

from __future__ import annotations

import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
import pyvista as pv

from ..errors import ParameterError, SpinevtkWarning

_FINE_MM = 1.5  # axes with a spacing up to this get 3 voxels in the bone method's element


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


def image_values(img, name="img"):
    """The active point scalars of an ImageData as a (nz, ny, nx) view; a ParameterError naming
    ``name`` where it has none or they have several components."""
    scalars = img.active_scalars
    if scalars is None:
        raise ParameterError(f"{name}: the image has no active point scalars")
    scalars = np.asarray(scalars)
    if scalars.ndim != 1:
        raise ParameterError(f"{name}: the active scalars have {scalars.shape[1]} components, need 1")
    nx, ny, nz = img.dimensions
    return scalars.reshape(nz, ny, nx)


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
            return cls(
                _check_dtype(image_values(img, name), name),
                tuple(map(float, img.spacing)),
                tuple(map(float, img.origin)),
                np.asarray(img.direction_matrix, dtype=float),
            )
        values = np.asarray(img)
        if values.ndim != 3 or 0 in values.shape:
            raise ParameterError(
                f"{name}: need a 3-D array (nz, ny, nx) or a pyvista.ImageData, got shape {values.shape}"
            )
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
        if not (
            isinstance(connectivity, Integral)
            and not isinstance(connectivity, bool)
            and 1 <= connectivity <= 3
        ):
            raise ParameterError(f"segment_spine: connectivity must be 1, 2 or 3, got {connectivity!r}")
        if method == "spine":
            given = [
                name
                for name, value in (
                    ("structure", structure),
                    ("threshold", threshold),
                    ("fill_holes", fill_holes),
                )
                if value is not None
            ]
            if connectivity != 1:
                given.append("connectivity")
            if given:
                raise ParameterError(
                    f"segment_spine: {', '.join(given)} {'is' if len(given) == 1 else 'are'} "
                    "for method='bone' or 'paper'; method='spine' scales its own steps "
                    "to the anatomy"
                )
        if fill_holes is None:
            fill_holes = method in ("bone", "spine")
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
        if structure is None and method == "bone":
            fine = _bone_element(vol.spacing, (3, 3, 3))
            notes = [
                f"the volume is {n} voxel{'s' if n > 1 else ''} thick along {axis}; the structuring "
                f"element is 1 voxel along it"
                for axis, n, k, j in zip("zyx", shape, element.shape, fine.shape)
                if k < j
            ]
        return cls(int(connectivity), element, levels, bool(fill_holes), (1,) + bone.shape[1:]), notes

    def as_dict(self):
        return {
            "connectivity": self.connectivity,
            "structure_shape": self.structure.shape,
            "structure_is_box": bool(self.structure.all()),
            "threshold": self.threshold,
            "fill_holes": self.fill_holes,
        }


def _bone_element(spacing, shape):
    """3 voxels along axes of spacing <= 1.5 mm and at least 3 voxels, else 1; (z, y, x)."""
    sx, sy, sz = spacing
    return np.ones(tuple(3 if s <= _FINE_MM and n >= 3 else 1 for s, n in zip((sz, sy, sx), shape)), bool)


def _check_structure(structure):
    element = np.asarray(structure)
    if element.ndim != 3 or 0 in element.shape or not element.any():
        raise ParameterError(
            "segment_spine: structure must be a 3-D array (z, y, x) with at least one "
            f"True voxel, got shape {element.shape}"
        )
    if any(n % 2 == 0 for n in element.shape):
        raise ParameterError(
            f"segment_spine: structure needs an odd size along each axis (a centre voxel), "
            f"got shape {element.shape}"
        )
    return element.astype(bool)


def _check_threshold(method, threshold):
    if threshold is None:
        return None
    if method == "paper":
        raise ParameterError(
            "segment_spine: threshold is for method='bone'; method='paper' uses Otsu (eq. 3)"
        )
    pair = (threshold, threshold) if isinstance(threshold, Real) else tuple(np.ravel(threshold))
    if len(pair) != 2 or not all(isinstance(v, Real) and np.isfinite(v) for v in pair) or pair[0] > pair[1]:
        raise ParameterError(
            "segment_spine: threshold must be a finite number of HU or a pair "
            f"(floor, dense) with floor <= dense, got {threshold!r}"
        )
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
                raise ParameterError(
                    f"segment_spine: roi slices need step 1 and at least one voxel, got {roi!r}"
                )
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
    image = pv.ImageData(
        dimensions=(nx, ny, nz), spacing=vol.spacing, origin=vol.origin, direction_matrix=vol.direction
    )
    image.point_data["mask"] = out.reshape(-1)
    image.set_active_scalars("mask")
    return image


def _empty(log, why, thr):
    _warn(log, why)
    return None, thr, 0, 0


def _thin_note(shape, element):
    thin = [
        f"{n} voxel{'s' if n > 1 else ''} along {axis}"
        for axis, n, k in zip("zyx", shape, element.shape)
        if n < k
    ]
    return f" (the volume is {', '.join(thin)}, thinner than the structuring element)" if thin else ""


def _slabs(values, inside):
    """(z0, values slab, inside slab or None) over slabs of about 4 M voxels: small temporaries."""
    nz, ny, nx = values.shape
    step = max(1, (1 << 22) // (ny * nx))
    for z0 in range(0, nz, step):
        yield z0, values[z0 : z0 + step], None if inside is None else inside[z0 : z0 + step]
