"""The spinal canal's centre line from a spine mask, in patient mm.

The canal is what the spine method tracks (:mod:`spinevtk.segment.spine.canal`): soft tissue
enclosed by bone, mirror-symmetric, a vertebral body in front. Here the bone is the spine's mask
alone (a contrast-filled canal, the ribs and the pelvis do not matter), so any mask measures the
same way: the spine method's, another tool's, a reference label map.

1. *Coarse* (3 mm): the mask block-averaged and resampled onto a grid in the patient's axes
   (superior, posterior, left), the canal scored and tracked through the axial slices by the spine
   method's own :func:`~spinevtk.segment.spine.canal._canal_score` and
   :func:`~spinevtk.segment.spine.canal._track`, then smoothed (a quadratic Savitzky-Golay fit
   over 45 mm, which keeps a circular arc).
2. *Fine* (full resolution): every 2 mm along the line, 32 rays in the plane across it meet the
   mask's edge (linear interpolation, sub-voxel); where the ring is closed (28 rays or more, as at
   the pedicles) the canal's centre is the centroid of that polygon. The offsets are smoothed along
   the line and carried across the open stretches (the discs) linearly.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.signal import savgol_filter

from ..errors import ParameterError
from ..segment.spine.canal import _canal_score, _track
from ..segment.spine.frame import _block_mean

WORK_MM = 3.0
"""Spacing (mm) of the coarse grid the canal is tracked on (the spine method's working grid)."""

MARGIN_MM = 30.0
"""The coarse grid covers the mask's bounding box and this much around it."""

SMOOTH_MM = 45.0
"""Window (mm) of the quadratic fit that smooths the line."""

RAY_MM = 25.0
"""How far a ray from the canal's centre looks for the mask's edge (a canal is 12-25 mm wide)."""

RAYS = 32
CLOSED_RAYS = 28
"""Rays of RAYS that must meet the mask for the ring to count as closed (at the pedicles)."""

FINAL_SIGMA_MM = 5.0
"""Gaussian sigma (mm) of the last smoothing of the fine line."""

STEP_MM = 2.0
"""Spacing (mm) of the fine centres along the line."""


def canal_centreline(spine, grid):
    """The canal's centre line through a spine mask.

    Parameters
    ----------
    spine : bool ndarray (nz, ny, nx)
        The spine (or its levels) on the image's grid.
    grid : spinevtk.measure._input.Grid
        The image's geometry.

    Returns
    -------
    points : ndarray (n, 3)
        Patient mm (LPS), from the column's inferior end to its superior end, STEP_MM apart.
    info : dict
        ``closed_fraction``: the fraction of the fine samples where the ring was closed (their
        centres moved the line); ``coarse_mm``: the coarse grid's spacing.

    Raises
    ------
    ParameterError
        If the mask is empty or shorter than 10 mm along the patient's axis.
    """
    if not spine.any():
        raise ParameterError("seg_or_levels: the spine mask is empty; there is no canal to follow")
    work, lo, step = _coarse_grid(spine, grid)
    bone = work >= 0.5
    present = np.flatnonzero(bone.any(axis=(1, 2)))
    if present.size < 4:
        raise ParameterError("seg_or_levels: the spine mask spans less than 12 mm superior-inferior")
    z0, z1 = int(present[0]), int(present[-1])
    synthetic = np.where(bone, np.float32(1000.0), np.float32(40.0))
    score, _ = _canal_score(synthetic, step)
    path = _track(score, (step, step, step)).astype(float)
    path = _subvoxel(score, path)[z0 : z1 + 1]
    zs = np.arange(z0, z1 + 1, dtype=float)
    coarse = lo + step * np.column_stack([path[:, 1], path[:, 0], zs])  # (L, P, S) world
    coarse = _smooth(coarse, SMOOTH_MM / step)
    line = _by_length(coarse, 1.0)
    mask = spine.astype(np.float32)
    fine, closed = _refine(line, mask, grid)
    fine, closed = _refine(fine, mask, grid)  # again, across the better line: more rings close
    # a Gaussian of FINAL_SIGMA_MM takes out the kinks left where the offsets' interpolation turns
    # (a circle of 250 mm moves inwards by sigma^2 / 2R = 0.05 mm); the ends reflected oddly about
    # their points so that the line keeps its direction there
    pad = int(4 * FINAL_SIGMA_MM / STEP_MM)
    if len(fine) > pad + 2:
        ext = np.concatenate([2 * fine[:1] - fine[pad:0:-1], fine, 2 * fine[-1:] - fine[-2 : -pad - 2 : -1]])
        fine = ndimage.gaussian_filter1d(ext, FINAL_SIGMA_MM / STEP_MM, axis=0)[pad:-pad]
    return fine, {"closed_fraction": closed, "coarse_mm": step}


def _coarse_grid(spine, grid):
    """The mask's fraction per voxel of an LPS grid of WORK_MM: (array (S, P, L), world of voxel 0, step)."""
    box = ndimage.find_objects(spine.view(np.uint8) if spine.dtype == np.bool_ else spine.astype(np.uint8))[0]
    zyx_spacing = grid.spacing[::-1]
    box = tuple(
        slice(max(0, b.start - int(MARGIN_MM / s)), min(n, b.stop + int(MARGIN_MM / s)))
        for b, s, n in zip(box, zyx_spacing, grid.shape)
    )
    factors = tuple(max(1, int(round(WORK_MM / s))) for s in zyx_spacing)
    small = _block_mean(spine[box].astype(np.float32), factors)
    # block index (x, y, z) -> image index: start + f * b + (f - 1) / 2
    f_xyz = np.array(factors[::-1], float)
    start_xyz = np.array([b.start for b in box[::-1]], float)
    block_matrix = grid.matrix @ np.diag(f_xyz)
    block_origin = grid.to_world([start_xyz + (f_xyz - 1) / 2])[0]
    corners = np.array(list(np.ndindex(2, 2, 2)), float) * (np.array(small.shape[::-1]) - 1)
    world = block_origin + corners @ block_matrix.T
    lo, hi = world.min(0), world.max(0)
    step = WORK_MM
    shape_lps = np.maximum(1, np.floor((hi - lo) / step).astype(int) + 1)
    # working (S, P, L) index w -> world lo + step * w[::-1] -> block index (x, y, z) -> array (z, y, x)
    inv = np.linalg.inv(block_matrix)
    swap = np.eye(3)[::-1]
    matrix = swap @ inv @ (step * swap)
    offset = swap @ inv @ (lo - block_origin)
    work = ndimage.affine_transform(
        small,
        matrix,
        offset=offset,
        output_shape=tuple(shape_lps[::-1]),
        order=1,
        cval=0.0,
        output=np.float32,
    )
    return work, lo, step


def _subvoxel(score, path):
    """Each slice's path point moved to the score's centroid over the 3 x 3 voxels around it."""
    nz, ny, nx = score.shape
    out = path.copy()
    for z in range(nz):
        y, x = int(path[z, 0]), int(path[z, 1])
        ys, xs = slice(max(0, y - 1), min(ny, y + 2)), slice(max(0, x - 1), min(nx, x + 2))
        w = score[z, ys, xs].astype(float)
        if w.sum() > 0:
            gy, gx = np.mgrid[ys, xs]
            out[z] = (w * gy).sum() / w.sum(), (w * gx).sum() / w.sum()
    return out


def _smooth(points, window_samples):
    """A quadratic Savitzky-Golay fit along the points (a circular arc stays one)."""
    n = len(points)
    window = int(round(window_samples)) | 1
    window = min(window, n if n % 2 else n - 1)
    if window < 5:
        return points
    return savgol_filter(points, window, 2, axis=0, mode="interp")


def _by_length(points, step_mm):
    """The line through the points (a cubic spline of the chord length) resampled every
    ``step_mm`` of its length, ends kept."""
    from scipy.interpolate import CubicSpline

    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-6])
    points = points[keep]
    s = np.concatenate([[0.0], np.cumsum(seg[seg > 1e-6])])
    if len(points) < 3:
        count = max(2, int(np.ceil(s[-1] / step_mm)) + 1)
        t = np.linspace(0.0, s[-1], count)
        return np.column_stack([np.interp(t, s, points[:, k]) for k in range(3)])
    spline = CubicSpline(s, points, bc_type="natural")
    fine = np.linspace(0.0, s[-1], 10 * len(s))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(spline(fine), axis=0), axis=1))])
    count = max(2, int(np.ceil(arc[-1] / step_mm)) + 1)
    return spline(np.interp(np.linspace(0.0, arc[-1], count), arc, fine))


def frames(points):
    """Unit tangent (superior-going), left-right and front-back vectors (n, 3) along a polyline.

    The left-right vector is the patient's left (+x) made perpendicular to the tangent; the
    front-back one completes a right-handed frame (posterior, for a column running up the body).
    """
    tangent = np.gradient(points, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    return tangent, *_sideways(tangent)


def _sideways(tangent):
    left = np.array([1.0, 0.0, 0.0])
    lateral = left - (tangent @ left)[:, None] * tangent
    lateral /= np.linalg.norm(lateral, axis=1, keepdims=True)
    return lateral, np.cross(tangent, lateral)


def ray_polygon(mask, grid, centre, lateral, front_back, reach_mm=RAY_MM, rays=RAYS, step_mm=0.5):
    """Distances (n, rays) from centres (n, 3) to the mask's edge across the line, NaN where none.

    Ray k leaves at angle ``2 pi k / rays`` from ``lateral`` towards ``front_back``; it ends where
    the linearly interpolated mask first reaches 0.5 (interpolated between samples).
    """
    angles = 2 * np.pi * np.arange(rays) / rays
    direction = (
        np.cos(angles)[None, :, None] * lateral[:, None, :]
        + np.sin(angles)[None, :, None] * front_back[:, None, :]
    )
    radii = np.arange(step_mm, reach_mm + 1e-9, step_mm)
    # voxel index of centre + r * direction: linear in r, so the (n, rays, steps) indices cost no matmul
    inverse = np.linalg.inv(grid.matrix)
    start = grid.to_index(centre)[:, None, None, :]
    heading = (direction @ inverse.T)[:, :, None, :]
    index = start + radii[None, None, :, None] * heading
    values = ndimage.map_coordinates(
        mask, np.moveaxis(index[..., ::-1], -1, 0), order=1, cval=0.0, prefilter=False
    )
    inside = values >= 0.5
    hit = inside.any(axis=2)
    first = np.argmax(inside, axis=2)
    before = np.where(
        first > 0, np.take_along_axis(values, np.maximum(first - 1, 0)[..., None], 2)[..., 0], 0.0
    )
    at = np.take_along_axis(values, first[..., None], 2)[..., 0]
    frac = np.clip((0.5 - before) / np.maximum(at - before, 1e-6), 0.0, 1.0)
    distance = radii[first] - step_mm + frac * step_mm
    distance = np.where(first == 0, radii[0] * np.clip(0.5 / np.maximum(at, 1e-6), 0, 1), distance)
    return np.where(hit, distance, np.nan), angles


def canal_rays(mask, grid, centre, lateral, front_back, reach_mm=RAY_MM, rays=RAYS):
    """:func:`ray_polygon` for a canal: NaN for every ray from a centre inside the mask (no canal
    there) and for a ray longer than LEAK times the median and LEAK_MM (out through a foramen)."""
    radii, angles = ray_polygon(mask, grid, centre, lateral, front_back, reach_mm, rays)
    index = grid.to_index(centre)
    inside = ndimage.map_coordinates(mask, index[:, ::-1].T, order=1, cval=0.0, prefilter=False) >= 0.5
    radii[inside] = np.nan
    with np.errstate(invalid="ignore"):
        median = np.nanmedian(np.where(np.isnan(radii).all(axis=1, keepdims=True), 0.0, radii), axis=1)
        radii[radii > np.maximum(LEAK * median, LEAK_MM)[:, None]] = np.nan
    return radii, angles


LEAK, LEAK_MM = 2.0, 14.0
"""A ray longer than LEAK times the median of its polygon's rays and than LEAK_MM left the canal
(through a foramen)."""

MIN_CANAL_MM2 = 40.0
"""A closed ring smaller than this (mm2) is a foramen or a gap in the mask, not the canal."""

MAX_SHIFT_MM = 6.0
"""A ring whose centroid lies further than this from the line is not the canal around it."""

OFFSET_SMOOTH_MM = 30.0
"""Window (mm) of the quadratic fit that smooths the fine centres' offsets along the line."""


def polygon_area_centroid(radii, angles):
    """Area (mm2) and centroid (u, v mm) of star-shaped polygons (n, rays) given by ray lengths."""
    u, v = radii * np.cos(angles), radii * np.sin(angles)
    u2, v2 = np.roll(u, -1, axis=1), np.roll(v, -1, axis=1)
    cross = u * v2 - u2 * v
    area = 0.5 * cross.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cu = ((u + u2) * cross).sum(axis=1) / (6 * area)
        cv = ((v + v2) * cross).sum(axis=1) / (6 * area)
    return area, cu, cv


def fill_rays(radii):
    """Ray lengths (n, rays) with the NaN ones interpolated around the circle from their neighbours."""
    out = radii.copy()
    k = np.arange(radii.shape[1])
    for row in out:
        good = ~np.isnan(row)
        if good.sum() >= 2 and not good.all():
            row[~good] = np.interp(k[~good], k[good], row[good], period=radii.shape[1])
    return out


RING_FIT_MM = 40.0
"""Half-width (mm) of the local quadratic fit through the closed rings' centres."""


def _local_quadratic(at, x, y, half):
    """A quadratic fitted around each of ``at`` to the points (x, y) with tricube weights over
    ``half``: (len(at), y.shape[1]); NaN where fewer than 4 points are near."""
    out = np.full((len(at), y.shape[1]), np.nan)
    for i, a in enumerate(at):
        d = (x - a) / half
        w = np.clip(1 - np.abs(d) ** 3, 0, None) ** 3
        if np.count_nonzero(w) < 4:
            continue
        basis = np.column_stack([np.ones_like(d), d, d * d]) * np.sqrt(w)[:, None]
        coef, *_ = np.linalg.lstsq(basis, y * np.sqrt(w)[:, None], rcond=None)
        out[i] = coef[0]
    return out


def _refine(line, mask, grid):
    """The coarse line moved to the centroid of the closed bony ring across it (see the module doc)."""
    length = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
    count = max(2, int(round(length / STEP_MM)) + 1)
    samples = _by_length(line, length / (count - 1))
    tangent, lateral, front_back = frames(samples)
    centre = samples.copy()
    for _ in range(3):
        radii, angles = canal_rays(mask, grid, centre, lateral, front_back)
        closed = np.sum(~np.isnan(radii), axis=1) >= CLOSED_RAYS
        area, cu, cv = polygon_area_centroid(fill_rays(radii), angles)
        ok = closed & np.isfinite(cu) & np.isfinite(cv) & (area >= MIN_CANAL_MM2)
        ok &= np.hypot(cu, cv) <= MAX_SHIFT_MM
        centre = np.where(ok[:, None], centre + cu[:, None] * lateral + cv[:, None] * front_back, centre)
    offset = centre - samples
    if ok.sum() >= 2:
        idx = np.arange(len(samples))
        offset = np.column_stack([np.interp(idx, idx[ok], offset[ok, k]) for k in range(3)])
        offset = _smooth(offset, OFFSET_SMOOTH_MM / STEP_MM)
    elif ok.sum() == 1:
        offset = np.repeat(offset[ok], len(samples), axis=0)
    else:
        offset = np.zeros_like(offset)
    # the offsets lie across the line: along it they would only move points up or down the canal
    offset -= (offset * tangent).sum(axis=1, keepdims=True) * tangent
    line = samples + offset
    if ok.sum() >= 6:
        # between the first and the last closed ring the line is a local quadratic fit to the rings'
        # centres alone (the coarse line's own wiggles across the discs do not carry over); a ring's
        # centre far off the smoothed offsets' line (closed by a neighbour's body, a rib) is left out
        idx = np.arange(len(samples), dtype=float)
        residual = np.linalg.norm(centre - line, axis=1)
        keep = ok & (residual <= max(1.0, 3.0 * float(np.median(residual[ok]))))
        first, last = np.flatnonzero(keep)[[0, -1]]
        inner = slice(first, last + 1)
        fitted = _local_quadratic(idx[inner], idx[keep], centre[keep], RING_FIT_MM / STEP_MM)
        good = np.all(np.isfinite(fitted), axis=1)
        line[inner][good] = fitted[good]
    return line, float(ok.mean())
