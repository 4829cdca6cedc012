"""Histograms of the finite values, for the thresholds: the range of the values (and why a mask must
be empty: no finite voxel, a constant volume), exact histograms of 8/16-bit integer volumes, and the
first level of Otsu's upper class (:meth:`_Histogram.upper_class`). Values are read slab by slab,
so no full-size temporary is made."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skimage.filters import threshold_otsu

from ._input import _slabs, _warn
from .result import Threshold

_SMALL_INTS = (np.dtype(np.int8), np.dtype(np.uint8), np.dtype(np.int16), np.dtype(np.uint16))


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
        levels, counts = self.levels[used[0] : used[-1] + 1], self.counts[used[0] : used[-1] + 1]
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
