"""Synthetic lumbar-spine CT phantom with a ground-truth vertebra mask.

The phantom is built from analytic 2-D cross-sections (ellipses, super-ellipses,
rings) rasterised at voxel centres, in patient LPS millimetres: x to the
patient's left, y posterior, z superior.  Anatomy is constant along z inside a
vertebral body, so each distinct cross-section is built once and reused for
every slice that shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
import pyvista as pv
from scipy import ndimage

from ..errors import ParameterError

__all__ = ["spine_phantom"]

# --------------------------------------------------------------------------
# Tissue values (HU)
# --------------------------------------------------------------------------
_AIR = -1000.0
_SOFT = 40.0  # skin, generic soft tissue
_FAT = -100.0
_MUSCLE = 50.0
_KIDNEY = 30.0
_VESSEL = 40.0  # unenhanced blood
_CSF = 20.0
_DISC_ANNULUS = 90.0
_DISC_NUCLEUS = 70.0
_CORTICAL = 1000.0
_CANCELLOUS = 250.0
_POSTERIOR_CORE = 700.0  # interior of pedicles, laminae, processes
_EXTRA_CORTEX = 700.0  # ribs, iliac wings
_EXTRA_MARROW = 200.0
_TABLE_SKIN = 600.0  # carbon-fibre skins
_TABLE_CORE = 300.0  # dense foam core
_HU_MIN, _HU_MAX = -1024, 3071
_NOISE_SIGMA = 20.0  # HU
_BLUR_SIGMA = 0.7  # mm
_BLUR_SIGMA_Z_MIN = 0.4  # voxels: slice profile FWHM ~ slice spacing

# --------------------------------------------------------------------------
# Geometry (mm) of the reference adult in a 384 mm field of view
# --------------------------------------------------------------------------
_MIN_INPLANE = 32  # voxels; below this the scaled vertebral body is < 3 voxels
_REF_FOV = 384.0
_BODY_HALF_WIDTH = 144.0  # 75 % of the reference field
_BODY_HALF_DEPTH = 104.0
_BODY_P = 2.2  # super-ellipse exponent along x
_BODY_Q_ANT, _BODY_Q_POST = 2.0, 3.0  # along y; flatter back of a supine patient
_SKIN = 2.0
_SUBCUT_FAT = 14.0
_ABDOMINAL_WALL = 10.0
_SPINE_DEPTH = 95.0  # back skin to vertebral-body centre
_LORDOSIS = 6.0  # maximum posterior shift of vertebrae away from z = 0
_TABLE_GAP = 8.0
_TABLE_THICKNESS = 15.0
_TABLE_SKIN_THICKNESS = 2.5
_TABLE_HALF_WIDTH = 176.0
_TABLE_CURVATURE = 0.3  # rise at the body's half-width, as a fraction of b

_VERT_HEIGHT = 27.0
_DISC_HEIGHT = 9.0
_ENDPLATE = 1.5
_BODY_CORTEX = 1.75
_POSTERIOR_CORTEX = 1.5
_EXTRA_CORTEX_THICKNESS = 1.2
# z-range (mm, relative to the vertebral-body centre, + superior) of each
# posterior element; all lie inside the body's height, so adjacent vertebrae
# never touch.
_POSTERIOR_DZ = {
    "pedicle": (-3.0, 11.0),
    "tp": (-3.0, 9.0),
    "lamina": (-10.0, 12.0),
    "sp": (-13.0, 8.0),
}
_KIDNEY_ZMIN = -10.0
_RIB_ZMIN = -20.0
_ILIUM_ZMAX = -25.0


@dataclass(frozen=True)
class _Grid:
    """Voxel-centre coordinates (mm) of the volume."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    sx: float
    sy: float
    sz: float

    def window(self, xmin, xmax, ymin, ymax):
        """Index window covering the box ``[xmin, xmax] x [ymin, ymax]`` mm.

        Returns the ``(rows, columns)`` slices and the column (1, w) and row
        (h, 1) coordinate arrays of the window; the window may be empty.
        """
        i0 = max(0, math.floor((xmin - self.x[0]) / self.sx))
        i1 = min(self.x.size, math.ceil((xmax - self.x[0]) / self.sx) + 1)
        j0 = max(0, math.floor((ymin - self.y[0]) / self.sy))
        j1 = min(self.y.size, math.ceil((ymax - self.y[0]) / self.sy) + 1)
        i1, j1 = max(i0, i1), max(j0, j1)
        win = (slice(j0, j1), slice(i0, i1))
        return win, self.x[None, i0:i1], self.y[j0:j1, None]


@dataclass(frozen=True)
class _Layout:
    """In-plane placement (mm) of body, table and spine for one field of view."""

    s: float  # anatomy scale: min(1, f); 1 keeps real adult sizes
    a: float  # body half-width
    b: float  # body half-depth
    yc: float  # body centre y
    yv: float  # vertebral-body centre y at z = 0
    table_y0: float  # table top y at x = 0
    table_k: float  # table top y = table_y0 - table_k * x**2
    table_thickness: float
    table_skin: float
    table_half_width: float
    skin: float
    fat: float
    wall: float


def _check_args(shape, spacing, seed):
    """Validate and normalise the arguments of :func:`spine_phantom`.

    Returns
    -------
    dims : tuple of int
        ``(nz, ny, nx)`` in voxels.
    spacing : tuple of float
        ``(sx, sy, sz)`` in mm.

    Raises
    ------
    ParameterError
        If an argument is invalid; the message names the parameter.
    """

    def as_tuple(value):
        try:
            return tuple(value)
        except TypeError:
            return ()

    def is_int(v):
        return isinstance(v, Integral) and not isinstance(v, bool)

    dims, steps = as_tuple(shape), as_tuple(spacing)
    problem = None
    if len(dims) != 3 or not all(is_int(n) for n in dims):
        problem = f"shape must be 3 integers (slices, rows, columns), got {shape!r}"
    elif dims[0] < 1 or dims[1] < _MIN_INPLANE or dims[2] < _MIN_INPLANE:
        problem = (
            f"shape must have >= 1 slice and >= {_MIN_INPLANE} rows and columns, "
            f"got {tuple(int(n) for n in dims)}"
        )
    elif len(steps) != 3 or not all(
        isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in steps
    ):
        problem = f"spacing must be 3 positive finite numbers (x, y, z) in mm, got {spacing!r}"
    elif seed is not None and not (is_int(seed) and seed >= 0):
        problem = f"seed must be a non-negative integer or None, got {seed!r}"
    if problem is not None:
        raise ParameterError(f"spine_phantom: {problem}")
    return tuple(int(n) for n in dims), tuple(float(v) for v in steps)


# --------------------------------------------------------------------------
# Rasterisation helpers
# --------------------------------------------------------------------------
def _ellipse(u, w, cu, cw, au, aw, angle=0.0):
    """Boolean mask of an ellipse, optionally rotated by ``angle`` (rad)."""
    du, dw = u - cu, w - cw
    if angle:
        c, s = math.cos(angle), math.sin(angle)
        du, dw = c * du + s * dw, c * dw - s * du
    return (du / au) ** 2 + (dw / aw) ** 2 <= 1.0


def _shell(mask, thickness, sy, sx):
    """Voxels of ``mask`` within ``thickness`` mm of its border (>= 1 voxel)."""
    if not mask.any() or mask.all():
        return np.zeros_like(mask)
    dist = ndimage.distance_transform_edt(mask, sampling=(sy, sx))
    # A border voxel's centre lies about half a voxel inside the surface.
    limit = max(thickness + 0.5 * min(sx, sy), max(sx, sy))
    return mask & (dist <= limit)


def _paint_bone(hu, paint, mask, cortex_mm, cortex_hu, core_hu, sy, sx):
    """Paint a bone with a cortical shell and a cancellous core into ``hu``."""
    hu[mask] = core_hu
    hu[_shell(mask, cortex_mm, sy, sx)] = cortex_hu
    paint |= mask


def _thin(mm, s, voxel):
    """A layer thickness scaled by ``s`` but never thinner than one voxel."""
    return max(mm * s, voxel)


# --------------------------------------------------------------------------
# Layout
# --------------------------------------------------------------------------
def _layout(grid):
    """Place body, table and spine in the field of view of ``grid``."""
    fov_x, fov_y = grid.x.size * grid.sx, grid.y.size * grid.sy
    f = min(fov_x, fov_y) / _REF_FOV
    s = min(1.0, f)
    vox = max(grid.sx, grid.sy)
    a, b = _BODY_HALF_WIDTH * f, _BODY_HALF_DEPTH * f
    # At least two empty rows between body and table.
    gap = max(_TABLE_GAP * s, 2.5 * grid.sy)
    thickness = max(_TABLE_THICKNESS * s, 3.0 * grid.sy)
    k = _TABLE_CURVATURE * b / a**2
    half_width = _TABLE_HALF_WIDTH * f

    # Lowest body point per column (body centred at y = 0), widened by the gap
    # along x so that no table voxel is even diagonally near the body.
    x = grid.x
    inside = np.abs(x) < a
    back = np.full(x.shape, -np.inf)
    back[inside] = b * (1.0 - np.abs(x[inside] / a) ** _BODY_P) ** (1.0 / _BODY_Q_POST)
    back = ndimage.maximum_filter1d(back, 2 * math.ceil(gap / grid.sx) + 1, mode="nearest")
    under = np.abs(x) <= half_width
    top = (np.max(back[under] + k * x[under] ** 2) if under.any() else b) + gap

    yc = -(top + thickness - b) / 2.0  # centre body + table in the field
    return _Layout(
        s=s,
        a=a,
        b=b,
        yc=yc,
        yv=yc + b - _SPINE_DEPTH * s,
        table_y0=yc + top,
        table_k=k,
        table_thickness=thickness,
        table_skin=min(_thin(_TABLE_SKIN_THICKNESS, s, grid.sy), thickness / 3.0),
        table_half_width=half_width,
        skin=_thin(_SKIN, s, vox),
        fat=_thin(_SUBCUT_FAT, s, vox),
        wall=_thin(_ABDOMINAL_WALL, s, vox),
    )


def _vertebra_y(lay, zc):
    """Vertebral-body centre y (mm) of the vertebra centred at ``zc`` (lordosis)."""
    return lay.yv + lay.s * _LORDOSIS * math.tanh((zc / 80.0) ** 2)


# --------------------------------------------------------------------------
# Soft tissue and table (constant along z)
# --------------------------------------------------------------------------
def _body_inside(X, Y, lay, inset):
    """Mask of the body outline shrunk by ``inset`` mm (super-ellipse)."""
    a, b = lay.a - inset, lay.b - inset
    if a <= 0 or b <= 0:
        return np.zeros(np.broadcast_shapes(X.shape, Y.shape), bool)
    dy = Y - lay.yc
    q = np.where(dy > 0, _BODY_Q_POST, _BODY_Q_ANT)
    return np.abs(X / a) ** _BODY_P + np.abs(dy / b) ** q <= 1.0


def _viscera(u, w):
    """Smooth, seed-independent fat/organ mottling of the abdomen (HU)."""
    g = np.sin(u / 19.0 + 0.4) * np.cos(w / 15.0 - 0.7) + 0.5 * np.sin((u - 1.3 * w) / 11.0 + 1.0)
    return -35.0 + 70.0 * np.tanh(1.8 * g)


def _organ(img, u, w, cu, cw, au, aw, hu, halo, angle=0.0):
    """Paint a soft-tissue organ with a thin fat halo around it."""
    img[_ellipse(u, w, cu, cw, au + halo, aw + halo, angle)] = _FAT
    img[_ellipse(u, w, cu, cw, au, aw, angle)] = hu


def _table(grid, lay):
    """Masks (skin, core) of the curved CT table under the patient."""
    X, Y = grid.x[None, :], grid.y[:, None]
    depth = Y - (lay.table_y0 - lay.table_k * X**2)  # mm below the table top
    slab = (np.abs(X) <= lay.table_half_width) & (depth >= 0) & (depth < lay.table_thickness)
    core = slab & (depth >= lay.table_skin) & (depth < lay.table_thickness - lay.table_skin)
    return slab & ~core, core


def _soft_tissue_slice(grid, lay, kidneys, table):
    """Axial slice (ny, nx) of air, body soft tissue and table, float32 HU."""
    X, Y = grid.x[None, :], grid.y[:, None]
    s = lay.s
    img = np.full((grid.y.size, grid.x.size), _AIR, np.float32)
    img[_body_inside(X, Y, lay, 0.0)] = _SOFT
    subcut = _body_inside(X, Y, lay, lay.skin)
    img[subcut] = _FAT
    img[_body_inside(X, Y, lay, lay.skin + lay.fat)] = _SOFT

    # Spine-relative coordinates in reference mm.
    u, w = X / s, (Y - lay.yv) / s
    # The peritoneal cavity wraps around the flanks, so its back edge curves.
    cavity = _body_inside(X, Y, lay, lay.skin + lay.fat + lay.wall) & (w < 10.0 + 0.006 * u**2)
    vis = _viscera(u, w)
    img[cavity] = np.broadcast_to(vis, cavity.shape)[cavity]

    halo = 1.5
    for side in (-1.0, 1.0):
        _organ(img, u, w, side * 30.0, 3.0, 11.0, 13.0, _MUSCLE, halo)  # psoas
        _organ(img, u, w, side * 27.0, 50.0, 20.0, 17.0, _MUSCLE, halo)  # erector spinae
        if kidneys:
            _organ(img, u, w, side * 64.0, 10.0, 18.0, 27.0, _KIDNEY, 4.0, side * 0.45)
    _organ(img, u, w, 8.0, -28.0, 11.0, 11.0, _VESSEL, 2.0)  # aorta, patient's left
    _organ(img, u, w, -22.0, -26.0, 12.0, 9.0, _VESSEL, 2.0)  # inferior vena cava

    if table:
        skin, core = _table(grid, lay)
        img[skin] = _TABLE_SKIN
        img[core] = _TABLE_CORE
    return img


# --------------------------------------------------------------------------
# Vertebral column
# --------------------------------------------------------------------------
def _spine_window(grid, lay, yv):
    """Window around one vertebra; returns it and local reference-mm coords."""
    s = lay.s
    m = max(grid.sx, grid.sy)
    win, X, Y = grid.window(-47.0 * s - m, 47.0 * s + m, yv - 17.0 * s - m, yv + 66.0 * s + m)
    return win, X / s, (Y - yv) / s


def _canal(u, w):
    """Spinal canal (dural sac), ~18 mm wide and 16 mm deep."""
    return _ellipse(u, w, 0.0, 23.0, 9.0, 8.0)


def _paint_canal(hu, paint, u, w, canal):
    """Paint the CSF-filled canal and the epidural fat around it, not over bone."""
    fat = _ellipse(u, w, 0.0, 23.0, 10.5, 9.5) & ~paint
    hu[fat] = _FAT
    hu[canal] = _CSF
    paint |= fat | canal


def _vertebra_overlay(grid, lay, yv, parts):
    """HU, paint and truth masks of one vertebra cross-section.

    ``parts`` is a frozenset of ``"endplate"`` and the keys of
    ``_POSTERIOR_DZ`` present in this slice.
    """
    win, u, w = _spine_window(grid, lay, yv)
    shape = np.broadcast_shapes(u.shape, w.shape)
    hu = np.zeros(shape, np.float32)
    paint = np.zeros(shape, bool)
    s, sy, sx = lay.s, grid.sy, grid.sx

    post = np.zeros(shape, bool)
    for side in (-1.0, 1.0):
        if "pedicle" in parts:
            post |= _ellipse(u, w, side * 14.5, 17.0, 4.5, 9.0)
        if "tp" in parts:
            post |= _ellipse(u, w, side * 30.0, 22.0, 13.0, 3.5, side * math.radians(8.0))
    if "lamina" in parts:
        ring = _ellipse(u, w, 0.0, 23.0, 17.0, 15.0) & ~_ellipse(u, w, 0.0, 23.0, 9.5, 8.5)
        post |= ring & (w >= 22.0)
    if "sp" in parts:
        post |= _ellipse(u, w, 0.0, 50.0, 4.0, 14.0)
    _paint_bone(hu, paint, post, _POSTERIOR_CORTEX * s, _CORTICAL, _POSTERIOR_CORE, sy, sx)

    # Kidney-shaped body: an ellipse with a shallow posterior concavity.
    body = _ellipse(u, w, 0.0, 0.0, 20.0, 15.0) & ~_ellipse(u, w, 0.0, 17.0, 8.0, 4.0)
    if "endplate" in parts:
        hu[body] = _CORTICAL
        paint |= body
    else:
        _paint_bone(hu, paint, body, _BODY_CORTEX * s, _CORTICAL, _CANCELLOUS, sy, sx)

    canal = _canal(u, w)
    truth = paint & ~canal
    _paint_canal(hu, paint, u, w, canal)
    return win, hu, paint, truth


def _disc_overlay(grid, lay, yv):
    """HU and paint masks of an intervertebral disc cross-section."""
    win, u, w = _spine_window(grid, lay, yv)
    shape = np.broadcast_shapes(u.shape, w.shape)
    hu = np.zeros(shape, np.float32)
    disc = _ellipse(u, w, 0.0, 0.0, 20.8, 15.6) & ~_ellipse(u, w, 0.0, 17.6, 8.0, 4.0)
    hu[disc] = _DISC_ANNULUS
    hu[_ellipse(u, w, 0.0, 1.5, 11.0, 7.0)] = _DISC_NUCLEUS
    paint = disc.copy()
    _paint_canal(hu, paint, u, w, _canal(u, w))
    return win, hu, paint, np.zeros(shape, bool)


def _spine_key(lay, z):
    """Cache key of the spine cross-section at height ``z`` (mm)."""
    pitch = _VERT_HEIGHT + _DISC_HEIGHT
    v = math.floor(z / pitch + 0.5)
    dz = z - v * pitch
    if abs(dz) <= _VERT_HEIGHT / 2:
        parts = {name for name, (lo, hi) in _POSTERIOR_DZ.items() if lo <= dz <= hi}
        if abs(dz) > _VERT_HEIGHT / 2 - _ENDPLATE:
            parts.add("endplate")
        return ("vertebra", v, frozenset(parts))
    lower = v if dz > 0 else v - 1
    t = (z - (lower * pitch + _VERT_HEIGHT / 2)) / _DISC_HEIGHT
    y_lo, y_hi = _vertebra_y(lay, lower * pitch), _vertebra_y(lay, (lower + 1) * pitch)
    return ("disc", round(y_lo + t * (y_hi - y_lo), 6))


def _spine_overlay(grid, lay, key):
    if key[0] == "vertebra":
        _, v, parts = key
        zc = v * (_VERT_HEIGHT + _DISC_HEIGHT)
        return _vertebra_overlay(grid, lay, _vertebra_y(lay, zc), parts)
    return _disc_overlay(grid, lay, key[1])


# --------------------------------------------------------------------------
# Bones that are not the spine
# --------------------------------------------------------------------------
def _paint_extra_bones(img, grid, lay, z):
    """Paint lower ribs (upper slices) and iliac wings (lower slices) into ``img``."""
    s, sy, sx = lay.s, grid.sy, grid.sx
    cortex = _EXTRA_CORTEX_THICKNESS * s
    m = max(sx, sy)
    pieces = []
    if z >= _RIB_ZMIN:
        # Ribs run caudally and laterally: their section drifts outwards with depth.
        cu = 70.0 - 0.2 * min(max(z, _RIB_ZMIN), 60.0)

        def rib(u, w, side):
            return _ellipse(u, w, side * cu, 30.0, 9.0, 3.5, -side * math.radians(40.0))

        for side in (-1.0, 1.0):
            box = (side * cu - 10.0, side * cu + 10.0, 20.0, 40.0)
            pieces.append((box, lambda u, w, side=side: rib(u, w, side)))
    if z <= _ILIUM_ZMAX:
        # Each wing is an arc, convex posterolaterally, running from near the
        # spine forward to the flank; it grows a little in the lower slices.
        r_mid = 75.0 + 0.2 * min(_ILIUM_ZMAX - z, 60.0)
        r_in, r_out = r_mid - 4.5, r_mid + 4.5
        lo, hi = math.radians(20.0), math.radians(90.0)

        def ilium(u, w, side):
            du, dw = side * u - 50.0, w + 40.0
            r2 = du**2 + dw**2
            phi = np.arctan2(dw, du)
            return (r2 <= r_out**2) & (r2 >= r_in**2) & (phi >= lo) & (phi <= hi)

        for side in (-1.0, 1.0):
            box = sorted((side * 40.0, side * (50.0 + r_out))) + [-40.0, r_out - 40.0]
            pieces.append((tuple(box), lambda u, w, side=side: ilium(u, w, side)))

    for (u0, u1, w0, w1), shape_fn in pieces:
        win, X, Y = grid.window(u0 * s - m, u1 * s + m, lay.yv + w0 * s - m, lay.yv + w1 * s + m)
        mask = shape_fn(X / s, (Y - lay.yv) / s)
        if not mask.any():
            continue
        hu = np.zeros(mask.shape, np.float32)
        _paint_bone(hu, np.zeros_like(mask), mask, cortex, _EXTRA_CORTEX, _EXTRA_MARROW, sy, sx)
        np.copyto(img[win], hu, where=mask)


# --------------------------------------------------------------------------
# Assembly
# --------------------------------------------------------------------------
def _build(grid, lay, table, extra_bones):
    """Noise-free HU volume (float32) and truth mask (uint8), both (nz, ny, nx)."""
    shape = (grid.z.size, grid.y.size, grid.x.size)
    vol = np.empty(shape, np.float32)
    truth = np.zeros(shape, np.uint8)
    bases, overlays = {}, {}
    for k, z in enumerate(grid.z.tolist()):
        upper = z >= _KIDNEY_ZMIN
        if upper not in bases:
            bases[upper] = _soft_tissue_slice(grid, lay, upper, table)
        vol[k] = bases[upper]
        key = _spine_key(lay, z)
        if key not in overlays:
            overlays[key] = _spine_overlay(grid, lay, key)
        win, hu, paint, tr = overlays[key]
        np.copyto(vol[k][win], hu, where=paint)
        truth[k][win] = tr
        if extra_bones:
            _paint_extra_bones(vol[k], grid, lay, z)
    return vol, truth


def _finish(vol, rng, noise):
    """Add noise, round and clip ``vol`` slice by slice into an int16 array."""
    out = np.empty(vol.shape, np.int16)
    buf = np.empty(vol.shape[1:], np.float32)
    for k in range(vol.shape[0]):
        if noise:
            rng.standard_normal(dtype=np.float32, out=buf)
            buf *= _NOISE_SIGMA
            buf += vol[k]
        else:
            buf[...] = vol[k]
        np.rint(buf, out=buf)
        np.clip(buf, _HU_MIN, _HU_MAX, out=buf)
        out[k] = buf
    return out


def _image(values, name, spacing):
    """Wrap a (nz, ny, nx) array as centred ``pyvista.ImageData``."""
    nz, ny, nx = values.shape
    dims = (nx, ny, nz)
    origin = tuple(-(n - 1) * d / 2.0 for n, d in zip(dims, spacing))
    img = pv.ImageData(dimensions=dims, spacing=spacing, origin=origin)
    img.point_data[name] = values.ravel()
    img.set_active_scalars(name)
    return img


def spine_phantom(
    shape=(40, 512, 512),
    seed=0,
    *,
    spacing=(0.75, 0.75, 3.0),
    noise=True,
    blur=True,
    table=True,
    extra_bones=True,
):
    """Build a synthetic lumbar-spine CT volume and its vertebra mask.

    The phantom is a supine adult abdomen at lumbar level: air around a
    super-elliptic body (skin, subcutaneous fat, muscles, kidneys, aorta,
    vena cava, smoothly mottled viscera), a curved carbon-fibre CT table
    under the back, a lordotic column of vertebrae (27 mm high) separated
    by intervertebral discs (9 mm), two lower ribs in the upper slices and
    two iliac wings in the lower slices.

    Parameters
    ----------
    shape : tuple of int, default (40, 512, 512)
        ``(slices, rows, columns)`` = ``(nz, ny, nx)`` in voxels; at least
        1 slice and 32 rows and columns.
    seed : int or None, default 0
        Seed of :func:`numpy.random.default_rng`; only the noise depends on
        it.  ``None`` gives fresh, non-reproducible noise.
    spacing : tuple of float, default (0.75, 0.75, 3.0)
        Voxel size ``(x, y, z)`` in mm (column, row, slice spacing; VTK
        order).
    noise : bool, default True
        Add Gaussian noise of standard deviation 20 HU.
    blur : bool, default True
        Simulate partial-volume blur before the noise: a Gaussian of sigma
        0.7 mm in-plane and ``max(0.7 mm, 0.4 slices)`` along z.
    table : bool, default True
        Include the CT table (300-600 HU), separated from the body by an
        air gap of 8 mm.
    extra_bones : bool, default True
        Include the ribs and iliac wings (700 HU cortex), which are not part
        of ``truth``; they lie at least 5 mm from the vertebrae.

    Returns
    -------
    img : pyvista.ImageData
        Dimensions ``(nx, ny, nz)``, the given spacing, identity direction
        matrix, origin such that the volume is centred on (0, 0, 0) in
        patient LPS mm (x left, y posterior, z superior; slice index
        increases toward superior).  Point array ``"HU"`` (int16, clipped
        to [-1024, 3071] HU) is the active scalars.
    truth : pyvista.ImageData
        Same geometry; point array ``"mask"`` (uint8, 0/1) of the bony
        vertebral column (bodies with cortex and cancellous core, pedicles,
        laminae, spinous and transverse processes) rasterised at voxel
        centres before blur and noise.  Discs, canal, table, ribs and iliac
        wings are 0.

    Raises
    ------
    spinevtk.ParameterError
        If ``shape``, ``spacing`` or ``seed`` is invalid (a ValueError); the
        message names the parameter.

    Notes
    -----
    Anatomy is defined in mm, not voxels.  The body outline is 75 % of the
    smaller in-plane field of view ``min(nx * sx, ny * sy)``; the spine and
    other organs keep real adult sizes whenever that field is at least
    384 mm and are otherwise shrunk in-plane (never along z) by
    ``field / 384 mm`` so that they still fit inside the body.  Layers
    thinner than a voxel at that scale (skin, fat, cortex, table skins) are
    kept one voxel thick.  Vertebral bodies are centred at
    ``z = 0, +-36, +-72, ...`` mm, so the default 120 mm volume shows three
    whole vertebrae and the single slice of ``shape=(1, ny, nx)`` cuts the
    middle of one.

    Examples
    --------
    >>> from spinevtk.data.phantom import spine_phantom
    >>> img, truth = spine_phantom((8, 64, 64))
    >>> img.dimensions
    (64, 64, 8)
    >>> img.point_data["HU"].dtype, truth.point_data["mask"].dtype
    (dtype('int16'), dtype('uint8'))
    >>> bool(truth.point_data["mask"].any())
    True
    """
    (nz, ny, nx), spacing = _check_args(shape, spacing, seed)
    sx, sy, sz = spacing
    grid = _Grid(
        x=(np.arange(nx) - (nx - 1) / 2.0) * sx,
        y=(np.arange(ny) - (ny - 1) / 2.0) * sy,
        z=(np.arange(nz) - (nz - 1) / 2.0) * sz,
        sx=sx,
        sy=sy,
        sz=sz,
    )
    lay = _layout(grid)
    vol, mask = _build(grid, lay, bool(table), bool(extra_bones))
    if blur:
        sigma = (max(_BLUR_SIGMA / sz, _BLUR_SIGMA_Z_MIN), _BLUR_SIGMA / sy, _BLUR_SIGMA / sx)
        # 1-D passes use line buffers, so filtering in place is safe.
        ndimage.gaussian_filter(vol, sigma, mode="nearest", truncate=3.0, output=vol)
    hu = _finish(vol, np.random.default_rng(seed), bool(noise))
    return _image(hu, "HU", spacing), _image(mask, "mask", spacing)
