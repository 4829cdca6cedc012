"""``method="paper"``: exactly the paper's pipeline (sections IV.B / V.B, eqs. 2-5).

Normalise to 0..255 (eq. 2), Otsu threshold on the normalised volume
(:func:`skimage.filters.threshold_otsu`), ``V >= tau`` (eq. 3), the largest connected component
(eq. 4), then a binary opening and a binary closing with a 3x3x3 box (eq. 5). On a body CT, Otsu
separates air from tissue, so the largest component is the patient's body, not the spine; it is
kept because it is what the paper specifies.

The voxel-for-voxel contract is with the plain scipy/scikit-image pipeline
``normalize -> V > threshold_otsu(V) -> label -> largest -> binary_opening -> binary_closing``,
with the components of :func:`scipy.ndimage.label` (6-connected; ties between largest components
go to the first in raster order) and the closing computed on the mask padded with one layer of
background (see Notes of :func:`~spinevtk.segment.segment_spine`). The implementation gets there
faster without changing a voxel: the histogram replaces the normalised volume, connected components
are found on runs of voxels, and the morphology is done on the component's bounding box with
separable 1-D passes.
"""

from __future__ import annotations

import numpy as np

from ..intensity import normalize
from ._input import _empty, _slabs, _thin_note
from .histogram import _SMALL_INTS, _finite, _Histogram, _nan_threshold, _value_range
from .morphology import _dilate, _erode, _fill_cavities, _pad_for, _unpad
from .result import Threshold
from .runs import _Runs


def _paper(values, inside, vol, offset, opts, timer, log):
    """The paper's pipeline on ``values``; ``vol`` and ``offset`` are unused (every method has
    this signature, see ``spinevtk.segment.api._METHODS``)."""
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
        return _empty(
            log,
            "the opening removed every voxel of the largest component"
            f"{_thin_note(values.shape, opts.structure)}; the mask is empty",
            thr,
        )
    return (box, piece), thr, runs.count, 1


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
    return (
        (lambda chunk: (normalize(chunk, vmin=low, vmax=high) >= tau) & _finite(chunk)),
        Threshold(level, float(tau)),
        None,
    )
