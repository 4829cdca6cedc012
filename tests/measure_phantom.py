"""A column of rigid vertebrae along a known canal curve, built in patient mm on any grid (flipped,
oblique), with known body heights (a wedge), tilts (a Cobb angle, a lordosis) and cancellous HU."""

from __future__ import annotations

import numpy as np
import pyvista as pv

CANAL_R = 7.0  # canal radius, mm
BODY_HALF = (20.0, 15.0)  # body semi-axes (left-right, front-back), mm
BODY_GAP = 0.0  # the body's posterior wall is the canal's front
LEVEL_MM = 33.0  # canal length per level (body 25 + disc 8)
CORTEX_HU, CORE_HU, SOFT_HU = 800.0, 180.0, 40.0


def curve(kind, radius_mm):
    """(centre(s), tangent(s)) of the canal, s in mm from the middle; kind "straight", "coronal"
    (a lateral arc, tilting towards the patient's left going up) or "sagittal" (a lordosis)."""

    def centre(s):
        s = np.asarray(s, float)
        a = s / radius_mm if kind != "straight" else 0 * s
        bend = radius_mm * (1 - np.cos(a)) if kind != "straight" else 0 * s
        along = radius_mm * np.sin(a) if kind != "straight" else s
        zero = 0 * s
        if kind == "coronal":
            return np.stack([bend, zero, along], -1)
        return np.stack([zero, bend, along], -1)

    def tangent(s):
        s = np.asarray(s, float)
        a = s / radius_mm if kind != "straight" else 0 * s
        zero = 0 * s
        if kind == "coronal":
            return np.stack([np.sin(a), zero, np.cos(a)], -1)
        return np.stack([zero, np.sin(a), np.cos(a)], -1)

    return centre, tangent


def frame(t):
    ex = np.array([1.0, 0, 0]) - t[0] * t
    ex /= np.linalg.norm(ex)
    return ex, np.cross(t, ex), t


def column(
    levels,
    *,
    kind="straight",
    radius_mm=1e9,
    heights=None,
    spacing=1.0,
    direction=np.eye(3),
    core_hu=CORE_HU,
    noise=0.0,
    seed=0,
):
    """Build the CT and labels.

    levels : list of (value, name), bottom up; heights : {name: (anterior, posterior)} mm (25, 25
    by default; the sacrum, named "sacrum", is a 40 mm block).

    Returns (img, labels ImageData, names, truth) with truth: per name the tilt frame, the
    canal centre and heights.
    """
    heights = heights or {}
    centre, tangent = curve(kind, radius_mm)
    n = len(levels)
    s_levels = (np.arange(n) - (n - 1) / 2) * LEVEL_MM
    ends = centre(np.array([s_levels[0] - 40, s_levels[-1] + 40]))
    pts = centre(np.linspace(s_levels[0] - 40, s_levels[-1] + 40, 50))
    lo = pts.min(0) - 60.0
    hi = pts.max(0) + 60.0
    lo[2], hi[2] = ends[0][2] - 5, ends[1][2] + 5
    direction = np.asarray(direction, float)
    # the grid: axes along the direction's columns, covering [lo, hi]
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
    local = corners @ direction  # coordinates along the grid's axes
    first = local.min(0)
    dims = np.ceil((local.max(0) - first) / spacing).astype(int) + 1
    origin = first @ direction.T
    ii, jj, kk = np.meshgrid(*(np.arange(d) for d in dims), indexing="ij")
    ijk = np.stack([ii, jj, kk], -1).reshape(-1, 3).astype(float)
    world = origin + (ijk * spacing) @ direction.T
    hu = np.full(len(world), SOFT_HU, np.float32)
    lab = np.zeros(len(world), np.uint8)
    truth = {}
    for (value, name), s in zip(levels, s_levels):
        c, t = centre(s), tangent(s)
        ex, ey, ez = frame(t)
        d = world - c
        near = np.einsum("ij,ij->i", d, d) < 70.0**2
        idx = np.flatnonzero(near)
        u, v, w = d[idx] @ ex, d[idx] @ ey, d[idx] @ ez
        ha, hp = heights.get(name, (25.0, 25.0))
        if name == "sacrum":
            ha = hp = 30.0
        vc = -(CANAL_R + BODY_GAP + BODY_HALF[1])
        front, back = vc - BODY_HALF[1], vc + BODY_HALF[1]
        frac = np.clip((v - front) / (back - front), 0, 1)
        half = 0.5 * (ha + frac * (hp - ha))
        ell = (u / BODY_HALF[0]) ** 2 + ((v - vc) / BODY_HALF[1]) ** 2
        body = (ell <= 1.0) & (np.abs(w) <= half)
        r = np.hypot(u, v)
        ring = (r >= CANAL_R) & (r <= CANAL_R + 5.0) & (v >= -CANAL_R - 1.0) & (np.abs(w) <= 8.0)
        ring |= (np.abs(u) <= 3.0) & (v >= CANAL_R) & (v <= CANAL_R + 25.0) & (np.abs(w) <= 6.0)  # spinous
        # the cortex: 1.5 mm inside the body's surface (radially or from an endplate)
        inner = ((u / (BODY_HALF[0] - 1.5)) ** 2 + ((v - vc) / (BODY_HALF[1] - 1.5)) ** 2 <= 1.0) & (
            np.abs(w) <= half - 1.5
        )
        bone = body | ring
        hu[idx[bone]] = CORTEX_HU
        hu[idx[body & inner]] = core_hu
        lab[idx[bone]] = value
        truth[name] = {"centre": c, "frame": (ex, ey, ez), "heights": (ha, hp), "front_back": (front, back)}
    if noise:
        hu += np.random.default_rng(seed).normal(0, noise, hu.shape).astype(np.float32)
    shape = tuple(dims[::-1])  # (nz, ny, nx)
    hu_zyx = hu.reshape(tuple(dims)).transpose(2, 1, 0)
    lab_zyx = lab.reshape(tuple(dims)).transpose(2, 1, 0)

    def image(values, name):
        img = pv.ImageData(dimensions=tuple(int(x) for x in dims), spacing=(spacing,) * 3, origin=origin)
        img.direction_matrix = direction
        img.point_data[name] = np.ascontiguousarray(values).reshape(-1)
        img.set_active_scalars(name)
        return img

    assert hu_zyx.shape == shape
    return (
        image(hu_zyx.astype(np.int16), "HU"),
        image(lab_zyx, "level"),
        dict(levels),
        truth,
        (centre, tangent),
    )


def expected_heights(ha, hp):
    """The anterior, middle and posterior heights at 10%, 50% and 90% of the depth."""
    return tuple(ha + f * (hp - ha) for f in (0.1, 0.5, 0.9))
