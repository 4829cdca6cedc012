"""The intervertebral discs' own voxels in the spine's mask, on the levels' grid: what lies between
the two endplates of each disc found (:mod:`.discs`).

A disc is soft tissue (60-170 HU in the lumbar spine at 1.5 mm, 200-360 HU in the neck with
partial volume) between two endplates, the cortical plates that close the bodies above and below
it. Osteoporotic cancellous bone reads as low as the disc (its median 85-130 HU in the myelogram's
bodies), so no HU threshold tells them apart in the body; the endplates do. Across each disc's
plane the profile of the mean HU over the body's core disk (:func:`.discs.disk_means`) rises to
the two endplates; the disc is the part of the mask near the plane that is darker than halfway
from the disc to the dimmer endplate and has an endplate brighter than that both above and below
it, along the column (cancellous bone beyond an endplate has it on one side only).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .._input import _bbox
from .discs import disk_means
from .split import signed_distance

ENDPLATE_SEARCH_MM = 12.0
"""The endplates are looked for this far above and below a disc's plane (lumbar discs are 8-12 mm
tall in the young, 3-5 mm when degenerate; tilted, their planes' points lie within this)."""

ENDPLATE_PITCH_SHARE = 0.4
"""...and no farther than this share of the column's pitch (disc to disc): a disc is at most a
third of it tall (lumbar 8-12 of 35-45 mm, cervical 4-6 of 13-17), so the next body's far endplate
lies beyond."""

DISC_NEAR_PLANE_MM = 3.0
"""The disc's darkest disk lies this close to its plane (the plane is the mask's or the HU's dip)."""

ENDPLATE_CURVE_MM = 2.0
"""The endplates curve (concave towards the disc, the ring apophysis at the rim) by up to this
against the core disk's mean profile: the disc is looked for this far past its endplates' peaks."""

DISC_HALFWAY = 0.5
"""Disc voxels are darker than this fraction of the way from the disc's HU (the profile's minimum)
to the dimmer endplate's (its peak on that side); the endplates are at least this bright."""

RESOLVED_SLICES = 2.0
"""A disc is left in the mask where its endplates' peaks lie less than this many slices apart: on
thick slices (a cervical disc of 4-6 mm on 3 mm slices) no slice holds the disc alone, and what
reads darker between the endplates is their partial volume."""

TALLEST_DISC_MM = 16.0
"""Endplate peaks farther apart than this are no disc's (the tallest, L5-S1's front, is 15 mm;
the core disk's profile is less): the plane is a dip elsewhere (in a body, on thick slices)."""

BODY_REACH = 2.5
"""The disc reaches out to this times the body's core radius from the axis, in the slice (a lumbar
body is 40-50 mm wide, its core radius 12 mm); the facet joints and the laminae lie farther back."""


def disc_voxels(hu, mask, discs, axis, radius_mm, spacing):
    """The voxels of ``mask`` that are disc (see the module doc), bool like ``mask``.

    Parameters
    ----------
    hu : float ndarray (nz, ny, nx)
        The levels' working grid (axes superior, posterior, left), HU.
    mask : bool ndarray
        The spine's mask on it.
    discs : list of Disc
        The discs' planes (:func:`.discs.disc_chain`), in working voxels.
    axis : float ndarray (nz, 2)
        The column's axis (:func:`.discs.body_axis`); NaN outside the column.
    radius_mm : float
        The body's core radius.
    spacing : tuple of float
        (sz, sy, sx) mm.
    """
    sz, sy, sx = spacing
    out = np.zeros(mask.shape, bool)
    if not discs:
        return out
    step = min(spacing) / 2
    search = ENDPLATE_SEARCH_MM
    if len(discs) >= 2:  # a disc's endplates lie nearer to it than to the next disc
        pitch_mm = float(np.median(np.diff(sorted(d.z for d in discs)))) * sz
        search = min(search, ENDPLATE_PITCH_SHARE * pitch_mm)
    offsets = np.arange(-search, search + step / 2, step)
    near = np.abs(offsets) <= DISC_NEAR_PLANE_MM
    # only the mask's columns can hold disc voxels: the smoothing runs on their box, widened by
    # the Gaussian's reach (sigma 0.7 truncated at 4 sigma: 3 voxels), the rest on the box itself
    columns = _bbox(mask.any(axis=0))
    if columns is None:
        return out
    wide = tuple(slice(max(0, b.start - 3), min(n, b.stop + 3)) for b, n in zip(columns, mask.shape[1:]))
    inner = tuple(slice(b.start - w.start, b.stop - w.start) for b, w in zip(columns, wide))
    smooth = ndimage.gaussian_filter(hu[:, wide[0], wide[1]], 0.7)[:, inner[0], inner[1]]
    _, yy, xx = np.ogrid[: mask.shape[0], columns[0], columns[1]]
    ay = np.where(np.isnan(axis[:, 0]), -1e6, axis[:, 0])[:, None, None]
    ax = np.where(np.isnan(axis[:, 1]), -1e6, axis[:, 1])[:, None, None]
    body = ((yy - ay) * sy) ** 2 + ((xx - ax) * sx) ** 2 <= (BODY_REACH * radius_mm) ** 2
    reach = int(np.ceil((search + ENDPLATE_CURVE_MM) / sz)) + 1
    for disc in discs:
        p = disk_means(hu, disc.point, disc.normal, radius_mm, spacing, offsets)[:, 0]
        lowest = np.flatnonzero(near)[np.argmin(p[near])]
        above = lowest + int(np.argmax(p[lowest:]))
        below = int(np.argmax(p[: lowest + 1]))
        if above == lowest or below == lowest:
            continue  # no endplate on one side: no disc between two bodies
        height = offsets[above] - offsets[below]
        if height < RESOLVED_SLICES * sz or height > TALLEST_DISC_MM:
            continue  # the disc's voxels all mix it with its endplates, or the peaks are no endplates
        level = p[lowest] + DISC_HALFWAY * (min(p[above], p[below]) - p[lowest])
        z0, z1 = max(0, disc.z - 2 * reach), min(mask.shape[0], disc.z + 2 * reach + 1)
        part = (slice(z0, z1), *columns)
        d = signed_distance(mask[part].shape, disc, spacing, start=(z0, columns[0].start, columns[1].start))
        slab = (
            (d >= offsets[below] - ENDPLATE_CURVE_MM)
            & (d <= offsets[above] + ENDPLATE_CURVE_MM)
            & body[z0:z1]
        )
        s = smooth[z0:z1]
        bright = (s >= level) & slab
        # an endplate above and one below along the column (the slices run superior)
        has_above = np.flip(np.logical_or.accumulate(np.flip(bright, 0), axis=0), 0)
        has_below = np.logical_or.accumulate(bright, axis=0)
        out[part] |= mask[part] & slab & (s < level) & has_above & has_below
    return out
