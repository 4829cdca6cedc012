"""Resampling irregular or tilted stacks onto regular, orthogonal grids (linear interpolation).

Both steps work one output slice at a time in float32 and round back to the input's integer type,
so the peak memory is the input plus the output volume.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ..errors import DicomError

__all__ = ["uniform_positions", "resample_along_normal", "remove_shear"]

MAX_GROWTH = 4  # refuse to resample a stack into more than this many times its slices


def uniform_positions(
    distances: np.ndarray, spacing_mm: float | None, where=None, default_step: float | None = None
) -> np.ndarray:
    """Regular positions along the normal covering ``distances`` (sorted, first one 0), mm.

    With ``spacing_mm=None`` the step is ``default_step`` (the smallest gap when None), shrunk
    so that the first and last slices fall on the grid; otherwise ``spacing_mm`` from the first
    slice on.
    """
    extent = float(distances[-1])
    if spacing_mm is None:
        smallest = float(np.min(np.diff(distances))) if default_step is None else float(default_step)
        count = math.ceil(extent / smallest - 1e-3) + 1
    else:
        count = math.floor(extent / spacing_mm + 1e-6) + 1
    if count < 2:
        raise DicomError(f"spacing of {spacing_mm} mm exceeds the stack's extent of {extent:.4g} mm", where)
    if count > MAX_GROWTH * len(distances) + 16:
        raise DicomError(
            f"resampling {len(distances)} slices over {extent:.4g} mm would need {count} slices; "
            "pass spacing=<mm> to choose a coarser step",
            where,
        )
    if spacing_mm is None:
        return np.linspace(0.0, extent, count)
    return np.arange(count) * float(spacing_mm)


def resample_along_normal(volume: np.ndarray, distances: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Interpolate slices at ``targets`` from slices at ``distances`` (both mm, sorted)."""
    out = np.empty((len(targets),) + volume.shape[1:], dtype=volume.dtype)
    upper = np.clip(np.searchsorted(distances, targets, side="right"), 1, len(distances) - 1)
    lower = upper - 1
    weight = (targets - distances[lower]) / (distances[upper] - distances[lower])
    for m, (k, w) in enumerate(zip(lower, np.clip(weight, 0.0, 1.0))):
        if w < 1e-6:
            out[m] = volume[k]
        elif w > 1 - 1e-6:
            out[m] = volume[k + 1]
        else:
            blend = volume[k].astype(np.float32) * np.float32(1 - w)
            blend += volume[k + 1] * np.float32(w)
            _store(out[m], blend)
    return out


def remove_shear(volume: np.ndarray, shifts_ij: np.ndarray, fill: float):
    """Shift every slice in-plane so that a sheared stack becomes an orthogonal one.

    Parameters
    ----------
    volume : ndarray, shape (n, rows, columns)
    shifts_ij : ndarray, shape (n, 2)
        Where pixel (0, 0) of slice k lies on the orthogonal grid, in pixels along i (columns)
        and j (rows), relative to slice 0.
    fill : float
        Value of output pixels that no input slice covers (air). Beyond the input's edge the
        interpolation blends with ``fill`` ("grid-constant"), so no input pixel's content is
        dropped and each slice's intensity centroid moves by exactly its shift.

    Returns
    -------
    out : ndarray
        The orthogonal stack, wide enough to hold every input pixel.
    origin_offset_ij : (int, int)
        Where the output grid starts, in whole pixels along i and j relative to pixel (0, 0) of
        the first input slice (0 or negative).
    """
    low = np.floor(np.minimum(shifts_ij.min(axis=0), 0.0) + 1e-6).astype(int)
    high = np.ceil(np.maximum(shifts_ij.max(axis=0), 0.0) - 1e-6).astype(int)
    n, rows, columns = volume.shape
    shape = (rows + high[1] - low[1], columns + high[0] - low[0])
    out = np.empty((n,) + shape, dtype=volume.dtype)
    for k in range(n):
        offset = (low[1] - shifts_ij[k, 1], low[0] - shifts_ij[k, 0])
        shifted = ndimage.affine_transform(
            volume[k].astype(np.float32, copy=False),
            np.ones(2),
            offset=offset,
            output_shape=shape,
            output=np.float32,
            order=1,
            mode="grid-constant",
            cval=fill,
            prefilter=False,
        )
        _store(out[k], shifted)
    return out, (int(low[0]), int(low[1]))


def _store(target: np.ndarray, values: np.ndarray) -> None:
    if np.issubdtype(target.dtype, np.integer):
        info = np.iinfo(target.dtype)
        np.clip(np.rint(values, out=values), info.min, info.max, out=values)
    target[...] = values
