"""The column's axis and its intervertebral discs, on the levels' grid (about 1.5 mm, axes
superior, posterior, left).

The axis runs through the vertebral bodies: per slice, the centroid of the column's mask weighted
by the fourth power of its in-plane distance to the mask's edge (the body is the thickest part of
a vertebra, so the weight lands there, not in the posterior elements), smoothed along the column.
A disc is a plane across the axis where a disk the size of the body's core holds little of the
mask, or is darker than the endplates on both sides (:func:`disc_scores`). The plane is searched
over tilts about the axis' own tangent (lordosis puts the L5-S1 disc 30-40 degrees off the axial
plane); the discs are the chain of candidates that keeps the column's rhythm (:func:`disc_chain`).
On thick slices (THICK_SLICE_MM) a thin disc's plane samples both endplates and reads brighter
than the marrow beside it: :func:`ridge` is that cue, :func:`either` the larger of the two."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .._input import _bbox

AXIS_SMOOTH_MM = 12.0
"""Gaussian sigma (mm) of the axis along the column."""

SAGITTAL_TILTS_DEG = np.arange(-40.0, 40.1, 5.0)
CORONAL_TILTS_DEG = np.array([-15.0, 0.0, 15.0])


@dataclass(frozen=True)
class Disc:
    """An intervertebral disc's plane on the working grid: a point (z, y, x in working voxels), its
    unit normal (in mm, pointing superior) and the depth of the dip (0..1)."""

    point: np.ndarray
    normal: np.ndarray
    depth: float
    z: int  # the axis slice it was found at


def body_axis(mask, spacing):
    """Per working slice, the (y, x) of the column's axis (voxels, float; NaN outside the column)
    and the body's core radius (mm).

    Returns
    -------
    axis : float ndarray (nz, 2)
        Smoothed centre line, interpolated across slices where the mask is thin and extrapolated
        flat beyond its ends (NaN where there is no mask at all above or below).
    radius_mm : float
        0.7 times the median (over slices) of the largest in-plane distance to the mask's edge,
        clipped to 4-12 mm: a disk of this radius lies inside a body.
    """
    sz, sy, sx = spacing
    nz = mask.shape[0]
    centre = np.full((nz, 2), np.nan)
    depth = np.zeros(nz)
    yy, xx = np.mgrid[: mask.shape[1], : mask.shape[2]]
    for z in range(nz):
        box = _bbox(mask[z])
        if box is None:
            continue
        # the nearest background voxel of any mask voxel lies within the mask's box widened by one
        # (any farther one is farther than its projection onto that box's rim, background too)
        box = tuple(slice(max(0, b.start - 1), b.stop + 1) for b in box)
        d = np.zeros(mask.shape[1:])
        d[box] = ndimage.distance_transform_edt(mask[z][box], sampling=(sy, sx))
        depth[z] = d.max()
        if depth[z] < 3.0:
            continue
        w = d**4
        centre[z] = (w * yy).sum() / w.sum(), (w * xx).sum() / w.sum()
    good = np.flatnonzero(~np.isnan(centre[:, 0]))
    if good.size == 0:
        return centre, 0.0
    zs = np.arange(nz)
    axis = np.stack([np.interp(zs, good, centre[good, k]) for k in range(2)], axis=1)
    sigma = AXIS_SMOOTH_MM / sz
    axis = np.stack([ndimage.gaussian_filter1d(axis[:, k], sigma, mode="nearest") for k in range(2)], axis=1)
    present = mask.any(axis=(1, 2))
    first, last = np.flatnonzero(present)[[0, -1]]
    axis[:first] = np.nan
    axis[last + 1 :] = np.nan
    radius = float(np.clip(0.7 * np.median(depth[good]), 4.0, 12.0))
    return axis, radius


def _tangents(axis, spacing):
    """Unit tangent (mm, pointing superior) of the axis per slice, in (z, y, x) components."""
    sz, sy, sx = spacing
    t = np.zeros((axis.shape[0], 3))
    t[:, 0] = sz
    t[:, 1] = np.gradient(axis[:, 0]) * sy
    t[:, 2] = np.gradient(axis[:, 1]) * sx
    t[np.isnan(t).any(axis=1)] = (1.0, 0.0, 0.0)
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def _rotation(about, degrees):
    """Rotation matrix (3 x 3, (z, y, x) components) about a unit vector."""
    a = np.radians(degrees)
    k = np.asarray(about, float)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * cross + (1 - np.cos(a)) * cross @ cross


def _disk_offsets(radius_mm, step_mm):
    """Points (n, 2) of a disk of ``radius_mm`` on a polar grid of about ``step_mm``."""
    points = [(0.0, 0.0)]
    for r in np.arange(step_mm, radius_mm + 1e-6, step_mm):
        count = max(6, int(round(2 * np.pi * r / step_mm)))
        angles = np.arange(count) * 2 * np.pi / count
        points += list(zip(r * np.cos(angles), r * np.sin(angles)))
    return np.array(points)


def _tilt_coefficients():
    """Each candidate normal as (a, b, c) in the frame (tangent, left, front): the tangent tilted
    by each sagittal angle about the left axis and each coronal angle about the front one."""
    e = np.eye(3)  # tangent, left, front as the frame's own axes
    out = [
        _rotation(e[1], s) @ _rotation(e[2], c) @ e[0] for s in SAGITTAL_TILTS_DEG for c in CORONAL_TILTS_DEG
    ]
    return np.array(out)


_TILTS = None


def _normals(t):
    """Candidate plane normals (k, 3): the tangent ``t`` tilted in the sagittal and coronal planes."""
    global _TILTS
    if _TILTS is None:
        _TILTS = _tilt_coefficients()
    left = np.array([0.0, 0.0, 1.0]) - t[2] * t
    left /= np.linalg.norm(left)
    front = np.cross(t, left)
    return _TILTS @ np.stack([t, left, front])


def _planes_points(centre_mm, normals, offsets, scale, shifts_mm=None):
    """The disk ``offsets`` (m, 2) mm in the plane through ``centre_mm`` with each normal (k, 3)
    (``centre_mm`` (3,), or one per normal, (k, 1, 3)), as working-voxel coordinates (3, k * m);
    with ``shifts_mm`` (s,), the planes moved that far along their normals, one after the other
    (3, s * k * m), the planes' in-plane axes computed once."""
    left = np.array([0.0, 0.0, 1.0])[None] - normals[:, 2:3] * normals
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    u = np.cross(normals, left)
    if shifts_mm is not None:
        centre_mm = centre_mm + np.asarray(shifts_mm, float)[:, None, None, None] * normals[None, :, None, :]
    centre_mm = np.asarray(centre_mm, float)
    # one coordinate at a time, straight into the (3, n) layout the interpolation reads
    out = np.empty((3,) + np.broadcast_shapes(centre_mm.shape[:-1], (len(normals), len(offsets))))
    for c in range(3):
        np.add(centre_mm[..., c], offsets[:, 0] * left[:, None, c], out=out[c])
        out[c] += offsets[:, 1] * u[:, None, c]
        out[c] /= scale[c]
    return out.reshape(3, -1)


def enclosed(hu, point, normal, spacing, reach_mm=40.0, bone_hu=150.0, rays=16):
    """The fraction of ``rays`` rays in the plane (through ``point``, working voxels, with
    ``normal``) that meet bone within ``reach_mm``: near 1 in a hole inside a vertebral body
    (its cortex all round), lower across a disc (the annulus is soft; only the posterior arch)."""
    scale = np.array(spacing)
    centre_mm = np.asarray(point) * scale
    step = min(spacing)
    radii = np.arange(step, reach_mm + 1e-6, step)
    angles = np.arange(rays) * 2 * np.pi / rays
    offsets = np.array([(r * np.cos(a), r * np.sin(a)) for a in angles for r in radii])
    values = ndimage.map_coordinates(
        hu, _planes_points(centre_mm, np.asarray(normal, float)[None], offsets, scale), order=1, cval=-1000.0
    ).reshape(rays, radii.size)
    return float(np.mean((values >= bone_hu).any(axis=1)))


def disk_means(hu, point, normal, radius_mm, spacing, shifts_mm):
    """Mean HU of the body-core disk (``radius_mm``) in the plane through ``point`` (working
    voxels) with each ``normal`` ((3,) or (k, 3)), moved ``shifts_mm`` along it: (s, k). With
    several points (c, 3), each with its own normals (c, k, 3): (s, c, k), from one sampling."""
    scale = np.array(spacing)
    disk = _disk_offsets(radius_mm, min(spacing))
    shifts = np.asarray(shifts_mm, float)
    centre_mm, normals = _per_normal(point, normal, scale)
    coords = _planes_points(centre_mm, normals, disk, scale, shifts)
    values = ndimage.map_coordinates(hu, coords, order=1, cval=-1000.0)
    planes = np.shape(normal)[:-1] or (1,)  # (k,), or (c, k) for several points
    return values.reshape(shifts.size, *planes, disk.shape[0]).mean(axis=-1)


def _per_normal(point, normal, scale):
    """The plane centres (mm) and normals (k, 3) for :func:`_planes_points`: one centre, or, for
    points (c, 3) with normals (c, k, 3), each point's centre repeated for its k normals."""
    point = np.asarray(point)
    normals = np.asarray(normal, float)
    if point.ndim == 1:
        return point * scale, np.atleast_2d(normals)
    per_point = normals.shape[1]
    return np.repeat(point * scale, per_point, axis=0)[:, None, :], normals.reshape(-1, 3)


def valley(hu, point, normal, radius_mm, spacing, offsets_mm=(3.0, 6.0)):
    """How much darker (HU) the disk at the plane is than the endplates on both sides of it: the
    smaller of the brightest disk mean within ``offsets_mm`` above and below, minus the plane's.
    ``normal`` may be one (3,) or several (k, 3) normals; the result is a float or a (k,) array."""
    means = disk_means(hu, point, normal, radius_mm, spacing, [0.0, *offsets_mm, *(-d for d in offsets_mm)])
    k = len(offsets_mm)
    above = means[1 : 1 + k].max(axis=0)
    below = means[1 + k :].max(axis=0)
    out = np.minimum(above, below) - means[0]
    return float(out[0]) if np.ndim(normal) == 1 else out


THICK_SLICE_MM = 4.0
"""Slices this thick or more cannot resolve a thin disc (3-6 mm: a cervical disc, a degenerate
lumbar one) between its endplates: a slice near it samples the endplates' cortex, and the disc's
plane reads brighter than the marrow of the bodies beside it (a ridge, :func:`ridge`), or, where
a slice falls inside a taller disc, darker (the valley)."""

RIDGE_OFFSETS_MM = (5.0, 10.0)
"""On thick slices, the marrow beside a disc is looked for this far above and below its plane
(within the bodies, 12-30 mm tall, clear of the endplates)."""


def ridge(hu, point, normal, radius_mm, spacing, offsets_mm=RIDGE_OFFSETS_MM):
    """How much brighter (HU) the disk at the plane is than the marrow on both sides of it: the
    plane's disk mean less the larger of the darkest disk mean within ``offsets_mm`` above and
    below. As :func:`valley`, for one (3,) or several (k, 3) normals."""
    means = disk_means(hu, point, normal, radius_mm, spacing, [0.0, *offsets_mm, *(-d for d in offsets_mm)])
    k = len(offsets_mm)
    above = means[1 : 1 + k].min(axis=0)
    below = means[1 + k :].min(axis=0)
    out = means[0] - np.maximum(above, below)
    return float(out[0]) if np.ndim(normal) == 1 else out


def mask_gap(mask, point, normal, radius_mm, spacing):
    """The part (0..1) of a body-core disk in the plane (through ``point``, working voxels, with
    ``normal``) that is not in the mask."""
    scale = np.array(spacing)
    disk = _disk_offsets(radius_mm, min(spacing))
    coords = _planes_points(np.asarray(point) * scale, np.asarray(normal, float)[None], disk, scale)
    return 1.0 - float(ndimage.map_coordinates(mask.astype(np.float32), coords, order=1, cval=0.0).mean())


def either(hu, point, normal, radius_mm, spacing):
    """The larger of :func:`valley` and :func:`ridge`: a plane unlike the bodies on both sides."""
    return np.maximum(
        valley(hu, point, normal, radius_mm, spacing), ridge(hu, point, normal, radius_mm, spacing)
    )


VALLEY_SCALE_HU = 150.0
"""A disc plane's HU valley (endplates minus disc) counts as much as an empty disk at this depth."""

DISC_SCORE_MIN = 0.3
"""A plane scoring below this (disc score, see :func:`disc_scores`) is no disc candidate (the
chain takes one under DISC_COST only where the column's rhythm asks for it)."""

PITCH_MM = (11.0, 55.0)
"""Disc to disc along the axis: from the cervical spine's 13-17 mm to the lumbar spine's 35-45 mm."""

PITCH_CHANGE = 0.35
"""A change of the pitch from one vertebra to the next costs 0.25 / PITCH_CHANGE disc-score units per
unit of |log| change (:func:`disc_chain`): a vertebra 30% taller than the one below costs 0.19, one
twice as tall 0.50, as much as a disc of 1.0 gains beyond DISC_COST."""

END_CLEAR_MM = 6.0
"""A disc lies at least this far inside the column's ends (a vertebra above it and one below)."""

DISC_COST = 0.5

TILT_COST = 0.15
"""Choosing a disc's plane, a tilt of the largest searched angle off the axis' tangent costs this
(disc-score units, growing with the square of the angle): a disc lies nearly square to the column
between its bodies; on thick slices a steep plane otherwise threads the partial-volume gaps."""
"""What a disc must score beyond to be worth adding to the chain."""


def disc_scores(hu, mask, axis, radius_mm, spacing, contrast=valley):
    """How much each plane across the axis looks like a disc, at its best tilt, per slice.

    Two cues, added: the part of a body-core disk that is not in the mask (lumbar and thoracic
    discs, 60-120 HU, are left out of the spine's mask), and how much darker the disk is than
    the endplates 3-6 mm above and below it, in units of VALLEY_SCALE_HU (cervical discs at
    1.5 mm read 200-360 HU, inside the mask, but the endplates beside them are brighter still).
    Within a body neither cue is strong: the mask is full and cancellous bone is as bright as
    the bone 3-6 mm away. ``contrast`` is the HU cue (:func:`valley`; :func:`ridge` on thick
    slices, where the disc's plane samples its endplates).

    Returns
    -------
    score : float ndarray (nz,)
        NaN where the axis is undefined.
    normals : float ndarray (nz, 3)
        The tilt of the best plane (mm, (z, y, x) components, pointing superior).
    """
    sz, sy, sx = spacing
    scale = np.array([sz, sy, sx])
    offsets = _disk_offsets(radius_mm, min(sy, sx, 3.0))
    fraction = mask.astype(np.float32)
    nz = mask.shape[0]
    score = np.full(nz, np.nan)
    normals = np.zeros((nz, 3))
    tangents = _tangents(axis, spacing)
    defined = np.flatnonzero(~np.isnan(axis[:, 0]))
    if defined.size == 0:
        return score, normals
    points = np.stack([np.array([z, axis[z, 0], axis[z, 1]]) for z in defined])
    planes_at = np.stack([_normals(tangents[z]) for z in defined])
    # the mask's fraction and the HU cue of every slice's planes, sampled a batch of slices at a
    # time (one interpolation call each instead of several per slice)
    f_at, dark_at = [], []
    for i in range(0, defined.size, _BATCH_SLICES):
        p, planes = points[i : i + _BATCH_SLICES], planes_at[i : i + _BATCH_SLICES]
        coords = _planes_points(*_per_normal(p, planes, scale), offsets, scale)
        f = ndimage.map_coordinates(fraction, coords, order=1, cval=0.0)
        f_at.append(f.reshape(*planes.shape[:2], -1).mean(axis=-1))
        dark_at.append(np.clip(contrast(hu, p, planes, radius_mm, spacing), 0.0, None) / VALLEY_SCALE_HU)
    f_at, dark_at = np.concatenate(f_at), np.concatenate(dark_at)
    for i, z in enumerate(defined):
        point, planes, f, dark = points[i], planes_at[i], f_at[i], dark_at[i]
        s = (1.0 - f) + dark
        off_axis = np.degrees(np.arccos(np.clip(planes @ tangents[z], -1.0, 1.0))) / SAGITTAL_TILTS_DEG[-1]
        k = int(np.argmax(s - TILT_COST * off_axis**2))
        # a disc lies between two bodies: the mask's gap counts only as far as the mask fills the
        # disk on both sides of it (a stretch of column the mask missed is no disc at every slice)
        between = _bodies_beside(fraction, point * scale, planes[k], offsets, scale)
        score[z] = (1.0 - f[k]) * between + dark[k]
        normals[z] = planes[k]
    return score, normals


_BATCH_SLICES = 32
"""Slices whose disc planes are sampled in one interpolation call (about 2 M points)."""


BODY_OFFSETS_MM = (3.0, 6.0, 9.0)
"""A disc's bodies are looked for this far above and below its plane (a disc is 4-12 mm tall)."""


def _bodies_beside(fraction, centre_mm, normal, offsets, scale):
    """The smaller, of above and below the plane, of the fullest disk of the mask within
    BODY_OFFSETS_MM of it (0..1)."""
    shifts = np.array([*BODY_OFFSETS_MM, *(-d for d in BODY_OFFSETS_MM)])
    centres = centre_mm[None, None, :] + shifts[:, None, None] * normal[None, None, :]
    normals = np.repeat(normal[None], shifts.size, axis=0)
    coords = _planes_points(centres, normals, offsets, scale)
    f = ndimage.map_coordinates(fraction, coords, order=1, cval=0.0).reshape(shifts.size, -1).mean(axis=1)
    k = len(BODY_OFFSETS_MM)
    return float(min(f[:k].max(), f[k:].max()))


MISSED_DISC_COST = 0.25
"""A chain may pass over one disc that scores no candidate (a thin or degenerate disc seen on
thick slices, less dark than the 3-6 mm beside it): two discs up to twice PITCH_MM apart, at this
cost, their pitch counted as half the gap; the levels' rhythm then looks for the missed disc
(:func:`spinevtk.segment.levels._regular`). Without it the chain broke there and kept only its
longer part."""


def disc_chain(score, normals, axis, spacing):
    """The discs: the chain of disc candidates (local maxima of ``score`` at DISC_SCORE_MIN or
    more) that scores best, where a chain's score is the sum of its discs' scores less
    DISC_COST each, less PITCH_CHANGE-weighted changes of the pitch between neighbours (the
    vertebrae's heights change slowly along the column), with every pitch within PITCH_MM. A
    dip inside a body (a vascular channel, a Schmorl node) is passed over when it would break
    the column's rhythm; a weak disc is taken when the rhythm asks for it; one that scores too
    little to be a candidate may be passed over (MISSED_DISC_COST)."""
    sz = spacing[0]
    s = np.where(np.isnan(score), -np.inf, score)
    zs = [z for z in range(s.size) if s[z] >= DISC_SCORE_MIN and s[z] >= s[max(0, z - 1) : z + 2].max()]
    # plateaus: keep the first slice of equal neighbours; a disc has a vertebra on both sides
    zs = [z for i, z in enumerate(zs) if i == 0 or z - zs[i - 1] > 1]
    defined = np.flatnonzero(np.isfinite(s))
    end = int(round(END_CLEAR_MM / sz))
    zs = [z for z in zs if defined[0] + end <= z <= defined[-1] - end]
    n = len(zs)
    if n == 0:
        return []
    lo, hi = PITCH_MM[0] / sz, PITCH_MM[1] / sz

    def pitch(gap):  # beyond the tallest vertebra, two vertebrae with the disc between them missed
        return gap if gap <= hi else gap / 2.0

    gain = np.array([s[z] - DISC_COST for z in zs])
    # best[j, i]: the best chain whose last two discs are j < i; start[i]: i alone
    best = np.full((n, n), -np.inf)
    back = np.full((n, n), -1, int)
    for i in range(n):
        for j in range(i):
            gap = zs[i] - zs[j]
            if not lo <= gap <= 2 * hi:
                continue
            skip = MISSED_DISC_COST if gap > hi else 0.0
            value = gain[j] + gain[i] - skip  # j starts the chain
            prev = -1
            for k in range(j):
                if best[k, j] == -np.inf:
                    continue
                change = abs(np.log(pitch(gap) / pitch(zs[j] - zs[k])))
                candidate = best[k, j] + gain[i] - skip - change / PITCH_CHANGE * 0.25
                if candidate > value:
                    value, prev = candidate, k
            best[j, i], back[j, i] = value, prev
    single = int(np.argmax(gain))
    if not np.isfinite(best).any() or best.max() <= gain[single]:
        chain = [single] if gain[single] > 0 else []
    else:
        j, i = np.unravel_index(int(np.argmax(best)), best.shape)
        chain = [i, j]
        while back[j, i] >= 0:
            j, i = back[j, i], j
            chain.append(j)
        chain = sorted(chain)
    return [
        Disc(
            point=np.array([zs[c], axis[zs[c], 0], axis[zs[c], 1]]),
            normal=normals[zs[c]],
            depth=float(s[zs[c]]),
            z=int(zs[c]),
        )
        for c in chain
    ]
