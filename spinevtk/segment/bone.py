"""``method="bone"``: what a radiologist calls the spine.

Bone voxels (a fixed HU floor refined by Otsu, off the partial-volume rim of dense bone), the CT
table and the bones that are not the vertebral column rejected (:func:`_select_column`, with the
patient's body found by :class:`_Body`), the paper's morphology, and the holes inside the bone
filled. The Notes of :func:`~spinevtk.segment.segment_spine` describe each step.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from ._input import _empty, _slabs, _thin_note, _warn
from .histogram import _Histogram, _nan_threshold, _value_range
from .morphology import _dilate, _erode, _fill_cavities, _fill_planes, _pad_for, _unpad
from .result import Threshold
from .runs import _Runs

BONE_FLOOR_HU = 150.0
"""Default lower bone threshold (HU): above soft tissue, discs and blood (<= ~100 HU) by more than
2.5 sigma of typical CT noise, below cancellous bone (~150-300 HU)."""

AIR_HU = -500.0
"""Air/tissue level (HU) used by ``method="bone"`` to find the patient's body."""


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
        return _empty(
            log,
            f"no bone left at {levels[0]:g}/{levels[1]:g} HU once the rim of dense bone "
            "is removed; the mask is empty",
            thr,
        )
    with timer.step("opening"):
        box, work = core.paint(None, pad)
        opened = _dilate(_erode(work, opts.structure), opts.structure)
    with timer.step("label"):
        runs = _Runs.of(opened).link(opts.connectivity)
    if runs.count == 0:
        return _empty(
            log,
            "the opening removed every bone voxel"
            f"{_thin_note(values.shape, opts.structure)}; the mask is empty",
            thr,
        )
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


def _bone_levels(values, inside, opts, log):
    """((floor, dense, vmin, vmax) in HU, why the mask is empty or None)."""
    floor = BONE_FLOOR_HU if opts.threshold is None else opts.threshold[0]
    hist, low, high, empty = _value_range(values, inside, log)
    if empty:
        return None, empty
    if high < floor:
        return (
            floor,
            max(floor, opts.threshold[1] if opts.threshold else floor),
            low,
            high,
        ), f"no voxel reaches the bone floor of {floor:g} HU; the mask is empty"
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
        _warn(
            log,
            "no bone straddles the body's midline in its posterior half; kept the largest "
            "bone component in the body and the pieces inside its box",
        )
    x_lo, x_hi = xr[column, 0].min(), xr[column, 1].max()
    y_lo, y_hi = yr[column, 0].min(), yr[column, 1].max()
    near = (
        inside & (world[:, 0] >= x_lo) & (world[:, 0] <= x_hi) & (world[:, 1] >= y_lo) & (world[:, 1] <= y_hi)
    )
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
    return (
        np.stack([world[..., 0].min(1), world[..., 0].max(1)], 1),
        np.stack([world[..., 1].min(1), world[..., 1].max(1)], 1),
    )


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
        body[box] = _unpad(_fill_planes(work, 0), (1, 1, 1))  # bowel gas and lungs count as body
        z, y, x = np.nonzero(body)
        centre = vol.world(np.array([[x.mean() * step, y.mean() * step, z.mean()]]))[0]
        xr, _ = _world_ranges(
            vol,
            np.array([[x.min() * step, y.min() * step, z.min()]]),
            np.array([[x.max() * step, y.max() * step, z.max()]]),
        )
        return cls(body, step, centre, float(xr[0, 1] - xr[0, 0]))

    def contains(self, centre_xyz):
        """Whether each (x, y, z) voxel position lies in the body."""
        idx = np.rint(centre_xyz / (self.step, self.step, 1)).astype(int)
        idx = np.clip(idx, 0, np.array(self.mask.shape[::-1]) - 1)
        return self.mask[idx[:, 2], idx[:, 1], idx[:, 0]]
