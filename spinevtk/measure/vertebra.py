"""One vertebra's figures in patient mm: its body, the body's axis and endplates, the heights, the
cancellous bone's HU and the canal across the mid-body.

Everything is measured on a rigid local grid (lengths are not distorted, unlike the straightened
grid, where a plane 30 mm in front of a bent line is stretched): first in the frame of the canal's
centre line at the body's middle, then again in the body's own frame, whose axis bisects the two
endplates' normals (a wedge's heights are measured along it)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .centreline import _sideways, canal_rays, fill_rays, polygon_area_centroid

LOCAL_MM = 0.75
"""Spacing (mm) of the local grid a vertebra is measured on (at most the image's own)."""

CORTEX_MM = 3.0
"""The body's core for the cancellous HU: this far inside the body's surface or more (the cortex and
the partial volume beside it excluded), in the middle half of the body's height and the front
CORE_FRONT_SHARE of its depth."""

CORE_FRONT_SHARE = 2.0 / 3.0
"""The core is the front two thirds of the body's depth: the opportunistic screening's region of
interest (Pickhardt et al. 2013) leaves out the back of the body, where the basivertebral veins run
and where a mask that took in part of the canal (a myelogram's contrast) would add it."""

HEIGHT_AT = (0.1, 0.5, 0.9)
"""Where across the body's depth (front to back, mid-sagittal) the anterior, middle and posterior
heights are measured."""

_PROFILE_MM = 0.1  # step of the height profiles


def _frame(axis):
    axis = np.asarray(axis, float)[None, :]
    axis = axis / np.linalg.norm(axis)
    ex, ey = _sideways(axis)
    return ex[0], ey[0], axis[0]


def _sample(mask, grid, origin, axes, ranges, step):
    """The mask (float, linear) on a local grid: (nw, nv, nu) array and the (u, v, w) coordinates."""
    u, v, w = (np.arange(lo, hi + 1e-9, step) for lo, hi in ranges)
    ex, ey, ez = axes
    base = grid.to_index([origin])[0]
    inv = np.linalg.inv(grid.matrix)
    au, av, aw = ex @ inv.T, ey @ inv.T, ez @ inv.T
    coords = base + w[:, None, None, None] * aw + v[None, :, None, None] * av + u[None, None, :, None] * au
    values = ndimage.map_coordinates(mask, np.moveaxis(coords[..., ::-1], -1, 0), order=1, prefilter=False)
    in_image = np.all((coords >= -0.5) & (coords <= np.array(grid.shape[::-1]) - 0.5), axis=-1)
    return values, (u, v, w), in_image


def _component_at(mask, index):
    """The connected part of ``mask`` holding ``index`` (the largest where none does)."""
    labels, count = ndimage.label(mask)
    if labels[index]:
        return labels == labels[index]
    if count == 0:
        return mask
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def _runs_through(body, centre_w):
    """Per (v, u) column, the first and last w index of the body's run through ``centre_w`` (or -1)."""
    nw = body.shape[0]
    up = np.cumprod(body[centre_w:], axis=0)
    down = np.cumprod(body[centre_w::-1], axis=0)
    top = centre_w + up.sum(axis=0) - 1
    bottom = centre_w - down.sum(axis=0) + 1
    has = body[centre_w]
    return np.where(has, bottom, -1), np.where(has, np.minimum(top, nw - 1), -1)


def _plane(u, v, w):
    """Unit normal (u, v, w components, w > 0) of the least-squares plane w = a u + b v + c."""
    if len(w) < 6:
        return None
    a, b, _ = np.linalg.lstsq(np.column_stack([u, v, np.ones_like(u)]), w, rcond=None)[0]
    n = np.array([-a, -b, 1.0])
    return n / np.linalg.norm(n)


FIRST_MM = 1.5
"""Spacing (mm) of the first local grid (the body found in the canal's frame)."""

CLOSE_MM = 3.0
"""A body's mask is closed by this (mm) before it is measured: a coarse mask's gaps and notches."""


def _body(level, grid, origin, axes, canal_v, step, front_mm=-70.0, half_mm=(35.0, 30.0)):
    """The body on a local grid: (body bool (nw, nv, nu), coordinates, whether each grid point is
    inside the image). The grid spans ``front_mm`` to the canal's centre and 8 mm beyond along the
    front-back axis, +-``half_mm`` across (left-right, along the axis)."""
    ranges = ((-half_mm[0], half_mm[0]), (front_mm, canal_v + 8.0), (-half_mm[1], half_mm[1]))
    values, (u, v, w), in_image = _sample(level, grid, origin, axes, ranges, step)
    inside = values >= 0.5
    iu, iw = int(np.argmin(np.abs(u))), int(np.argmin(np.abs(w)))
    ic = int(np.argmin(np.abs(v - canal_v)))
    # the posterior wall: the first bone going forward from the canal's centre, mid-sagittal
    line = inside[iw, : ic + 1, iu][::-1]
    if not line.any():
        return None, (u, v, w), None
    wall = v[ic - int(np.argmax(line))]
    body = inside & (v[None, :, None] <= wall + 0.5 * step)
    # a mask's notches and holes (a coarse or thresholded mask leaves cancellous bone out) closed
    k = max(1, int(round(CLOSE_MM / step)))
    box = ndimage.find_objects(body.view(np.uint8))
    if box:
        part = body[box[0]]
        part = ndimage.binary_closing(np.pad(part, k), iterations=k)[k:-k, k:-k, k:-k] | part
        body = np.zeros_like(body)
        body[box[0]] = ndimage.binary_fill_holes(part)
    seed = (iw, max(0, ic - int(np.argmax(line)) - int(round(8.0 / step))), iu)
    body = _component_at(body, seed)
    return body, (u, v, w), in_image


def measure_level(level, hu, spine, grid, curve, s_mid, sacrum=False):
    """The figures of one level (see :func:`~spinevtk.measure.measure_spine`), or None without a body.

    ``level`` and ``spine`` are float32 masks on the image's grid; ``s_mid`` the arc length of the
    canal's centre line at the body's middle.
    """
    step = min(LOCAL_MM, min(grid.spacing))
    c, tangent, _, _ = curve.frame([s_mid])
    axes = _frame(tangent[0])
    first = max(step, FIRST_MM)  # the first pass finds the body and its axis; the second measures
    body, (u, v, w), in_image = _body(level, grid, c[0], axes, 0.0, first)
    if body is None or body.sum() * first**3 < 500.0:
        return None
    iw = int(np.argmin(np.abs(w)))
    ends = _endplates(body, u, v, w, iw)
    if ends is None:
        return None
    sup, inf = ends
    if not sacrum and inf is not None:
        # the body's own frame: its axis bisects the endplates' normals; centred on the body
        local_axis = sup + inf
        axis = local_axis[0] * axes[0] + local_axis[1] * axes[1] + local_axis[2] * axes[2]
        zz, yy, xx = np.nonzero(body)
        centre = c[0] + u[xx].mean() * axes[0] + v[yy].mean() * axes[1] + w[zz].mean() * axes[2]
        new_axes = _frame(axis)
        canal_v = float((c[0] - centre) @ new_axes[1])
        body, (u, v, w), in_image = _body(level, grid, centre, new_axes, canal_v, step, -32.0, (30.0, 28.0))
        if body is None:
            return None
        axes, origin = new_axes, centre
        iw = int(np.argmin(np.abs(w)))
        ends = _endplates(body, u, v, w, iw)
        if ends is None:
            return None
        sup, inf = ends
    else:
        origin = c[0]
    out = {
        "superior_normal": _to_patient(sup, axes),
        "inferior_normal": None if inf is None else _to_patient(inf, axes),
        "centre_mm": origin,
    }
    if sacrum:
        return out
    heights = _heights(
        body, in_image, u, v, w, iw, step, max(grid.spacing) + 2 * step, _hu_line(hu, grid, origin, axes)
    )
    out.update(heights)
    out["cancellous_hu"], out["core_ml"] = _cancellous(hu, grid, origin, axes, body, (u, v, w), heights, step)
    out["canal_area_mm2"], out["canal_ap_mm"] = _canal(spine, grid, curve, origin, axes, s_mid)
    return out


def _to_patient(n, axes):
    return n[0] * axes[0] + n[1] * axes[1] + n[2] * axes[2]


def _endplates(body, u, v, w, iw):
    """Normals (local u, v, w) of the superior and inferior endplates (planes fitted over the
    central part of the body's footprint), or None."""
    bottom, top = _runs_through(body, iw)
    has = top >= 0
    if has.sum() < 20:
        return None
    vv, uu = np.nonzero(has)
    # the central part: the middle 60% of the footprint's depth and width
    iv, iu = np.arange(has.shape[0]), np.arange(has.shape[1])
    keep_v = (iv >= vv.min() + 0.2 * np.ptp(vv)) & (iv <= vv.max() - 0.2 * np.ptp(vv))
    keep_u = (iu >= uu.min() + 0.2 * np.ptp(uu)) & (iu <= uu.max() - 0.2 * np.ptp(uu))
    keep = has & keep_v[:, None] & keep_u[None, :]
    vv, uu = np.nonzero(keep)
    if len(vv) < 6:
        return None
    sup = _plane(u[uu], v[vv], w[top[vv, uu]])
    inf = _plane(u[uu], v[vv], w[bottom[vv, uu]])
    return sup, inf


def _hu_line(hu, grid, origin, axes):
    """HU along the local axis: ``line(u0, v0, w)`` -> values at local (u0, v0, w[i]) mm."""

    def line(u0, v0, w):
        p = origin + u0 * axes[0] + v0 * axes[1] + np.asarray(w)[:, None] * axes[2]
        return ndimage.map_coordinates(hu, grid.to_index(p)[:, ::-1].T, order=1, prefilter=False)

    return line


ENDPLATE_DROP_HU = 60.0
"""An endplate's edge: the HU fall at least this much from the endplate's cortex to the disc beyond
it (the cortex is 300-1000 HU, a disc 50-130; on a 3 mm grid the thin cortex reads 150-250)."""

ENDPLATE_INSIDE_MM = 8.0
"""The edge is looked for up to this far inside the mask's end (a mask that holds the disc next to
the body, or half of it: a disc is 4-12 mm tall)..."""

ENDPLATE_OUTSIDE_MM = 1.0
"""...and up to this far outside it (a mask cut short by partial volume; farther, across a thin
disc, the next vertebra's endplate falls into its own marrow just as steeply)."""

_EDGE_SMOOTH_MM = 0.7  # the profile is smoothed this much (a Gaussian's sigma) before its slope is taken
_EDGE_REACH_MM = 4.0  # the cortex's peak and the disc's floor are looked for this far on each side


def _endplate(w, values, end, outward, inside_mm=ENDPLATE_INSIDE_MM):
    """Position (mm) of one endplate's outer surface along a profile, or None.

    ``w`` the profile's positions (mm, evenly spaced, increasing), ``values`` its HU, ``end`` the
    mask's end (mm), ``outward`` +1 (superior) or -1 (inferior). The surface is where the HU fall
    most steeply going out of the body within ``inside_mm`` inside to ENDPLATE_OUTSIDE_MM
    outside the mask's end (the endplate's cortex into the disc), placed at the half maximum
    between the densest sample within 4 mm inside it and the softest within 4 mm outside: a
    blurred cortex's edge, whatever the mask's boundary did with the partial volume and the disc.
    The cancellous bone's density rising towards the endplates does not count: it falls outwards
    only at the edge. None where the fall is under ENDPLATE_DROP_HU.
    """
    dw = float(w[1] - w[0])
    smooth = ndimage.gaussian_filter1d(np.asarray(values, float), _EDGE_SMOOTH_MM / dw)
    slope = np.gradient(smooth) * outward  # < 0: falling going outwards
    shift = (w - end) * outward
    window = np.flatnonzero((shift >= -inside_mm) & (shift <= ENDPLATE_OUTSIDE_MM))
    if window.size < 3:
        return None
    i = int(window[np.argmin(slope[window])])
    reach = int(round(_EDGE_REACH_MM / dw))
    inner = np.arange(i - outward * reach, i + outward, outward)
    outer = np.arange(i, i + outward * (reach + 1), outward)
    if inner.min() < 0 or outer.min() < 0 or inner.max() >= len(w) or outer.max() >= len(w):
        return None
    # the crossing on the profile itself: smoothing lowers a thin cortex's peak and moves the
    # half maximum outwards
    raw = np.asarray(values, float)
    top, bottom = raw[inner].max(), smooth[outer].min()
    if top - bottom < ENDPLATE_DROP_HU:
        return None
    half = 0.5 * (top + bottom)
    j = int(inner[np.argmax(raw[inner])])  # from the densest sample out to the half maximum
    while 0 <= j + outward < len(w) and raw[j + outward] >= half:
        j += outward
    k = j + outward
    if not 0 <= k < len(w):
        return None
    return float(w[j] + (w[k] - w[j]) * (raw[j] - half) / max(raw[j] - raw[k], 1e-6))


def _profile_height(body, in_image, coords, step, u0, v0, reach_mm=3.0, hu_line=None):
    """Length (mm) of the body's run along its axis through local (u0, v0) that holds w = 0; NaN
    where the run reaches the image's edge (the body is cut by the field of view) or the grid's.
    With ``hu_line`` (see :func:`_hu_line`), each end is the endplate's surface in the image where
    one is found (:func:`_endplate`), the mask's end otherwise."""
    u, v, w = coords
    fine = np.arange(w[0], w[-1] + 1e-9, _PROFILE_MM)
    index = np.stack(
        [(fine - w[0]) / step, np.full_like(fine, (v0 - v[0]) / step), np.full_like(fine, (u0 - u[0]) / step)]
    )
    f = ndimage.map_coordinates(body.astype(np.float32), index, order=1, prefilter=False) - 0.5
    edge = ~ndimage.map_coordinates(in_image.astype(np.float32), index, order=0, prefilter=False).astype(bool)
    # a gap in the body's own label along its axis is no endplate: the basivertebral veins' foramen
    # in the back wall, a hole the mask left in the marrow (discs lie between two levels' labels)
    bridge = int(round(BRIDGE_MM / _PROFILE_MM))
    inside = ndimage.binary_closing(np.pad(f >= 0, bridge), np.ones(bridge + 1, bool))[bridge:-bridge]
    i0 = int(np.argmin(np.abs(fine)))
    if not inside[i0]:
        near = np.flatnonzero(inside)
        if near.size == 0 or abs(fine[near[np.argmin(np.abs(near - i0))]]) > 5.0:
            return np.nan
        i0 = int(near[np.argmin(np.abs(near - i0))])
    if inside[i0:].all() or inside[: i0 + 1].all():
        return np.nan  # the run reaches the local grid's end
    up = i0 + int(np.argmax(~inside[i0:]))  # first sample above the run
    dn = i0 - int(np.argmax(~inside[i0::-1]))  # first sample below it
    ahead = int(np.ceil(reach_mm / _PROFILE_MM))  # the image's edge within a voxel or two: cut there
    if edge[up : up + ahead].any() or edge[max(dn - ahead + 1, 0) : dn + 1].any():
        return np.nan
    top = fine[up - 1] + _PROFILE_MM * f[up - 1] / max(f[up - 1] - f[up], 1e-9)
    bot = fine[dn + 1] - _PROFILE_MM * f[dn + 1] / max(f[dn + 1] - f[dn], 1e-9)
    if hu_line is not None:
        values = hu_line(u0, v0, fine)
        # never past a quarter of the run from its end: a small cervical body's middle is no edge
        inside_mm = min(ENDPLATE_INSIDE_MM, 0.25 * (top - bot))
        found_top = _endplate(fine, values, top, +1, inside_mm)
        found_bot = _endplate(fine, values, bot, -1, inside_mm)
        top = top if found_top is None else found_top
        bot = bot if found_bot is None else found_bot
    return float(top - bot)


BRIDGE_MM = 5.0
"""Along a height's line, gaps of the body's label this short or shorter are bridged (the
basivertebral foramen in the back wall is 3-6 mm tall; a disc lies outside the level's label)."""

TAIL = 0.6
"""Across the body's depth, columns shorter than this times the median height are not body."""


def _heights(body, in_image, u, v, w, iw, step, reach_mm=3.0, hu_line=None):
    """Anterior, middle and posterior heights (mm) in the mid-sagittal plane of the body."""
    iu = int(np.argmin(np.abs(u)))
    line = body[iw, :, iu]
    if not line.any():
        return {"height_mm": (np.nan, np.nan, np.nan), "depth_mm": np.nan, "front_mm": np.nan}
    # the body's depth: where its height through the mid-plane is at least TAIL of the median, so
    # a thin tail (a pedicle's root, an osteophyte, a mask's spur) does not count as body
    bottom, top = _runs_through(body[:, :, iu : iu + 1], iw)
    run = np.where(top[:, 0] >= 0, top[:, 0] - bottom[:, 0] + 1, 0)
    full = np.flatnonzero(run >= TAIL * np.median(run[run > 0]))
    front, back = v[full[0]] - 0.5 * step, v[full[-1]] + 0.5 * step
    depth = back - front
    out = []
    for f in HEIGHT_AT:
        v0 = front + f * depth
        values = [
            _profile_height(body, in_image, (u, v, w), step, du, v0, reach_mm, hu_line)
            for du in (-2.0, -1.0, 0.0, 1.0, 2.0)
        ]
        values = [x for x in values if np.isfinite(x)]
        out.append(float(np.median(values)) if values else np.nan)
    return {"height_mm": tuple(out), "depth_mm": float(depth), "front_mm": float(front)}


def _cancellous(hu, grid, origin, axes, body, coords, heights, step):
    """Median HU of the body's core (CORTEX_MM inside its surface, middle half of its height, front
    CORE_FRONT_SHARE of its depth)."""
    u, v, w = coords
    box = ndimage.find_objects(body.view(np.uint8))[0]
    depth = np.zeros(body.shape)
    depth[box] = ndimage.distance_transform_edt(np.pad(body[box], 1), sampling=step)[1:-1, 1:-1, 1:-1]
    middle = heights["height_mm"][1]
    half = 0.25 * (middle if np.isfinite(middle) else 20.0)
    core = (depth >= CORTEX_MM) & (np.abs(w)[:, None, None] <= half)
    if np.isfinite(heights["front_mm"]):
        back = heights["front_mm"] + CORE_FRONT_SHARE * heights["depth_mm"]
        core &= (v <= back)[None, :, None]
    if core.sum() < 10:
        return np.nan, 0.0
    zz, yy, xx = np.nonzero(core)
    p = origin + u[xx, None] * axes[0] + v[yy, None] * axes[1] + w[zz, None] * axes[2]
    index = grid.to_index(p)
    values = ndimage.map_coordinates(hu, index[:, ::-1].T, order=1, prefilter=False)
    return float(np.median(values)), float(core.sum() * step**3 / 1000.0)


def _canal(spine, grid, curve, origin, axes, s_mid):
    """Area (mm2) and front-back diameter (mm) of the canal in the mid-body plane (NaN where the
    bony ring is open on more than a third of the rays)."""
    s = np.linspace(max(0.0, s_mid - 25.0), min(curve.length, s_mid + 25.0), 201)
    c = curve.spline(s)
    k = int(np.argmin(np.abs((c - origin) @ axes[2])))
    centre = c[k : k + 1]
    ex, ey = axes[0][None, :], axes[1][None, :]
    for _ in range(3):
        radii, angles = canal_rays(spine, grid, centre, ex, ey, rays=64)
        if np.sum(~np.isnan(radii)) < 64 * 2 / 3:
            return np.nan, np.nan
        full = fill_rays(radii)
        area, cu, cv = polygon_area_centroid(full, angles)
        centre = centre + cu[:, None] * ex + cv[:, None] * ey
    ap = full[0, 16] + full[0, 48]  # the rays towards posterior and anterior
    return float(area[0]), float(ap)
