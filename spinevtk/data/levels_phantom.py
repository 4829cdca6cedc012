"""A synthetic CT of the spine from the sacrum to the lower thoracic vertebrae, with tilted discs,
ribs on the thoracic vertebrae, iliac bones at the sacroiliac joints, and the true level of every
voxel: the phantom on which :func:`~spinevtk.label_vertebrae` must get every level and name."""

from __future__ import annotations

import numpy as np
import pyvista as pv
from scipy import ndimage

from ..errors import ParameterError
from ..segment.levels.anchors import CODES

__all__ = ["spine_levels_phantom"]

_SOFT, _FAT, _CSF, _DISC = 40.0, -100.0, 15.0, 80.0
_CORTEX, _CANCELLOUS, _SACRAL_MARROW, _RIB = 750.0, 230.0, 170.0, 650.0
_TEXTURE_HU = 60.0


def _axis_y(z):
    """Body centre y (mm, posterior) at height z (mm): lumbar lordosis, the sacrum going back."""
    return 25.0 + 0.0016 * (z - 95.0) ** 2


def _axis_slope(z):
    return 0.0032 * (z - 95.0)


def _levels(lumbar):
    """(name, body height mm, disc height mm below it) from S1's top upwards; the last one is cut."""
    names = [f"L{k}" for k in range(lumbar, 0, -1)]
    if lumbar == 6:
        names = ["L6"] + [f"L{k}" for k in range(5, 0, -1)]
    out = [(n, 27.0, 12.0 if i == 0 else 10.0) for i, n in enumerate(names)]
    out += [("T12", 24.0, 8.0), ("T11", 22.0, 7.0), ("T10", 22.0, 6.0)]
    return out


def _ellipse(u, w, cu, cw, au, aw):
    return ((u - cu) / au) ** 2 + ((w - cw) / aw) ** 2 <= 1.0


def spine_levels_phantom(spacing=(2.0, 2.0, 2.0), *, lumbar=5, noise=15.0, seed=0):
    """Build the phantom.

    Parameters
    ----------
    spacing : tuple of 3 float, default (2, 2, 2)
        Voxel size (x, y, z) in mm.
    lumbar : {4, 5, 6}
        Vertebrae without ribs between the sacrum and T12: 5 is the usual anatomy; 6 and 4 are the
        transitional kinds :func:`~spinevtk.label_vertebrae` must warn about (the extra one is
        named L6 in the truth).
    noise : float
        Gaussian noise (HU standard deviation) after a blur of 0.8 mm.
    seed : int

    Returns
    -------
    img : pyvista.ImageData
        ``"HU"`` (int16) in patient LPS mm (x left, y posterior, z superior), identity direction.
    truth : pyvista.ImageData
        ``"level"`` (uint8): the level of each bone voxel of the column, valued as in the VerSe
        convention (L1 = 20 ... L5 = 24, L6 = 25, sacrum = 26, T12 = 19, ...); 0 elsewhere (discs,
        canal, ribs, iliac bones). ``truth.field_data["names"]`` lists "value:name" pairs.
    """
    if lumbar not in (4, 5, 6):
        raise ParameterError(f"spine_levels_phantom: lumbar must be 4, 5 or 6, got {lumbar!r}")
    try:
        sx, sy, sz = (float(s) for s in spacing)
    except (TypeError, ValueError):
        raise ParameterError(
            f"spine_levels_phantom: spacing must be three numbers, got {spacing!r}"
        ) from None
    if min(sx, sy, sz) <= 0.3 or max(sx, sy, sz) > 6.0:
        raise ParameterError(f"spine_levels_phantom: spacing must be 0.3-6 mm, got {spacing!r}")
    levels = _levels(lumbar)
    # planes: the disc below each level; the top one is the cut
    bottoms, z = [], 0.0
    for name, height, disc in levels:
        bottoms.append(z)
        z += height + (levels[len(bottoms)][2] if len(bottoms) < len(levels) else 0.0)
    top = bottoms[-1] + 12.0  # the scan ends inside T10's body
    x = np.arange(-130.0, 130.0 + 1e-6, sx)
    y = np.arange(-110.0, 115.0 + 1e-6, sy)
    zs = np.arange(-95.0, top + 1e-6, sz)
    Z, Y, X = np.meshgrid(zs, y, x, indexing="ij")
    W = Y - _axis_y(Z)  # in-plane offset from the body centre, posterior positive
    U = X
    hu = np.full(np.broadcast_shapes(Z.shape, Y.shape, X.shape), -1000.0, np.float32)
    body = _ellipse(U, Y, 0.0, -5.0, 165.0, 118.0)
    hu[body] = _FAT
    hu[_ellipse(U, Y, 0.0, -5.0, 150.0, 103.0)] = _SOFT
    truth = np.zeros(hu.shape, np.uint8)

    def plane_distance(z0, extra_tilt_deg=0.0):
        t = np.array([_axis_slope(z0), 1.0])  # (y, z) components of the tangent
        a = np.arctan2(t[0], t[1]) + np.radians(extra_tilt_deg)
        ny, nz = np.sin(a), np.cos(a)
        return (Y - _axis_y(z0)) * ny + (Z - z0) * nz

    # the disc planes (mid-disc): below level i at bottoms[i] - disc/2
    mids = [b - d / 2.0 for b, (_, _, d) in zip(bottoms, levels)]
    dist = [plane_distance(m, 12.0 if i == 0 else 0.0) for i, m in enumerate(mids)]
    kidney = _ellipse(U, W, 0.0, 0.0, 21.0, 16.0) & ~_ellipse(U, W, 0.0, 17.0, 8.0, 4.0)
    canal = _ellipse(U, W, 0.0, 24.0, 9.0, 8.0)
    ring = _ellipse(U, W, 0.0, 24.0, 17.0, 15.0) & ~_ellipse(U, W, 0.0, 24.0, 9.5, 8.5) & (W >= 22.0)
    for i, (name, height, disc) in enumerate(levels):
        above_disc = dist[i] - disc / 2.0  # height above this level's lower endplate
        below_next = (dist[i + 1] + levels[i + 1][2] / 2.0) if i + 1 < len(levels) else (Z - top - 100.0)
        inside = (above_disc >= 0.0) & (below_next <= 0.0)
        tau = above_disc / height
        bone = kidney & inside
        posterior = np.zeros(hu.shape, bool)
        for side in (-1.0, 1.0):
            posterior |= _ellipse(U, W, side * 14.5, 17.0, 4.5, 9.0) & (tau > 0.2) & (tau < 0.8)
            reach = 30.0 if name.startswith("L") else 20.0
            posterior |= (
                _ellipse(U, W, side * reach / 1.6, 22.0, reach / 2.0, 3.5) & (tau > 0.4) & (tau < 0.7)
            )
        posterior |= ring & (tau > 0.1) & (tau < 0.95)
        posterior |= _ellipse(U, W, 0.0, 50.0, 4.0, 14.0) & (tau > 0.15) & (tau < 0.65)
        posterior &= ~canal & (tau > 0.0) & (tau < 1.05)
        shell = bone & ~ndimage.binary_erosion(bone, iterations=1)
        endplate = bone & ((above_disc < 1.5) | (below_next > -1.5))
        hu[bone] = _CANCELLOUS
        hu[shell | endplate] = _CORTEX
        hu[posterior] = _CORTEX
        truth[bone | posterior] = CODES[name]
        if i + 1 < len(levels):  # the disc above this level
            d = levels[i + 1][2]
            disc_voxels = (np.abs(dist[i + 1]) <= d / 2.0) & _ellipse(U, W, 0.0, 0.0, 21.5, 16.5) & ~canal
            hu[disc_voxels & (truth == 0)] = _DISC
        if name.startswith("T"):  # ribs: from beside the transverse process out and forward
            for side in (-1.0, 1.0):
                u0 = side * 30.0
                along = np.clip(side * (U - u0), 0.0, 90.0)
                centre_w = 22.0 - 0.012 * along**2
                rib = (
                    (side * (U - u0) >= -4.5)
                    & (side * (U - u0) <= 90.0)
                    & ((W - centre_w) ** 2 + (tau * height - 0.5 * height) ** 2 <= 4.5**2)
                )
                rib &= inside | (np.abs(tau - 0.5) < 0.5)
                hu[rib & (truth == 0)] = _RIB
    # the sacrum below the L5-S1 disc, with alae and the iliac bones at the joints
    below_s1 = dist[0] + levels[0][2] / 2.0
    depth = -below_s1  # mm below S1's top
    sacral = (below_s1 <= 0.0) & (Z >= -90.0)
    taper = np.clip(1.0 - depth / 130.0, 0.25, 1.0)
    sacrum = sacral & _ellipse(U / taper, W, 0.0, 0.0, 22.0, 15.0 * np.clip(taper + 0.2, 0.4, 1.0))
    alae = sacral & (depth <= 55.0) & (np.abs(U) <= 50.0) & (W >= -6.0) & (W <= 26.0) & ~canal
    roof = (
        sacral & _ellipse(U / taper, W, 0.0, 22.0, 15.0, 9.0) & ~_ellipse(U / taper, W, 0.0, 22.0, 8.0, 5.0)
    )
    bone = sacrum | alae | roof
    shell = bone & ~ndimage.binary_erosion(bone, iterations=1)
    hu[bone] = _SACRAL_MARROW
    hu[shell] = _CORTEX
    hu[sacral & _ellipse(U / taper, W, 0.0, 22.0, 8.0, 5.0)] = _CSF
    truth[bone] = CODES["sacrum"]
    s1_top_z = mids[0] + levels[0][2] / 2.0
    for side in (-1.0, 1.0):  # iliac bones: the joint 2 mm from the alae, the wing further out
        joint = (
            (side * U >= 52.0)
            & (side * U <= 72.0)
            & (W >= -20.0)
            & (W <= 30.0)
            & (Z <= s1_top_z - 8.0)
            & (Z >= s1_top_z - 70.0)
        )
        wing = (
            (side * U >= 72.0)
            & (side * U <= 120.0)
            & (W >= -14.0)
            & (W <= -4.0)
            & (Z <= s1_top_z + 25.0)
            & (Z >= s1_top_z - 70.0)
        )
        hu[(joint | wing) & (truth == 0)] = _RIB
    hu[canal & (truth == 0) & (Z > s1_top_z)] = _CSF
    rng = np.random.default_rng(seed)
    # trabecular texture: cancellous bone and marrow are not homogeneous (unlike contrast blood)
    texture = ndimage.gaussian_filter(
        rng.standard_normal(hu.shape).astype(np.float32), 1.5 / np.array([sz, sy, sx])
    )
    texture *= _TEXTURE_HU / max(float(texture.std()), 1e-6)
    spongy = (hu == _CANCELLOUS) | (hu == _SACRAL_MARROW)
    hu[spongy] += texture[spongy]
    hu = ndimage.gaussian_filter(hu, 0.8 / np.array([sz, sy, sx]))
    if noise:
        hu += rng.normal(0.0, noise, hu.shape).astype(np.float32)
    values = np.clip(np.rint(hu), -1024, 3071).astype(np.int16)
    origin = (float(x[0]), float(y[0]), float(zs[0]))
    img = _image(values, "HU", (sx, sy, sz), origin)
    lab = _image(truth, "level", (sx, sy, sz), origin)
    present = sorted(set(np.unique(truth).tolist()) - {0})
    by_code = {v: k for k, v in CODES.items()}
    lab.field_data["names"] = np.array([f"{v}:{by_code[v]}" for v in present])
    return img, lab


def _image(values, name, spacing, origin):
    nz, ny, nx = values.shape
    img = pv.ImageData(dimensions=(nx, ny, nz), spacing=spacing, origin=origin)
    img.point_data[name] = values.reshape(-1)
    img.set_active_scalars(name)
    return img
