"""Exact empty-space skipping: how far a ray may leap without passing a sample that could show.

The volume is cut into bricks of ``BRICK`` voxels. Each brick keeps the smallest and largest
value of its voxels and of the next voxel layer on each axis, i.e. of every trilinear cell whose
lower corner lies in the brick, so a brick whose [min, max] misses every value the transfer
function shows holds no sample that can contribute. From the occupied bricks a chessboard
distance gives, for every voxel, a distance in voxels that a ray starting there can travel
without entering an occupied brick. That distance goes to the GPU as the mapper's mask input
(uint8, nearest-neighbour), and the shader leaps whole steps within it.

The brick min/max is computed once per image; a transfer-function change only recomputes the
small brick grid and the upsampled uint8 map.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = [
    "BrickRanges",
    "LEAP_GLSL",
    "LEAP_PREINTEGRATED_GLSL",
    "MASK_SKIP_VALUE",
    "IN_MASK_VALUE",
    "LEVEL_CODES",
    "level_codes",
]

BRICK = 2  # measured: 2 renders 20% faster than 4 (phantom and S2020); a TF change then costs ~60 ms
MASK_SKIP_VALUE = 1  # "skip this sample, do not leap": voxels outside a segmentation mask
IN_MASK_VALUE = 255  # "render, and the sample lies in the segmentation" (for modes that colour it)
LEVEL_CODES = 10  # 254 - i: "render, inside the segmentation, in level colour i" (a vertebra level map)
LEAP_MAX_CODE = IN_MASK_VALUE - LEVEL_CODES - 1  # 244: the longest leap is 243 voxels
# Texture values: 0 render; 1 skip without leaping; 2..244 skip and leap up to value - 1 voxels;
# 245..254 render, inside the mask, level colour 254 - value; 255 render, inside the mask.
LEAP_GLSL = """
  {
    float l_code = texture3D(in_mask, g_dataPos).r * 255.0;
    g_spinevtkInMask = l_code > 244.5 ? 1.0 : 0.0;
    g_spinevtkLevel = (l_code > 244.5 && l_code < 254.5) ? int(254.5 - l_code) : -1;
    if (l_code >= 0.5 && l_code < 244.5)
    {
      g_skip = true;
      vec3 l_voxelsPerStep = abs(g_dirStep * u_volumeDimensions);
      float l_largest = max(l_voxelsPerStep.x, max(l_voxelsPerStep.y, l_voxelsPerStep.z));
      float l_leap = floor((l_code - 1.0 - 1e-3) / max(l_largest, 1e-6));
      l_leap = min(l_leap, g_terminatePointMax - g_currentT - 1.0);
      if (l_leap >= 1.0)
      {
        g_dataPos += l_leap * g_dirStep;
        g_currentT += l_leap;
      }
    }
  }
"""

# With pre-integration a sample stands for the segment from the previous sample, so it may be
# skipped only where that whole segment lies in empty bricks: inside the reach of a leap taken
# from an earlier sample (g_spinevtkSafeUntil). The first sample past an occupied brick is drawn.
LEAP_PREINTEGRATED_GLSL = """
  {
    float l_code = texture3D(in_mask, g_dataPos).r * 255.0;
    g_spinevtkInMask = l_code > 244.5 ? 1.0 : 0.0;
    g_spinevtkLevel = (l_code > 244.5 && l_code < 254.5) ? int(254.5 - l_code) : -1;
    if (l_code >= 0.5 && l_code < 1.5)
    {
      g_skip = true;
    }
    else if (l_code >= 1.5 && l_code < 244.5)
    {
      vec3 l_voxelsPerStep = abs(g_dirStep * u_volumeDimensions);
      float l_largest = max(l_voxelsPerStep.x, max(l_voxelsPerStep.y, l_voxelsPerStep.z));
      float l_leap = floor((l_code - 1.0 - 1e-3) / max(l_largest, 1e-6));
      l_leap = min(l_leap, g_terminatePointMax - g_currentT - 1.0);
      bool l_safe = g_currentT <= g_spinevtkSafeUntil;
      g_skip = l_safe;
      if (l_leap >= 1.0)
      {
        g_spinevtkSafeUntil = g_currentT + l_leap;
        if (l_safe)
        {
          g_dataPos += l_leap * g_dirStep;
          g_currentT += l_leap;
        }
      }
    }
  }
"""


class BrickRanges:
    """Per-brick value ranges of a volume of shape (nz, ny, nx), and leap maps derived from them."""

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

    def leap_map(self, occupied: np.ndarray, keep=None, mark=None, out=None) -> np.ndarray:
        """uint8 texture codes per voxel (see LEAP_GLSL) for the given occupied bricks.

        Parameters
        ----------
        occupied : bool array over the brick grid
            Pass all True to skip nothing (only ``keep`` and ``mark`` then matter).
        keep : bool array of the volume's shape, optional
            A segmentation: voxels outside it are skipped (code >= 1) even inside occupied bricks.
        mark : bool or uint8 array of the volume's shape, optional
            A segmentation to tell the shader about: rendered voxels inside it get IN_MASK_VALUE
            (bool), or their own code (uint8 from :func:`level_codes`, 0 outside).
        out : uint8 array of the volume's shape, optional
            Written in place (the texture's own buffer), instead of a new array.
        """
        if occupied.all() and keep is None and mark is None:
            full = np.zeros(self.shape, dtype=np.uint8) if out is None else out
            full[...] = 0
            return full
        if not occupied.any():
            leap = np.full(occupied.shape, 255, dtype=np.int32)
        else:
            leap = ndimage.distance_transform_cdt(~occupied, metric="chessboard").astype(np.int32, copy=False)
        # A voxel in a brick at chessboard distance D >= 2 is at least (D - 1) * BRICK voxels (per
        # axis) from any occupied brick; one voxel more is kept for the nearest-voxel lookup.
        # In place, in int32: int64 temporaries of the brick grid cost ~90 MB at 140 x 512 x 512.
        leap -= 1
        leap *= self.brick
        leap -= 1
        np.clip(leap, 0, LEAP_MAX_CODE - 1, out=leap)
        leap += leap >= 1  # code = leap + 1 where the ray may leap, 0 where it samples
        full = _upsample_to(self.shape, leap.astype(np.uint8), self.brick, out)
        if keep is not None:  # MASK_SKIP_VALUE is 1: "outside" as uint8, without an int64 temporary
            np.maximum(full, np.logical_not(keep).view(np.uint8), out=full)
        if mark is not None:
            rendered_in_mask = full == 0
            rendered_in_mask &= mark if mark.dtype == bool else mark > 0
            full[rendered_in_mask] = IN_MASK_VALUE if mark.dtype == bool else mark[rendered_in_mask]
        return full


def level_codes(labels: np.ndarray) -> np.ndarray:
    """Texture codes of a label map (0 outside): label value v gets colour ``v % LEVEL_CODES``,
    code ``254 - v % LEVEL_CODES``, as :func:`spinevtk.segment.levels.result.level_colours` colours it."""
    labels = np.asarray(labels)
    codes = (IN_MASK_VALUE - 1 - (labels.astype(np.int64) % LEVEL_CODES)).astype(np.uint8)
    codes[labels == 0] = 0
    return codes


def _upsample_to(shape, codes: np.ndarray, brick: int, out=None) -> np.ndarray:
    """Every brick's code repeated over its voxels, written once into ``out`` (or a new array)."""
    gz, gy, gx = codes.shape
    grid = (gz * brick, gy * brick, gx * brick)
    spread = codes[:, None, :, None, :, None]
    if tuple(shape) == grid:  # no partial bricks: write straight through a 6-D view
        full = np.empty(shape, dtype=np.uint8) if out is None else out
        full.reshape(gz, brick, gy, brick, gx, brick)[...] = spread
        return full
    padded = np.empty(grid, dtype=np.uint8)
    padded.reshape(gz, brick, gy, brick, gx, brick)[...] = spread
    nz, ny, nx = shape
    if out is None:
        return np.ascontiguousarray(padded[:nz, :ny, :nx])
    out[...] = padded[:nz, :ny, :nx]
    return out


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
