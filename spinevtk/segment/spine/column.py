"""The column's bone around the tracked canal: the canal's lumen and contrast-filled vessels kept
out, the column split from the other bones at the joints, its cancellous bone and the sacrum's
fatty marrow filled."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from skimage.segmentation import watershed

from .._input import _bbox
from ..morphology import _cross_dilate, _fill_planes

BONE_HU = 130.0
"""Bone of the column on the working grid (cancellous and cortical, partial volume included)."""

RIM_HU = 60.0
"""Boundary voxels of the working mask below this (smoothed) are partial volume and dropped."""

DISC_HU = (50.0, 125.0)
"""Intervertebral discs: voxels in this range that only coronal or sagittal filling would add
(between two endplates) are left out; cancellous bone enclosed in an axial slice is kept."""

VESSEL_HU = (150.0, 600.0)
"""Blood with contrast: homogeneous regions in this range are vessels, not cancellous bone."""

METAL_HU = 1200.0
"""Metal (a stent, wires) beside a vessel belongs to the vessel."""

VESSEL_LENGTH_MM = 36.0
"""A vessel candidate runs at least this far along the body (a vertebral body is 15-30 mm tall)."""


def _boxes(shape, centres, spacing, half_width_mm, front_mm, back_mm):
    sz, sy, sx = spacing
    out = np.zeros(shape, bool)
    w, a, p = int(half_width_mm / sx), int(front_mm / sy), int(back_mm / sy)
    for z, (cy, cx) in centres.items():
        out[z, max(0, cy - a) : cy + p + 1, max(0, cx - w) : cx + w + 1] = True
    return out


def _lumen(work, centres, run, spacing):
    """The canal's content: soft voxels within 14 mm of the path, connected to it in its slice
    through more than a one-voxel neck (an opening by reconstruction), so that the canal does not
    leak through the basivertebral foramen into the fatty marrow of the vertebral body."""
    sz, sy, sx = spacing
    nz, ny, nx = work.shape
    lumen = np.zeros(work.shape, bool)
    yy, xx = np.mgrid[:ny, :nx]
    cross = ndimage.generate_binary_structure(2, 1)
    for z, (cy, cx) in centres.items():
        if not run[0] <= z <= run[1]:
            continue
        near = ((yy - cy) * sy) ** 2 + ((xx - cx) * sx) ** 2 <= 14.0**2
        soft = (work[z] < RIM_HU) & near
        core = ndimage.binary_erosion(soft, cross)
        labels, count = ndimage.label(core)
        if count == 0:
            continue
        window = labels[max(0, cy - 1) : cy + 2, max(0, cx - 1) : cx + 2]
        hit = window[window > 0]
        if hit.size == 0:
            continue
        seed = labels == np.bincount(hit).argmax()
        lumen[z] = ndimage.binary_dilation(seed, cross) & soft
    return lumen


RING_MM = 14.0
"""The column's flood starts in the bone this close (in-plane) to the canal's centre: the canal's own
ring (the bodies' back walls, pedicles, laminae). From there it fills each vertebra through its
bone and stops at the joint lines, where the other bones' floods meet it; bone that does not touch
the column (the mandible, hyoid, clavicles, sternum, scapulae) is reached by neither."""


DETACHED_ML = 0.5
"""Bone in the corridor that is not one piece with the canal's ring is kept only when smaller
than this (a process cut off by partial volume); larger pieces (the mandible, hyoid, clavicles,
sternum) touch no vertebra."""


def _ring(shape, centres, spacing, radius_mm, top=None):
    """In-plane disks of ``radius_mm`` around the centres (slices up to ``top`` only, when given)."""
    sz, sy, sx = spacing
    out = np.zeros(shape, bool)
    ry, rx = int(radius_mm / sy), int(radius_mm / sx)
    yy, xx = np.mgrid[-ry : ry + 1, -rx : rx + 1]
    disk = (yy * sy) ** 2 + (xx * sx) ** 2 <= radius_mm**2
    for z, (cy, cx) in centres.items():
        if top is not None and z > top:
            continue
        y0, x0 = cy - ry, cx - rx
        ys, xs = slice(max(0, y0), min(shape[1], cy + ry + 1)), slice(max(0, x0), min(shape[2], cx + rx + 1))
        out[z, ys, xs] |= disk[ys.start - y0 : ys.stop - y0, xs.start - x0 : xs.stop - x0]
    return out


def _column_bone(work, centres, run, spacing, steps, beside_ilia, seed_top=None):
    """The column's voxels on the working grid (see the module doc, steps 4 and 5); never bone of
    the column (the canal's lumen, the vessels); the sacrum's marrow; and the ribs' heads and
    necks taken off the column (:func:`_ribs_off`)."""
    corridor = _boxes(work.shape, centres, spacing, 65.0, 70.0, 55.0)
    box = _bbox_of(corridor, pad=2)
    sub = tuple(box)
    sz, sy, sx = spacing
    # smoothed on the box widened by the Gaussian's reach (sigma 0.6 truncated at 4 sigma: 2)
    wide = _bbox_of(corridor, pad=4)
    smooth = ndimage.gaussian_filter(work[tuple(wide)], 0.6)
    w, c = work[sub], corridor[sub]
    s = smooth[tuple(slice(b.start - a.start, b.stop - a.start) for b, a in zip(box, wide))]
    local = {
        z - box[0].start: (y - box[1].start, x - box[2].start)
        for z, (y, x) in centres.items()
        if box[0].start <= z < box[0].stop
    }
    lrun = (run[0] - box[0].start, run[1] - box[0].start)
    if seed_top is not None:
        seed_top -= box[0].start
    lumen = _lumen(w, local, lrun, spacing)
    vessels = _vessels(w, spacing) if steps.vessels else np.zeros(w.shape, bool)
    bone = (w >= BONE_HU) & ~vessels  # not closed: a one-voxel joint line keeps the ilium and ribs apart
    bone = _fill_planes(bone, 0) & ~lumen & ~vessels
    near = _boxes(w.shape, local, spacing, 35.0, 50.0, 40.0)
    if seed_top is not None:
        near[seed_top + 1 :] = False
    # only the bone in the box that is one piece with the canal's ring: the mandible, hyoid or
    # clavicles in the box touch no vertebra
    below = bone & c
    if seed_top is not None:  # the mandible is one piece with the skull, the skull with C1: cut there
        below[seed_top + 1 :] = False
    pieces, count = ndimage.label(below)
    keep = np.bincount(pieces.ravel(), minlength=count + 1) * (sz * sy * sx) < DETACHED_ML * 1000.0
    keep[np.unique(pieces[_ring(w.shape, local, spacing, RING_MM, seed_top)])] = True
    keep[0] = False
    markers = np.zeros(w.shape, np.int32)
    markers[near & keep[pieces]] = 1
    markers[bone & ~c] = 2
    ribs = np.zeros(w.shape, bool)
    if steps.split_joints:
        landscape = _landscape(s)
        split = watershed(landscape, markers, mask=bone)
        column = split == 1
        if steps.ribs_off:
            first = column
            column = _ribs_off(column, (split == 2) & c, landscape, local, spacing, seed_top)
            ribs = first & ~column
    else:  # the bone connected to the canal's ring, in the corridor
        labels, _ = ndimage.label(bone & c)
        seeds = np.unique(labels[markers == 1])
        column = np.isin(labels, seeds[seeds > 0])
    filled = _cancellous(column, s, lumen | vessels, steps)
    if ribs.any():  # the bone the first flood gave, for the full-resolution step's measure
        ribs = _cancellous(column | ribs, s, lumen | vessels, steps) & ~filled
    marrow = np.zeros(w.shape, bool)
    if steps.sacral_fill and steps.split_joints and seed_top is None:  # under a skull: no sacrum
        marrow = _sacral_marrow(column, split == 2, beside_ilia[box[0]], local, spacing) & ~(lumen | vessels)
        filled |= marrow
    out = np.zeros(work.shape, bool)
    out[sub] = filled
    outside = np.zeros(work.shape, bool)  # never bone of the column: the canal and the vessels
    outside[sub] = lumen | vessels
    enclosed = np.zeros(work.shape, bool)
    enclosed[sub] = marrow
    cut = np.zeros(work.shape, bool)
    cut[sub] = ribs & ~filled
    return out, outside, enclosed, cut


RIB_HALF_MM = 9.0
"""No part of a rib is farther than this from its surface (a rib is 5-15 mm thick; the iliac bones
and the skull's base are thicker)."""

RIB_SIDE_MM = 50.0
"""A rib reaches at least this far to the side of the canal's line (the widest vertebra, T1,
spans 70-80 mm; a rib runs on far beyond)."""

RIB_CORRIDOR_ML = 10.0
"""A rib's first 65 mm from the column (the corridor the watershed works in) hold at most this
(1-5 mL); the iliac bones' parts there hold 30-60 mL, and may be no thicker than a rib at 3 mm."""

MIDLINE_CORE_MM = 10.0
"""The column's bone this close to the canal's sagittal line (the body in front of the canal, the
spinous process behind it) is vertebra whatever touches it: a thoracic body is at least 25 mm
wide, and the rib heads meet it at its sides."""


def _ribs_off(column, other, landscape, centres, spacing, below=None):
    """The column without the ribs' heads, necks and first centimetres that the first watershed
    gave it.

    The first flood seeds the whole of a 35 mm wide box around the canal as column, so a rib is
    cut wherever the floods happen to meet, 35-65 mm out (or not at all where the scan ends
    before the rib leaves the corridor), and its head and neck (against the body's side and in
    front of the transverse process) stay in the mask. Here the column's bone is flooded again,
    through the same black top-hat landscape, from a narrow core (the canal's ring within
    RING_MM, the body and the spinous process within MIDLINE_CORE_MM of the canal's line) and
    from the ribs:

    - thin, small pieces of other bone (no voxel deeper than RIB_HALF_MM, at most
      RIB_CORRIDOR_ML; the iliac bones and the skull are thicker or larger) that touch the
      column and reach RIB_SIDE_MM to its side;
    - the column's own thin bone beyond RIB_SIDE_MM that runs RIB_FAR_SPAN_MM along the body (or
      is cut by the scan's end, so may run farther) and touches no iliac bone (no vertebra
      reaches that far; a lumbar transverse process' tip is shorter, and the sacral alae lie
      against the iliac bones): a rib the first flood took whole.

    The two floods meet in the costovertebral and costotransverse joint lines where those show,
    so the transverse process stays with the vertebra and the rib goes. ``below``: under a skull,
    the slice above which the skull's base lies (no rib there). Where no rib is seen nothing
    changes."""
    sz, sy, sx = spacing
    nz, ny, nx = column.shape
    offsets = np.full((nz, nx), np.nan)  # mm to the side of the canal's line, per slice
    for z, (cy, cx) in centres.items():
        offsets[z] = np.abs(np.arange(nx) - cx) * sx
    with np.errstate(invalid="ignore"):
        lateral = offsets > MIDLINE_CORE_MM
        far = offsets > RIB_SIDE_MM
    pieces, count = ndimage.label(other)
    touch = _cross_dilate(column) & other
    touching = np.unique(pieces[touch & lateral[:, None, :]])
    thin = np.zeros(count + 1, bool)  # a rib
    thick = np.zeros(count + 1, bool)  # an iliac bone, the skull: thick or large
    boxes = ndimage.find_objects(pieces)
    for piece in touching[touching > 0]:
        box = tuple(slice(max(0, b.start - 1), b.stop + 1) for b in boxes[piece - 1])
        own = pieces[box] == piece
        large = np.count_nonzero(own) * sz * sy * sx > RIB_CORRIDOR_ML * 1000.0
        if large or ndimage.distance_transform_edt(own, sampling=spacing).max() > RIB_HALF_MM:
            thick[piece] = True
            continue
        if below is not None and box[0].stop - 1 > below:
            continue  # the skull's base (under a skull the column's flood starts below it)
        z, _, xi = np.nonzero(own)
        thin[piece] = np.nanmax(offsets[z + box[0].start, xi + box[2].start], initial=0.0) >= RIB_SIDE_MM
    ribs = thin[pieces] & (pieces > 0)
    # the column's own bone far out: a rib the first flood took whole
    outer, n = ndimage.label(column & far[:, None, :])
    beside_thick = np.unique(outer[ndimage.binary_dilation(thick[pieces] & (pieces > 0)) & (outer > 0)])
    for i, box in enumerate(ndimage.find_objects(outer), start=1):
        if box is None or i in beside_thick:
            continue
        cut = box[0].start == 0 or box[0].stop == nz  # the scan's end cuts it: a rib may be longer
        if (box[0].stop - box[0].start) * sz < RIB_FAR_SPAN_MM and not cut:
            continue
        if below is not None and box[0].stop - 1 > below:
            continue
        own = outer[box] == i
        if ndimage.distance_transform_edt(np.pad(own, 1), sampling=spacing).max() <= RIB_HALF_MM:
            ribs[box] |= own
    if not ribs.any():
        return column
    zs = np.flatnonzero(ribs.any(axis=(1, 2)))
    reach = int(np.ceil(30.0 / sz))  # a rib's head lies within a vertebra of where it is seen
    part = slice(max(0, zs[0] - reach), zs[-1] + reach + 1)
    col, rib = column[part], ribs[part]
    local = {z - part.start: c for z, c in centres.items() if part.start <= z < part.stop}
    core = _ring(col.shape, local, spacing, RING_MM) | ~lateral[part][:, None, :]
    markers = np.zeros(col.shape, np.int32)
    markers[col & core] = 1
    markers[rib] = 2
    split = watershed(landscape[part], markers, mask=col | rib)
    out = column.copy()
    out[part] = col & (split != 2)
    return out


RIB_FAR_SPAN_MM = 15.0
"""The column's thin bone beyond RIB_SIDE_MM that runs this far along the body is a rib (the first
ribs fall steeply from their heads; a lumbar transverse process' tip is 5-10 mm tall)."""


def _cancellous(column, smooth, outside, steps):
    """The column's bone with its cancellous bone filled (see the module doc, step 5): closed and
    filled in axial planes, filled in coronal and sagittal ones where that adds no disc values,
    ``outside`` left out, the partial-volume rim trimmed."""
    s = smooth
    disk = np.zeros((1, 5, 5), bool)
    yy, xx = np.mgrid[-2:3, -2:3]
    disk[0] = yy**2 + xx**2 <= 4
    closed = ndimage.binary_closing(np.pad(column, ((0, 0), (3, 3), (3, 3))), disk)[:, 3:-3, 3:-3]
    across = _fill_planes(column, 1) | _fill_planes(column, 2) if steps.fill_across else column
    disc_like = (s > DISC_HU[0]) & (s < DISC_HU[1])  # enclosed between two endplates: a disc
    filled = _fill_planes(closed, 0) | (across & ~disc_like) | column
    filled &= ~outside
    if steps.trim_rim:
        rim = filled & ~ndimage.binary_erosion(filled, ndimage.generate_binary_structure(3, 2))
        filled &= ~(rim & (s < RIM_HU))
    return filled


def _beside_ilia(bone, centres, spacing):
    """Per slice: whether large bone lies on both sides of the column (over 600 mm2 on each side,
    55-110 mm from the canal, within 50 mm of its front-back level): the iliac bones, or the
    scapulae; ribs are thin. ``_sacral_marrow`` tells the two apart by contact."""
    sz, sy, sx = spacing
    out = np.zeros(bone.shape[0], bool)
    near, far, half = int(55.0 / sx), int(110.0 / sx), int(50.0 / sy)
    for z, (cy, cx) in centres.items():
        rows = bone[z, max(0, cy - half) : cy + half + 1]
        left = np.count_nonzero(rows[:, cx + near : cx + far + 1]) * sx * sy
        right = np.count_nonzero(rows[:, max(0, cx - far) : max(0, cx - near + 1)]) * sx * sy
        out[z] = min(left, right) > 600.0
    return out


ILIUM_HALF_MM = 6.0
"""Beside the sacroiliac joint the ilium is at least this far from its edge inwards (12 mm across;
a rib's section is thinner)."""


def _sacral_marrow(column, other, beside_ilia, centres, spacing):
    """The fatty marrow of the sacrum: in slices where both iliac bones lie beside the column
    (or, where they leave the field of view, bone at least ILIUM_HALF_MM thick) and touch it (a
    piece of other bone of at least 300 mm2 within 9 mm of the column on each side: the
    sacroiliac joints; ribs are smaller and thinner, scapulae do not touch), the holes of the
    column closed over 15 mm, and so in the column's slices below them (S3 to the coccyx) where
    it ends within SACRUM_BELOW_JOINTS_MM of them. The sacral alae hold marrow near fat (under 60 HU)
    behind thin cortex, open to the outside through the sacral foramina, so neither a threshold
    nor a plain hole filling keeps them. Out at the joints the alae's cortex may have gone to the
    iliac bones' flood, so there (from ALA_BELOW_TOP_MM below the joints' top down) what the
    column and the iliac bones enclose together is filled too, within ALA_REACH_MM of the
    column's closed outline, less the iliac bones' own marrow."""
    sz, sy, sx = spacing
    nz, ny, nx = column.shape
    slices = []
    for z in sorted(centres):
        if not 0 <= z < nz or not column[z].any() or not other[z].any():
            continue
        pieces, count = ndimage.label(other[z])
        areas = np.bincount(pieces.ravel(), minlength=count + 1) * sy * sx
        large = (areas >= 300.0)[pieces] & (pieces > 0)  # an iliac bone, not a rib's cross-section
        if not beside_ilia[z]:
            # the iliac wings may lie outside a narrow field of view: then the joint's own side,
            # thick bone (a rib's section is 5-8 mm thick, the ilium beside the joint 12 mm and more)
            depth = ndimage.distance_transform_edt(large, sampling=(sy, sx))
            thick = np.zeros(count + 1, bool)
            thick[np.unique(pieces[depth >= ILIUM_HALF_MM])] = True
            large &= thick[pieces]
        touching = column[z] & _disk_filter(large, 9.0 / sx)
        xs = np.nonzero(touching)[1]
        cx = centres[z][1]
        if np.count_nonzero(xs > cx) >= 3 and np.count_nonzero(xs < cx) >= 3:
            slices.append(z)
    marrow = np.zeros(column.shape, bool)
    if not slices:
        return marrow
    # the joints are one stretch of slices: where one side's contact is missed inside it (noise,
    # a gap in the joint's cortex) the slice is sacral all the same
    slices = [z for z in range(min(slices), max(slices) + 1) if column[z].any()]
    # the sacrum goes on below its joints (S3 to the coccyx), as thin cortex round fatty marrow
    below = [z for z in range(min(slices)) if column[z].any()]
    if below and (min(slices) - below[0]) * sz <= SACRUM_BELOW_JOINTS_MM:
        slices = below + slices
    radius = max(1, int(round(15.0 / sx)))
    pad = radius + 1
    part = np.pad(column[slices], ((0, 0), (pad, pad), (pad, pad)))
    closed = _disk_filter(_disk_filter(part, radius), radius, grow=False)[:, pad:-pad, pad:-pad]  # a closing
    marrow[slices] = _fill_planes(closed, 0) & ~other[slices] & ~column[slices]
    # the alae reach out to the joints: what the column and the iliac bones enclose together,
    # less the iliac bones' own marrow, within ALA_REACH_MM of the column's outline, and not in
    # the joints' top ALA_BELOW_TOP_MM (L5's transverse processes lie beside the iliac crests)
    top = max(slices) - ALA_BELOW_TOP_MM / sz
    low = [i for i, z in enumerate(slices) if z <= top]
    if low:
        zs = [slices[i] for i in low]
        beside = other[zs]
        reach = _disk_filter(closed[low], ALA_REACH_MM / sx)
        ala = _fill_planes(closed[low] | beside, 0) & ~_fill_planes(beside, 0) & reach
        marrow[zs] |= ala & ~beside & ~column[zs]
    return marrow


ALA_REACH_MM = 9.0
"""The sacral alae's marrow reaches at most this far beyond the column's closed outline, out to
the sacroiliac joints."""

ALA_BELOW_TOP_MM = 15.0
"""...filled only this far below the joints' highest slice and lower."""

SACRUM_BELOW_JOINTS_MM = 90.0
"""The sacrum and coccyx reach at most this far below the sacroiliac joints' lowest slice; a
column that goes on farther below bone touching it on both sides (the occipital condyles over
C1) is no sacrum."""


def _landscape(smooth):
    """Where the watershed's floods meet: dark lines between bright bone (a black top-hat over
    3 voxels, about 9 mm), i.e. the joint spaces, not the dimmest cancellous bone."""
    return ndimage.black_tophat(smooth, size=(3, 3, 3))


def _vessels(work, spacing):
    """Bright blood (contrast) and what is in it, on the working grid.

    Candidates are homogeneous (3 x 3 in-plane standard deviation below 1.5 times the noise, at
    least 25 HU) regions of 150-600 HU, at least 6 mm thick. Cancellous bone can look like that
    in places, but it lies inside a brighter cortex; a vessel, even one flush against a vertebral
    body, is mostly surrounded by darker tissue. So a candidate region (3-D) is a vessel when
    more than half of the voxels 6-12 mm outside it are 100 HU darker than it, and it holds at
    least 0.3 mL and runs VESSEL_LENGTH_MM along the body (one body's cancellous bone is shorter).
    It is then grown out to its wall (up to 6 mm, through voxels within 60 HU of
    its level, or metal: a stent's struts, >= 1200 HU), and its partial-volume ring is added.
    """
    sz, sy, sx = spacing
    plain = work < METAL_HU  # the struts of a stent must not count as texture
    weight = plain.astype(np.float32)
    values = np.where(plain, work, 0.0).astype(np.float32)
    size = (1, 3, 3)
    count = np.maximum(ndimage.uniform_filter(weight, size), 1e-3)
    mean = ndimage.uniform_filter(values, size) / count
    spread = np.sqrt(np.maximum(ndimage.uniform_filter(values * values, size) / count - mean * mean, 0.0))
    soft = (mean > -50.0) & (mean < 100.0)
    noise = float(np.percentile(spread[soft], 25)) if soft.any() else 10.0  # the quiet quarter
    candidate = (mean >= VESSEL_HU[0]) & (mean <= VESSEL_HU[1]) & plain
    candidate &= spread < max(25.0, 1.5 * noise)
    candidate = _disk_filter(_disk_filter(candidate, 3.0 / sx, grow=False), 3.0 / sx)  # an opening
    labels, n = ndimage.label(candidate)
    if n == 0:
        return candidate
    cross = ndimage.generate_binary_structure(3, 1)
    inner = _disk_filter(candidate, 6.0 / sx)  # the vessel's own edge: not homogeneous
    ring = _disk_filter(candidate, 12.0 / sx) & ~inner & plain
    owner = _disk_filter(labels, 12.0 / sx, mode="reflect")[ring]
    voxels = np.bincount(labels.ravel(), minlength=n + 1)
    level = np.bincount(labels.ravel(), weights=work.ravel(), minlength=n + 1) / np.maximum(voxels, 1)
    darker = work[ring] < level[owner] - 100.0
    around = np.bincount(owner, minlength=n + 1)
    fraction = np.bincount(owner, weights=darker, minlength=n + 1) / np.maximum(around, 1)
    big = voxels * sz * sy * sx >= 300.0
    # ...and runs along the body: a vessel is a tube, while the cancellous bone of one body ends
    # at its endplates (the discs between are darker than the candidates' 150 HU)
    # (pieces of one vessel count together: those that shift a little from slice to slice, and
    # those apart by up to 9 mm of bright blood or metal, which a stent's struts or a kink make
    # inhomogeneous; the discs between two bodies are darker)
    gap = max(1, int(round(9.0 / sz)))
    bridge = ndimage.binary_closing(candidate, np.ones((gap + 2, 1, 1), bool)) & (work >= VESSEL_HU[0])
    groups, count = ndimage.label(_disk_filter(candidate | bridge, 12.0 / sx))
    extent = np.zeros(count + 1, np.intp)
    for i, box in enumerate(ndimage.find_objects(groups), start=1):
        if box is not None:
            extent[i] = box[0].stop - box[0].start
    group_of = np.zeros(n + 1, np.intp)
    group_of[labels[candidate]] = groups[candidate]
    long = extent[group_of] * sz >= VESSEL_LENGTH_MM
    keep = (fraction > 0.5) & big & long
    keep[0] = False
    vessel = keep[labels]
    if not vessel.any():
        return vessel
    # out to the vessel's wall: up to 6 mm into voxels within 60 HU of its level (or metal),
    # then the partial-volume ring; a cortex (brighter) stops it
    similar = np.abs(work - level[_disk_filter(labels * keep[labels], 12.0 / sx, mode="reflect")]) < 60.0
    similar = (similar & (work < 400.0)) | ~plain
    grown = ndimage.binary_dilation(vessel, cross, iterations=max(1, int(round(6.0 / sx))), mask=similar)
    return grown | (ndimage.binary_dilation(grown, cross) & ((work < VESSEL_HU[0]) | ~plain))


def _disk(radius):
    """In-plane disk (1, n, n) of ``radius`` voxels (at least 1)."""
    r = max(1, int(round(radius)))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (yy**2 + xx**2 <= r * r)[None]


def _disk_filter(values, radius, grow=True, mode="constant"):
    """The maximum (``grow``) or minimum over the in-plane disk of :func:`_disk` round every voxel
    (the last two axes): for a bool array scipy's binary_dilation or binary_erosion by the disk
    (outside the array is background, mode "constant"), for numbers its grey_dilation (mode
    "reflect"). The disk is the union of the rectangles as wide as its rows, each two 1-D
    filters; the union's maximum (or minimum) is theirs."""
    disk = _disk(radius)[0]
    r = disk.shape[0] // 2
    half = [(np.count_nonzero(disk[r + h]) - 1) // 2 for h in range(r + 1)]  # half-width of row h
    data = values.view(np.uint8) if values.dtype == bool else values
    filter1d = ndimage.maximum_filter1d if grow else ndimage.minimum_filter1d
    out = None
    for h in range(r + 1):
        if h < r and half[h + 1] == half[h]:
            continue  # this rectangle lies in the taller one of the next row
        part = filter1d(data, 2 * h + 1, axis=-2, mode=mode) if h else data
        part = filter1d(part, 2 * half[h] + 1, axis=-1, mode=mode) if half[h] else part
        out = part if out is None else (np.maximum if grow else np.minimum)(out, part, out=out)
    return out.view(bool) if values.dtype == bool else out


def _bbox_of(mask, pad=0):
    """The bounding box of a non-empty mask (as :func:`.._input._bbox`), widened by ``pad``."""
    return [slice(max(0, s.start - pad), min(n, s.stop + pad)) for s, n in zip(_bbox(mask), mask.shape)]
