"""What names the levels: the sacrum (both iliac bones beside the column and touching it, the
sacroiliac joints) and the lowest rib-bearing vertebra (T12: bone outside the column that touches
it and reaches far to both sides), both on the working grid."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .._input import _bbox
from ..morphology import _dilate, _fill_planes, _unpad
from ..spine.column import ILIUM_HALF_MM, _disk, _disk_filter

ILIUM_MM2 = 300.0
"""A piece of other bone in one slice at least this large is an iliac bone, not a rib's section."""

JOINT_MM = 9.0
"""Other bone this close to the column in the same slice touches it (a joint)."""

RIB_TOUCH_MM = 4.5
"""A rib this close to a level touches it (the costovertebral joint, and the mask's surface at
the bone's half maximum, a voxel inside the blur)."""

RIB_HALF_MM = 9.0
"""No part of a rib is farther than this from its surface (a rib is 5-15 mm thick; the iliac bones
and femoral heads are thicker): thicker pieces are not ribs."""

RIB_EDGE_MM = 4.5
"""Contacts this close to the first or last slice do not count: a sliver of the next vertebra at
the scan's edge, with its ribs, rides on the level below it."""

RIB_HEAD_MM = 10.0
"""A rib's head (its highest voxel) lies within its vertebra's slices or up to this above them
(the heads of ribs 2-10 reach over the disc to the vertebra above)."""

RIB_ML = 60.0
"""A rib holds at most this (a whole rib 10-30 mL); an iliac bone holds 50-100 mL or more."""

RIB_SECTION_MM2 = 900.0
"""...and crosses any axial slice in at most this (a rib near the spine runs almost in the slice: up
to 600 mm2 in a 2 mm slice; an iliac wing 1,000-1,500)."""

RIB_REACH_MM = 60.0
"""A rib reaches at least this far to the side of the column's axis."""

SUCCESSION = (
    ["L5", "L4", "L3", "L2", "L1"] + [f"T{k}" for k in range(12, 0, -1)] + [f"C{k}" for k in range(7, 0, -1)]
)
"""Level names from the sacrum upwards."""

CODES = {
    **{f"C{k}": k for k in range(1, 8)},
    **{f"T{k}": 7 + k for k in range(1, 13)},
    **{f"L{k}": 19 + k for k in range(1, 6)},
    "L6": 25,
    "sacrum": 26,
    "T13": 28,
}
"""Label value of each name, as in the VerSe benchmark's label maps (C1 = 1 ... L5 = 24, sacrum = 26)."""


def sacroiliac_contact(mask, other, axis, spacing, highest=None):
    """The column's voxels that touch both iliac bones: in each working slice, the mask within
    JOINT_MM of a piece of ``other`` bone of at least ILIUM_MM2 and ILIUM_HALF_MM thick (its
    marrow included), where there are 3 such voxels or more on each side of the axis (the
    sacroiliac joints); empty elsewhere, and above slice ``highest`` where given."""
    sz, sy, sx = spacing
    reach = _disk(JOINT_MM / sx)[0]  # in-plane, (n, n)
    out = np.zeros(mask.shape, bool)
    top = mask.shape[0] if highest is None else min(mask.shape[0], highest + 1)
    # an iliac bone with the fatty marrow inside its cortex (an osteoporotic ilium is a shell)
    filled = _fill_planes(other[:top], 0)
    plane = mask.shape[1:]
    left, right = np.zeros(mask.shape[0], bool), np.zeros(mask.shape[0], bool)
    seen = np.zeros(mask.shape, bool)
    for z in range(top):
        if np.isnan(axis[z, 0]) or not mask[z].any() or not other[z].any():
            continue
        whole, count = ndimage.label(filled[z])
        # only the pieces within reach of the column's box in this slice can touch it; each is
        # measured on its own box, widened so that its voxels' depth up to ILIUM_HALF_MM is exact
        near = _widened(_bbox(mask[z]), reach.shape[0] // 2, plane)
        pieces = np.unique(whole[near])
        pieces = pieces[pieces > 0]
        if pieces.size == 0:
            continue
        areas = np.bincount(whole.ravel(), minlength=count + 1) * sy * sx
        boxes = ndimage.find_objects(whole)
        boxes = [boxes[i - 1] for i in pieces]
        span = tuple(slice(min(b[a].start for b in boxes), max(b[a].stop for b in boxes)) for a in (0, 1))
        span = _widened(span, int(np.ceil(ILIUM_HALF_MM / min(sy, sx))) + 1, plane)
        depth = ndimage.distance_transform_edt(whole[span] > 0, sampling=(sy, sx))
        thick = np.zeros(count + 1, bool)
        thick[np.unique(whole[span][depth >= ILIUM_HALF_MM])] = True
        accepted = (areas >= ILIUM_MM2) & thick
        accepted[0] = False
        large = other[z][near] & accepted[whole[near]]
        if not large.any():
            continue
        touching = np.zeros(plane, bool)
        touching[near] = mask[z][near] & _disk_filter(large, JOINT_MM / sx)
        # the joints lie beside the sacrum's body and behind its front (a vessel lies in front)
        touching[: max(0, int(np.floor(axis[z, 0] - JOINT_FRONT_MM / sy)))] = False
        xs = np.nonzero(touching)[1]
        cx = axis[z, 1]
        left[z], right[z] = np.count_nonzero(xs > cx) >= 3, np.count_nonzero(xs < cx) >= 3
        if left[z] and right[z]:
            out[z] = touching
        elif left[z] or right[z]:
            seen[z] = touching
    found = _longest_run(out, sz)
    if found.any():
        return found
    # a patient rolled on the table: the two joints at different heights, rarely both in one
    # slice; each side's longest stretch of contact spans JOINT_SPAN_MM and the two begin and end
    # within JOINT_ROLL_MM of each other: the slices from the lower start to the higher end
    stretches = [_longest_stretch(flags) for flags in (left, right)]
    if None in stretches or any((b - a + 1) * sz < JOINT_SPAN_MM for a, b in stretches):
        return found
    (a0, a1), (b0, b1) = stretches
    if abs(a0 - b0) * sz > JOINT_ROLL_MM or abs(a1 - b1) * sz > JOINT_ROLL_MM:
        return found
    lo, hi = min(a0, b0), max(a1, b1)
    if lo == 0 and (hi + 1) * sz < JOINT_CUT_SPAN_MM:
        return found  # cut by the scan's first slice: the iliac crests beside L5 reach as far
    found[lo : hi + 1] = seen[lo : hi + 1] | out[lo : hi + 1]
    return found


JOINT_ROLL_MM = 30.0
"""On a patient rolled by 15 degrees the two sacroiliac joints, some 100 mm apart, lie 26 mm apart
in height."""


def _widened(box, pad, shape):
    """The slices of ``box`` widened by ``pad`` on each side, within ``shape``."""
    return tuple(slice(max(0, b.start - pad), min(n, b.stop + pad)) for b, n in zip(box, shape))


JOINT_FRONT_MM = 10.0
"""A sacroiliac contact lies at most this far in front of the column's axis (the body's centre)."""


JOINT_SPAN_MM = 9.0
"""The sacroiliac joints span at least this along the column (they span 40-60 mm)."""


def _longest_run(contact, sz):
    """``contact`` kept only in its longest stretch of slices (gaps of one slice bridged), and
    only when that stretch spans JOINT_SPAN_MM: stray touches higher up (an iliac crest beside a
    transverse process) are not the joints."""
    out = np.zeros_like(contact)
    run = _longest_stretch(contact.any(axis=(1, 2)))
    if run is None:
        return out
    first, last = run
    # cut by the scan's first slice, the stretch must show most of a joint's span to be one
    least = JOINT_CUT_SPAN_MM if first == 0 else JOINT_SPAN_MM
    if (last - first + 1) * sz >= least:
        out[first : last + 1] = contact[first : last + 1]
    return out


def _longest_stretch(flags):
    """The first and last slice of the longest stretch of ``flags`` (gaps of one slice bridged),
    or None where none is set."""
    zs = np.flatnonzero(flags)
    if zs.size == 0:
        return None
    run = max(np.split(zs, np.flatnonzero(np.diff(zs) > 2) + 1), key=lambda r: r[-1] - r[0])
    return int(run[0]), int(run[-1])


JOINT_CUT_SPAN_MM = 25.0
"""...and at least this where the scan's first slice cuts the stretch (the iliac crests touch the
lowest lumbar vertebra's transverse processes over 10-15 mm)."""


def rib_sides(levels, count, other, axis, spacing, exclude):
    """Per level (1..count): the sides (a set of "left", "right") on which a rib touches it;
    "left cut" or "right cut" where a rib's head touches it on that side but the scan's bottom cuts
    the rib before it reaches RIB_REACH_MM, and "cut" where a piece cut by the scan's top (its head
    not in view) reaching RIB_REACH_MM touches it.

    A rib is a connected piece of ``other`` bone (3-D) that touches the level (within RIB_TOUCH_MM)
    and reaches RIB_REACH_MM to that side of the axis, away from the scan's first and last slices
    (RIB_EDGE_MM); pieces in ``exclude`` (the iliac bones) and pieces thicker than RIB_HALF_MM,
    larger than RIB_ML or with an axial section above RIB_SECTION_MM2 are not ribs. A rib counts
    for the one level it touches most (its head and tubercle): rib k also touches vertebra k-1
    at its head's upper facet, and the first rib, out of the spine's mask, touches C7's
    transverse process."""
    sz, sy, sx = spacing
    pieces, n = ndimage.label(other)
    sides = {k: set() for k in range(1, count + 1)}
    if n == 0:
        return sides
    grow = max(1, int(round(RIB_TOUCH_MM / min(spacing))))
    cube = np.ones((2 * grow + 1,) * 3, bool)  # ``grow`` steps through the 26-neighbourhood
    # each level's contacts with other bone: (level, its own slices, the contact voxels)
    contacts = []
    for k, box in enumerate(ndimage.find_objects(levels.astype(np.int32), max_label=count), start=1):
        if box is None:
            continue
        box = tuple(slice(max(0, b.start - grow), b.stop + grow) for b in box)
        grown = _unpad(_dilate(np.pad(levels[box] == k, grow), cube), (grow,) * 3)
        near = grown & (pieces[box] > 0)
        if near.any():
            z, y, x = (i + b.start for i, b in zip(np.nonzero(near), box))
            contacts.append((k, box[0].start + grow, box[0].stop - grow - 1, z, y, x))
    # only the pieces that touch a level are measured (each on its own box: the rest of the other
    # bone, the pelvis, the shoulders, the skull, costs nothing)
    touching = set()
    for *_, z, y, x in contacts:
        touching.update(np.unique(pieces[z, y, x]).tolist())
    banned = set(np.unique(pieces[exclude & (pieces > 0)]).tolist())
    voxels = np.bincount(pieces.ravel(), minlength=n + 1)
    banned |= set(np.flatnonzero(voxels * (sz * sy * sx) > RIB_ML * 1000.0).tolist()) - {0}
    # a rib is thin all along and crosses an axial slice as a small section; an iliac wing (a
    # plate 100 mm long in a slice) or a femoral head is not. A rib's head (its highest end)
    # meets its own vertebra: a piece cut by the scan's top shows no head and names nothing; one
    # cut by the scan's bottom shows its head, but not how far it reaches (the first ribs run down
    # to the sternum, below a neck CT's last slice)
    nz = pieces.shape[0]
    tops = np.zeros(n + 1, np.intp)
    bottoms = np.full(n + 1, nz, np.intp)
    reach_left = np.zeros(n + 1)
    reach_right = np.zeros(n + 1)
    ax = axis[:, 1]
    measured = np.zeros(n + 1, bool)
    measured[list(touching - banned)] = True
    # every measured piece's voxels at once: its largest axial section and its reach to each side
    pz, py, px = np.nonzero(measured[pieces])
    piece_of = pieces[pz, py, px]
    per_slice, count_at = np.unique(piece_of.astype(np.intp) * nz + pz, return_counts=True)
    section = np.zeros(n + 1, np.intp)
    np.maximum.at(section, per_slice // nz, count_at)
    not_rib = measured & (section * (sy * sx) > RIB_SECTION_MM2)
    boxes_of = ndimage.find_objects(pieces)
    for piece in np.flatnonzero(measured & ~not_rib):
        box = boxes_of[piece - 1]
        # the box's sides inside the array border on bone-free voxels; at the border, as none
        edges = [(int(b.start > 0), int(b.stop < m)) for b, m in zip(box, pieces.shape)]
        if _depth_bound(box, edges, spacing) < RIB_HALF_MM - 1e-6:
            continue  # no voxel of it can lie that deep: most pieces are a few voxels of noise
        depth = ndimage.distance_transform_edt(np.pad(pieces[box] == piece, edges), sampling=spacing)
        not_rib[piece] = depth.max() > RIB_HALF_MM
    banned |= set(np.flatnonzero(not_rib).tolist())
    kept = ~not_rib[piece_of]
    np.maximum.at(tops, piece_of[kept], pz[kept])
    np.minimum.at(bottoms, piece_of[kept], pz[kept])
    valid = kept & ~np.isnan(ax[pz])
    offset = (px[valid] - ax[pz[valid]]) * sx
    np.maximum.at(reach_left, piece_of[valid], offset)
    np.maximum.at(reach_right, piece_of[valid], -offset)
    headless = tops == nz - 1
    cut_below = (bottoms == 0) & ~headless
    head_reach = int(round(RIB_HEAD_MM / sz))
    edge = int(round(RIB_EDGE_MM / sz))
    # each rib goes to the level it touches most (its head and tubercle): rib k touches the
    # vertebra above it too, at its head's upper facet, but 3-20 times less
    is_banned = np.zeros(n + 1, bool)
    is_banned[list(banned)] = True
    far_reach = np.maximum(reach_left, reach_right) >= RIB_REACH_MM
    tally = []  # (piece, level, side) of every contact voxel that counts
    for k, low, high, z, y, x in contacts:
        piece, at = pieces[z, y, x], ax[z]
        counts = ~is_banned[piece] & ~np.isnan(at) & (z >= edge) & (z < levels.shape[0] - edge)
        if (counts & headless[piece] & far_reach[piece]).any():
            sides[k].add("cut")  # a rib may meet this level: it is not known to be free
        # its head lies at this vertebra (the 12th rib runs down beside L1, its head at T12)
        counts &= ~headless[piece] & (low <= tops[piece]) & (tops[piece] <= high + head_reach)
        left = (x > at) & (reach_left[piece] >= RIB_REACH_MM)
        right = ~left & (x < at) & (reach_right[piece] >= RIB_REACH_MM)
        cut = ~left & ~right & cut_below[piece]  # its head is here; the rest of it may be below the scan
        side = np.select([left, right, cut & (x > at), cut], np.arange(4), -1)
        counts &= side >= 0
        tally.append(np.stack([piece[counts], np.full(np.count_nonzero(counts), k), side[counts]]))
    if tally:
        tally = np.concatenate(tally, axis=1)
        pairs, voxels = np.unique(tally[:2], axis=1, return_counts=True)  # (piece, level), sorted
        for piece in np.unique(pairs[0]):
            mine = pairs[0] == piece
            k = int(pairs[1][mine][np.argmax(voxels[mine])])  # ties: the lowest level, counted first
            seen = np.unique(tally[2][(tally[0] == piece) & (tally[1] == k)])
            sides[k].update(_SIDES[i] for i in seen)
    return sides


_SIDES = ("left", "right", "left cut", "right cut")


def _depth_bound(box, edges, spacing):
    """An upper bound (mm) of the depth of any voxel of a piece in ``box`` padded by ``edges``
    (bone-free voxels before and after it, per axis): the distance to the padding along an axis
    padded on both sides (half the box's extent, rounded up) or on one (the whole extent)."""
    bound = np.inf
    for b, (before, after), step in zip(box, edges, spacing):
        extent = b.stop - b.start
        if before and after:
            bound = min(bound, (extent + 1) // 2 * step)
        elif before or after:
            bound = min(bound, extent * step)
    return bound


def rib_border(present, ribbed, upward, unknown=()):
    """The ordinal of T12 (``upward`` False: the lowest rib-bearing level with a rib-free one
    directly below) or T1 (True: the highest with a rib-free one directly above), or None. The
    next level on the ribbed side must bear ribs too, and the two next on the free side be free,
    where they are in view: a single rib missed or a stray contact does not make a border. A
    level in ``unknown`` (a rib cut by the scan's edge touches it) is not free."""
    step = 1 if upward else -1
    found = []
    for k in present:
        free_side = [j for j in (k + step, k + 2 * step) if j in present]
        if k not in ribbed or (k + step) not in present:
            continue
        if any(j in ribbed or j in unknown for j in free_side):
            continue
        if (k - step) in present and (k - step) not in ribbed and (k - step) not in unknown:
            continue
        found.append(k)
    if not found:
        return None
    return max(found) if upward else min(found)


def held_ribs(levels, sides, axis, spacing, half_width_mm):
    """The levels with a rib on one side only (whole, or its head here and the rest cut by the
    scan's bottom; ``sides``, from :func:`rib_sides`) whose own voxels reach farther than
    ``half_width_mm`` to the other side of the axis: the other rib is
    there, but the spine's mask holds it (no cervical transverse process reaches that far; a
    cervical rib on C7 may be one-sided, but its other side is a transverse process)."""
    x = np.arange(levels.shape[2])[None, :]
    with np.errstate(invalid="ignore"):  # NaN where the axis is undefined: never far
        offset = (x - axis[:, 1:2]) * spacing[2]  # (slices, columns), + towards the left
    out = set()
    for k, seen in sides.items():
        left = "left" in seen or "left cut" in seen
        right = "right" in seen or "right cut" in seen
        if left == right:
            continue
        z, _, xi = np.nonzero(levels == k)
        if z.size == 0:
            continue
        along = offset[z, xi]
        along = along[~np.isnan(along)]
        other_side = -along if left else along  # mm towards the side without a rib
        if along.size and other_side.max() > half_width_mm:
            out.add(k)
    return out


def ribbed_levels(sides):
    """The levels bearing ribs on both sides, and those not known to be free of them.

    A level is rib-bearing with a whole rib on one side and a rib on the other, whole or with
    its head here and the rest of it cut by the scan's bottom (the first ribs below a neck CT); a
    level touched by a rib on one side only (the other rib missed, or taken into the spine's mask)
    or only by cut ribs is not known to be free."""
    ribbed, unknown = set(), set()
    for k, seen in sides.items():
        left = "left" in seen or "left cut" in seen
        right = "right" in seen or "right cut" in seen
        if left and right and ("left" in seen or "right" in seen):
            ribbed.add(k)
        elif seen:
            unknown.add(k)
    return ribbed, unknown
