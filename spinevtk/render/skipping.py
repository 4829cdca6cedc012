"""Exact empty-space skipping: which bricks of the volume can show anything.

The volume is cut into bricks of ``BRICK`` voxels. Each brick keeps the smallest and largest
value of its voxels and of the next voxel layer on each axis, i.e. of every trilinear cell whose
lower corner lies in the brick, so a brick whose [min, max] misses every value the transfer
function shows holds no sample that can contribute. The ranges are computed once per image
(two values a brick); a transfer-function change only compares them with its visible ranges.
:mod:`~spinevtk.render.brick_leaping` turns the occupied bricks into leap distances on the GPU.

A segmentation, where a scene needs one per voxel (``skip="mask"``, the modes that colour it),
goes to the GPU as the mapper's mask input (:func:`mask_codes`, one byte a voxel); it does not
depend on the transfer function, so it is built once.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = [
    "BrickRanges",
    "MASK_CODES_GLSL",
    "mask_codes",
    "MASK_SKIP_VALUE",
    "IN_MASK_VALUE",
    "LEVEL_CODES",
    "level_codes",
]

BRICK = 8  # voxels a side: a TF change derives ~330 k bricks at 640 x 512 x 512 (chessboard distance ~10 ms)
MASK_SKIP_VALUE = 1  # "skip this sample": voxels outside a segmentation mask (skip="mask")
IN_MASK_VALUE = 255  # "render, and the sample lies in the segmentation" (for modes that colour it)
LEVEL_CODES = 10  # 254 - i: "render, inside the segmentation, in level colour i" (a vertebra level map)
MASK_REACH = 12  # voxels: nearer the mask the mask codes leap, farther the bricks without it do
# Mask texture values (one byte a voxel, only for skip="mask" and the modes that colour the
# segmentation; it does not depend on the transfer function): 0 render; 1 skip; 2..244 skip and
# leap up to value - 1 voxels (the nearest voxel stays outside the mask all the way);
# 245..254 render, inside the mask, level colour 254 - value; 255 render, inside the mask.
# A skipped sample is never drawn, with or without pre-integration, so its leap is exact.
MASK_CODES_GLSL = """
    if (!g_skip)
    {
      float l_code = texture3D(in_mask, g_dataPos).r * 255.0;
      g_spinevtkInMask = l_code > 244.5 ? 1.0 : 0.0;
      g_spinevtkLevel = (l_code > 244.5 && l_code < 254.5) ? int(254.5 - l_code) : -1;
      if (l_code >= 0.5 && l_code < 244.5)
      {
        g_skip = true;
        vec3 l_voxelsPerStep = abs(g_dirStep * u_volumeDimensions);
        float l_largest = max(l_voxelsPerStep.x, max(l_voxelsPerStep.y, l_voxelsPerStep.z));
        float l_mask_leap = floor((l_code - 1.0 - 1e-3) / max(l_largest, 1e-6));
        l_mask_leap = min(l_mask_leap, g_terminatePointMax - g_currentT - 1.0);
        if (l_mask_leap >= 1.0)
        {
          g_dataPos += l_mask_leap * g_dirStep;
          g_currentT += l_mask_leap;
        }
      }
    }
"""


class BrickRanges:
    """Per-brick value ranges of a volume of shape (nz, ny, nx), and the bricks that may show."""

    def __init__(self, values: np.ndarray, brick: int = BRICK):
        self.shape = values.shape
        self.brick = brick
        self.minimum, self.maximum = _brick_min_max(values, brick)

    def occupied(self, visible_ranges, skip_rule: str = "opacity") -> np.ndarray:
        """Bricks that may hold a contributing sample, as a bool array over the brick grid."""
        if skip_rule == "none" or not visible_ranges:
            return (
                np.ones(self.minimum.shape, dtype=bool)
                if skip_rule == "none"
                else np.zeros(self.minimum.shape, dtype=bool)
            )
        if skip_rule == "above_visible":  # maximum projections: any value above the lowest visible one
            visible_ranges = [(min(low for low, _ in visible_ranges), np.inf)]
        elif skip_rule == "visible_span":  # averages: every value from the lowest to the highest visible one
            visible_ranges = [
                (min(low for low, _ in visible_ranges), max(high for _, high in visible_ranges))
            ]
        occupied = np.zeros(self.minimum.shape, dtype=bool)
        for low, high in visible_ranges:
            occupied |= (self.maximum >= low) & (self.minimum <= high)
        if np.issubdtype(self.minimum.dtype, np.floating):
            # a NaN voxel makes its brick's min and max NaN (every comparison False); what the GPU
            # draws from a NaN is not known, so such bricks are sampled, never leapt over
            occupied |= np.isnan(self.minimum) | np.isnan(self.maximum)
        return occupied

    def has_mask(self, mask: np.ndarray) -> np.ndarray:
        """Bricks holding a voxel of ``mask`` (bool, the volume's shape), next voxel layer included:
        the bricks a sample nearest to a masked voxel can lie in."""
        return _brick_min_max(mask.view(np.uint8), self.brick)[1] > 0


def mask_codes(keep=None, mark=None, reach: int = MASK_REACH) -> np.ndarray:
    """uint8 mask texture codes per voxel (see MASK_CODES_GLSL).

    Parameters
    ----------
    keep : bool array of the volume's shape, optional
        A segmentation: voxels outside it are skipped; one at chessboard distance ``d`` from it
        gets code ``max(1, d - 1)`` (the shader then leaps up to ``d - 2`` voxels), distances
        counted up to ``reach`` (beyond it the brick texture leaps) around the mask's bounding box.
    mark : bool or uint8 array of the volume's shape, optional
        A segmentation to tell the shader about: voxels inside it get IN_MASK_VALUE (bool), or
        their own code (uint8 from :func:`level_codes`, 0 outside).
    reach : int
    """
    shape = (keep if keep is not None else mark).shape
    codes = np.zeros(shape, dtype=np.uint8)
    if keep is not None:
        keep = np.asarray(keep, dtype=bool)
        codes[...] = max(MASK_SKIP_VALUE, reach - 1)  # at least ``reach`` from the mask
        where = np.nonzero(keep.any(axis=(1, 2)))[0], np.nonzero(keep.any(axis=(0, 2)))[0]
        where += (np.nonzero(keep.any(axis=(0, 1)))[0],)
        if all(w.size for w in where):  # the distance within reach of the mask's bounding box only
            box = tuple(slice(max(w[0] - reach, 0), min(w[-1] + reach + 1, n)) for w, n in zip(where, shape))
            distance = ndimage.distance_transform_cdt(~keep[box], metric="chessboard")
            np.clip(distance - 1, MASK_SKIP_VALUE, max(MASK_SKIP_VALUE, reach - 1), out=distance)
            distance[keep[box]] = 0
            codes[box] = distance
    if mark is not None:
        inside = codes == 0
        inside &= mark if mark.dtype == bool else mark > 0
        codes[inside] = IN_MASK_VALUE if mark.dtype == bool else mark[inside]
    return codes


def level_codes(labels: np.ndarray) -> np.ndarray:
    """Texture codes of a label map (0 outside): label value v gets colour ``v % LEVEL_CODES``,
    code ``254 - v % LEVEL_CODES``, as :func:`spinevtk.segment.levels.result.level_colours` colours it."""
    labels = np.asarray(labels)
    codes = (IN_MASK_VALUE - 1 - (labels.astype(np.int64) % LEVEL_CODES)).astype(np.uint8)
    codes[labels == 0] = 0
    return codes


def _brick_min_max(values: np.ndarray, brick: int):
    """Min and max over each brick extended by one voxel on the upper side of every axis.

    One brick layer of slices at a time, so the temporaries are a few slices, not volumes.
    """
    nz, ny, nx = values.shape
    grid = tuple(-(-n // brick) for n in (nz, ny, nx))
    minimum = np.empty(grid, dtype=values.dtype)
    maximum = np.empty(grid, dtype=values.dtype)
    for k in range(grid[0]):
        slab = values[k * brick : min(k * brick + brick + 1, nz)]  # with the next layer (clipped)
        low, high = slab.min(axis=0), slab.max(axis=0)
        for axis, n in ((0, ny), (1, nx)):
            low = _reduce_axis(low, axis, n, grid[axis + 1], brick, np.minimum)
            high = _reduce_axis(high, axis, n, grid[axis + 1], brick, np.maximum)
        minimum[k], maximum[k] = low, high
    return minimum, maximum


def _reduce_axis(values, axis, n, count, brick, ufunc):
    """Reduce blocks [i*brick, (i+1)*brick] (inclusive, clipped) along ``axis``."""
    starts = np.arange(count) * brick
    reduced = ufunc.reduceat(values, starts, axis=axis)
    upper = np.minimum(starts + brick, n - 1)  # the next layer: cells straddling the brick edge
    boundary = np.take(values, upper, axis=axis)
    return ufunc(reduced, boundary)
