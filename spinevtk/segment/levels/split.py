"""The column split into vertebrae on the working grid: seeds in each body between two disc
planes, flooded through the column's mask (posterior elements reach their own body through the
pedicles) with the floods meeting in the joint lines; on slices too thick to resolve the discs,
the mask between the planes."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from skimage.segmentation import watershed

from .discs import SAGITTAL_TILTS_DEG, TILT_COST, VALLEY_SCALE_HU, Disc, _normals, _tangents, valley

SEED_CLEARANCE_MM = 3.0
"""Seeds stay this far from a disc plane."""


def signed_distance(shape, disc, spacing):
    """Signed distance (mm) of every working voxel to a disc's plane (positive above it)."""
    sz, sy, sx = spacing
    z, y, x = np.ogrid[: shape[0], : shape[1], : shape[2]]
    p, n = disc.point, disc.normal
    return ((z - p[0]) * sz * n[0]) + ((y - p[1]) * sy * n[1]) + ((x - p[2]) * sx * n[2])


def split_levels(mask, hu, discs, axis, radius_mm, spacing, by_planes=False):
    """Labels 1..len(discs)+1 from the bottom (0 outside the mask) and the count.

    With ``by_planes`` (slices too thick to resolve the discs, see :func:`.discs.ridge`) each
    level is the mask between its two disc planes: the facet joints and the gaps between the
    laminae are not resolved either, so a flood would run through the posterior elements from one
    level into the next, while the disc's plane, carried backwards, passes the intervertebral
    foramen and the facet joint at the disc's height."""
    sz, sy, sx = spacing
    shape = mask.shape
    count = len(discs) + 1
    below = np.zeros(shape, np.int16)  # how many disc planes lie below each voxel
    clear = np.ones(shape, bool)
    for disc in discs:
        d = signed_distance(shape, disc, spacing)
        below += d > 0
        clear &= np.abs(d) >= SEED_CLEARANCE_MM
    if by_planes:
        return np.where(mask, below + 1, 0).astype(np.int16), count
    zz, yy, xx = np.ogrid[: shape[0], : shape[1], : shape[2]]
    ay = np.where(np.isnan(axis[:, 0]), -1e6, axis[:, 0])[:, None, None]
    ax = np.where(np.isnan(axis[:, 1]), -1e6, axis[:, 1])[:, None, None]
    core = ((yy - ay) * sy) ** 2 + ((xx - ax) * sx) ** 2 <= (1.6 * radius_mm) ** 2
    markers = np.where(mask & clear & core, below + 1, 0).astype(np.int32)
    smooth = ndimage.gaussian_filter(hu, 0.6)
    landscape = ndimage.black_tophat(smooth, size=(3, 3, 3))
    labels = watershed(landscape, markers, mask=mask)
    return labels.astype(np.int16), count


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
