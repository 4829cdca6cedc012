"""The column split into vertebrae on the working grid: seeds in each body between two disc
planes, flooded through the column's mask (posterior elements reach their own body through the
pedicles) with the floods meeting in the joint lines; on slices too thick to resolve the discs,
the mask between the planes."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from skimage.segmentation import watershed

from .._input import _bbox
from .discs import SAGITTAL_TILTS_DEG, TILT_COST, VALLEY_SCALE_HU, Disc, _normals, _tangents, valley

SEED_CLEARANCE_MM = 3.0
"""Seeds stay this far from a disc plane."""


def signed_distance(shape, disc, spacing, start=(0, 0, 0)):
    """Signed distance (mm) of every working voxel to a disc's plane (positive above it); of a
    box of ``shape`` whose first voxel is ``start`` (working voxels) when given."""
    sz, sy, sx = spacing
    z, y, x = np.ogrid[tuple(slice(a, a + n) for a, n in zip(start, shape))]
    p, n = disc.point, disc.normal
    return ((z - p[0]) * sz * n[0]) + ((y - p[1]) * sy * n[1]) + ((x - p[2]) * sx * n[2])


LANDSCAPE_REACH = 4
"""Voxels of HU that the split's landscape at a voxel depends on, each way: the Gaussian's
(sigma 0.6, truncated at 4 sigma) 2 and the black top-hat's closing over 3 voxels 2."""


def split_levels(mask, hu, discs, axis, radius_mm, spacing, by_planes=False):
    """Labels 1..len(discs)+1 from the bottom (0 outside the mask) and the count.

    With ``by_planes`` (slices too thick to resolve the discs, see :func:`.discs.ridge`) each
    level is the mask between its two disc planes: the facet joints and the gaps between the
    laminae are not resolved either, so a flood would run through the posterior elements from one
    level into the next, while the disc's plane, carried backwards, passes the intervertebral
    foramen and the facet joint at the disc's height."""
    sz, sy, sx = spacing
    count = len(discs) + 1
    out = np.zeros(mask.shape, np.int16)
    box = _bbox(mask)
    if box is None:
        return out, count
    # everything happens in the mask's bounding box: the flood never leaves the mask, and the
    # landscape there needs only LANDSCAPE_REACH voxels of HU around it
    start = tuple(b.start for b in box)
    inside = mask[box]
    shape = inside.shape
    below = np.zeros(shape, np.int16)  # how many disc planes lie below each voxel
    clear = np.ones(shape, bool)
    for disc in discs:
        d = signed_distance(shape, disc, spacing, start)
        below += d > 0
        clear &= np.abs(d) >= SEED_CLEARANCE_MM
    if by_planes:
        out[box] = np.where(inside, below + 1, 0)
        return out, count
    zz, yy, xx = np.ogrid[box]
    ay = np.where(np.isnan(axis[box[0], 0]), -1e6, axis[box[0], 0])[:, None, None]
    ax = np.where(np.isnan(axis[box[0], 1]), -1e6, axis[box[0], 1])[:, None, None]
    core = ((yy - ay) * sy) ** 2 + ((xx - ax) * sx) ** 2 <= (1.6 * radius_mm) ** 2
    markers = np.where(inside & clear & core, below + 1, 0).astype(np.int32)
    wide = tuple(
        slice(max(0, b.start - LANDSCAPE_REACH), min(n, b.stop + LANDSCAPE_REACH))
        for b, n in zip(box, mask.shape)
    )
    smooth = ndimage.gaussian_filter(hu[wide], 0.6)
    landscape = ndimage.black_tophat(smooth, size=(3, 3, 3))
    landscape = landscape[tuple(slice(b.start - w.start, b.stop - w.start) for b, w in zip(box, wide))]
    out[box] = watershed(landscape, markers, mask=inside)
    return out, count


def best_valley(hu, axis, radius_mm, spacing, z_range, contrast=None):
    """The disc plane of largest HU valley (or other ``contrast``, e.g. :func:`.discs.either`) with
    its axis point in ``z_range`` (working slices), over the tilts of :func:`.discs._normals`, and
    that contrast; None when the axis is undefined there. A tilt off the axis' tangent costs as
    in :func:`.discs.disc_scores` (TILT_COST, in VALLEY_SCALE_HU units): on thick slices the
    steepest plane otherwise threads the partial-volume gaps across the bodies."""
    contrast = valley if contrast is None else contrast
    tangents = _tangents(axis, spacing)
    best = None
    for z in range(max(0, z_range[0]), min(axis.shape[0], z_range[1] + 1)):
        if np.isnan(axis[z, 0]):
            continue
        point = np.array([z, axis[z, 0], axis[z, 1]])
        normals = _normals(tangents[z])
        dark = contrast(hu, point, normals, radius_mm, spacing)
        off_axis = np.degrees(np.arccos(np.clip(normals @ tangents[z], -1.0, 1.0))) / SAGITTAL_TILTS_DEG[-1]
        value = dark - TILT_COST * VALLEY_SCALE_HU * off_axis**2
        k = int(np.argmax(value))
        if best is None or value[k] > best[2]:
            best = (float(dark[k]), Disc(point=point, normal=normals[k], depth=0.0, z=z), float(value[k]))
    return None if best is None else best[:2]


def fill_marrow(labels, direction):
    """Each level's holes in every sagittal plane of the image's grid given to that level, in place.

    A vertebral body's marrow that the spine's mask left out (osteoporotic marrow reads like soft
    tissue) is enclosed by the body's own cortex in its sagittal planes (the front and back walls,
    the two endplates); a disc lies between two levels and is enclosed by neither, so it stays
    out. Only where a grid axis runs within 10 degrees of left-right (``direction``, the image's
    direction matrix); elsewhere the labels are left as they are.

    Parameters
    ----------
    labels : int ndarray (nz, ny, nx)
        The levels on the image's grid (0 outside).
    direction : (3, 3) array
        The image's direction matrix (columns: the grid's x, y and z axes in LPS).
    """
    from ..morphology import _fill_planes
    from ..spine.frame import _ALIGNED_COS

    across = np.abs(np.asarray(direction, float)[0])
    axis = int(np.argmax(across))
    if across[axis] < _ALIGNED_COS:
        return labels
    for where, value in zip(ndimage.find_objects(labels), range(1, labels.max() + 1), strict=False):
        if where is None:
            continue
        where = tuple(slice(max(0, s.start - 1), s.stop + 1) for s in where)
        part = labels[where]
        holes = _fill_planes(part == value, 2 - axis) & (part == 0)  # the grid's x is the array's last axis
        part[holes] = value
    return labels
