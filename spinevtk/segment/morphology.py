"""Binary morphology on padded boxes, voxel for voxel as scipy's: erosion and dilation (a box
element as separable 1-D passes of width 3, any other element through scipy), the padding and its
removal, the filling of cavities (scipy's ``binary_fill_holes``) on runs of background, and
the filling of holes plane by plane."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .runs import _complement, _run_bounds, _Runs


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
    op(src[: -2 * s], src[2 * s :], out=dst[s:-s])
    op(dst[s:-s], src[s:-s], out=dst[s:-s])
    op(src[:s], src[s : 2 * s], out=dst[:s])
    op(src[-s:], src[-2 * s : -s], out=dst[-s:])


def _unpad(work, pad):
    return work[tuple(slice(p, n - p) for p, n in zip(pad, work.shape))]


def _fill_cavities(work, pad):
    """scipy's binary_fill_holes of the inside of a padded box (overwritten), on runs of background.

    With the pad cleared to background all round, everything connected to the border is one
    component, the one of the run starting at voxel 0; the other background components are holes.
    """
    for axis, p in enumerate(pad):
        index = [slice(None)] * 3
        index[axis] = np.r_[0:p, work.shape[axis] - p : work.shape[axis]]
        work[tuple(index)] = False
    flat = work.reshape(-1)
    starts, ends = _complement(*_run_bounds(work), flat.size, work.shape[-1])
    background = _Runs.from_bounds(starts, ends, work.shape).link(1)
    hole = background.comp != background.comp[0]
    for a, b in zip(starts[hole].tolist(), ends[hole].tolist()):
        flat[a:b] = True
    return work


def _fill_planes(mask, axis):
    """Holes filled in every plane normal to ``axis`` (as scipy's binary_fill_holes in 2-D),
    with one labelling of the background: its components that touch a plane's border are
    outside."""
    moved = np.moveaxis(mask, axis, 0)
    if not moved.any():
        return mask.copy()
    in_plane = np.zeros((3, 3, 3), bool)
    in_plane[1] = ndimage.generate_binary_structure(2, 1)
    labels, count = ndimage.label(~moved, in_plane)
    border = np.zeros(count + 1, bool)
    for edge in (labels[:, 0, :], labels[:, -1, :], labels[:, :, 0], labels[:, :, -1]):
        border[edge] = True
    border[0] = True  # the mask itself
    return np.moveaxis(moved | ~border[labels], 0, axis)


def _cross_erode(mask, axes=(0, 1, 2), border_value=0):
    """scipy's binary_erosion of a bool array by the cross with arms along ``axes`` (the voxel
    and its neighbours along them), from shifted views; outside the array is ``border_value``."""
    out = mask.copy()
    for axis in axes:
        m, o = np.moveaxis(mask, axis, 0), np.moveaxis(out, axis, 0)
        o[1:] &= m[:-1]
        o[:-1] &= m[1:]
        if not border_value:
            o[0] = o[-1] = False
    return out


def _cross_dilate(mask, axes=(0, 1, 2)):
    """scipy's binary_dilation of a bool array by the cross with arms along ``axes``, from shifted
    views (outside the array is background)."""
    out = mask.copy()
    for axis in axes:
        m, o = np.moveaxis(mask, axis, 0), np.moveaxis(out, axis, 0)
        o[1:] |= m[:-1]
        o[:-1] |= m[1:]
    return out
