"""C1 and C2 under the skull: no disc between them, so the atlas is told from the axis by the
lateral atlanto-axial joints, and checked by its size against the levels below."""

from __future__ import annotations

import numpy as np

from .discs import valley

C1_C2_ZONE_MM = 34.0
"""Under a skull, a dip this close below the column's top is no disc: C1 and C2 (the atlas and,
rising into its ring, the dens) fill the 40-55 mm above the C2-C3 disc."""

ATLAS_SLICE_MM = 2.0
"""C1 and C2 are split only on slices this thin or thinner: their joints are 2-3 mm gaps, and a
cervical disc is 4-6 mm tall. On thicker slices the two stay one level, which anchors the count
from C2 and gets no name."""

ATLAS_MM = (8.0, 28.0)
"""The lateral atlanto-axial joints lie this far below the column's top (under the skull)."""

LATERAL_MASS_MM = 16.0
"""...and this far to each side of the axis (C1's lateral masses on C2's superior facets)."""

DENS_RADIUS_MM = 6.0
"""Above the atlanto-axial joints, the voxels this close to the axis are the dens (C2)."""

DENS_HEIGHT_MM = 16.0
"""...up to this above the joints (the dens rises 12-16 mm into C1's ring)."""

ATLAS_VALLEY_HU = 40.0
"""Each joint at least this much darker than the bone above and below it."""


def atlas_plane(hu, axis, column_top, spacing):
    """The slice (working z) of the lateral atlanto-axial joints, or None: between ATLAS_MM below
    the column's top, the axial plane where two disks on the lateral masses (LATERAL_MASS_MM to
    each side) are darkest against the bone 3-6 mm above and below, both by ATLAS_VALLEY_HU."""
    sz, sy, sx = spacing
    best = None
    normal = np.array([1.0, 0.0, 0.0])
    for z in range(column_top - int(round(ATLAS_MM[1] / sz)), column_top - int(round(ATLAS_MM[0] / sz)) + 1):
        if z < 0 or np.isnan(axis[z, 0]):
            continue
        sides = []
        for side in (-1.0, 1.0):
            point = np.array([z, axis[z, 0], axis[z, 1] + side * LATERAL_MASS_MM / sx])
            sides.append(valley(hu, point, normal, 5.0, spacing))
        dark = min(sides)
        if dark >= ATLAS_VALLEY_HU and (best is None or dark > best[0]):
            best = (dark, z)
    return None if best is None else best[1]


def split_atlas(labels, count, top, plane, axis, spacing):
    """The top level split at ``plane``: above it, less the dens (DENS_RADIUS_MM around the axis
    up to DENS_HEIGHT_MM above the plane), a new level (C1)."""
    sz, sy, sx = spacing
    zz, yy, xx = np.ogrid[: labels.shape[0], : labels.shape[1], : labels.shape[2]]
    ay = np.where(np.isnan(axis[:, 0]), -1e6, axis[:, 0])[:, None, None]
    ax = np.where(np.isnan(axis[:, 1]), -1e6, axis[:, 1])[:, None, None]
    dens = ((yy - ay) * sy) ** 2 + ((xx - ax) * sx) ** 2 <= DENS_RADIUS_MM**2
    dens &= zz <= plane + int(round(DENS_HEIGHT_MM / sz))  # above its tip: C1, or the skull's base
    atlas = (labels == top) & (zz > plane) & ~dens
    labels = labels.copy()
    labels[atlas] = count + 1
    return labels, count + 1, count + 1


C1_VOLUME = 1.7
"""C1 holds at most this many times the median volume of the four levels below C2 (C3-C6 hold
8-12 mL each, C1 10-12): more, and the skull's base is in it, so it names nothing."""

C2_VOLUME = 1.9
"""...and C2 at most this many times."""

C1_C2_VOLUME = 3.0
"""...and C1 with C2 as one level at most this many times."""


def sized_like_atlas(labels, present, levels, ratios):
    """Whether each of ``levels`` (C1, C2 or the two as one) holds at most its ratio times the
    median volume of the four levels below them."""
    below = [k for k in sorted(present, reverse=True) if k < min(levels)][:4]
    if len(below) < 2:
        return False
    typical = float(np.median([np.count_nonzero(labels == k) for k in below]))
    return all(np.count_nonzero(labels == k) <= r * typical for k, r in zip(levels, ratios))


def atlas_anchor(hu, labels, count, present, axis, column_top, spacing):
    """Under a skull: the top level split into C1 and C2 at the lateral atlanto-axial joints, and
    the anchor that gives, ("C1", its level), or ("C2", the top level) where no joint is seen and
    the two stay one; None where the levels are too large for them (the skull's base is in them).

    Returns
    -------
    labels, count : the levels, with C1 as the new level ``count`` when it was split off
    anchor : (str, int) or None
    """
    top = max(present)
    # thicker slices do not show the 2-3 mm joints: C1 and C2 stay one level
    plane = atlas_plane(hu, axis, column_top, spacing) if spacing[0] <= ATLAS_SLICE_MM else None
    if plane is not None:
        labels, count, atlas = split_atlas(labels, count, top, plane, axis, spacing)
        levels = [*present, atlas]
        if sized_like_atlas(labels, levels, (atlas, top), (C1_VOLUME, C2_VOLUME)):
            return labels, count, ("C1", atlas)
        return labels, count, None
    if sized_like_atlas(labels, present, (top,), (C1_C2_VOLUME,)):
        return labels, count, ("C2", top)
    return labels, count, None
