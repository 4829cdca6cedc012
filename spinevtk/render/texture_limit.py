"""Volumes larger than the GPU's 3D texture: an averaged copy that fits.

OpenGL 4 guarantees 3D textures of 2048 texels a side (llvmpipe and many Intel GPUs stop there);
VTK's mapper draws nothing for a larger volume. A thin-slice whole-body CT (0.5 mm over 1.2 m)
has 2400 slices, so such an image is rendered from a copy averaged over blocks of ``f`` voxels
along each axis that is too long. The copy keeps the patient geometry: each block's mean sits
at its centre, so the origin moves by ``(f - 1) / 2`` voxels along that axis and the spacing
grows ``f`` times.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pyvista as pv

from ..errors import SpinevtkWarning

__all__ = ["GUARANTEED_TEXTURE_SIZE", "max_texture_size", "fit_texture_limit"]

GUARANTEED_TEXTURE_SIZE = 2048  # GL_MAX_3D_TEXTURE_SIZE is at least this on OpenGL 4 (and on llvmpipe)
_queried: list[int] = []


def max_texture_size() -> int:
    """The largest 3D texture side this machine's OpenGL accepts (asked once, from a 1x1 window)."""
    if not _queried:
        from vtkmodules.vtkRenderingCore import vtkRenderWindow
        from vtkmodules.vtkRenderingOpenGL2 import vtkTextureObject

        window = vtkRenderWindow()
        window.SetOffScreenRendering(1)
        window.SetSize(1, 1)
        try:
            window.Initialize()
            size = int(vtkTextureObject.GetMaximumTextureSize3D(window))
        finally:
            window.Finalize()
        _queried.append(size if size > 0 else GUARANTEED_TEXTURE_SIZE)
    return _queried[0]


def fit_texture_limit(image: pv.ImageData, mask: np.ndarray | None, limit: int | None = None):
    """``(image, mask)`` unchanged if every side fits ``limit`` voxels, else block-averaged copies.

    Parameters
    ----------
    image : pyvista.ImageData
        One scalar component.
    mask : bool array of shape (nz, ny, nx), optional
        Reduced with "any voxel of the block", so a thin segmented structure is kept.
    limit : int, optional
        Largest side in voxels; by default this machine's OpenGL limit, asked only when a side
        exceeds the guaranteed 2048.
    """
    dims = tuple(int(n) for n in image.dimensions)  # (nx, ny, nz)
    if limit is None:
        if max(dims) <= GUARANTEED_TEXTURE_SIZE:
            return image, mask
        limit = max_texture_size()
    factors = tuple(max(1, math.ceil(n / limit)) for n in dims)
    if factors == (1, 1, 1):
        return image, mask
    nx, ny, nz = dims
    values = np.asarray(image.active_scalars).reshape(nz, ny, nx)
    reduced = _block_mean(values, factors[::-1])
    spacing = np.asarray(image.spacing, dtype=float)
    shift = (np.asarray(factors) - 1) / 2.0 * spacing
    direction = np.asarray(image.direction_matrix, dtype=float)
    origin = np.asarray(image.origin, dtype=float) + direction @ shift
    result = pv.ImageData(
        dimensions=reduced.shape[::-1],
        spacing=tuple(spacing * factors),
        origin=tuple(origin),
        direction_matrix=direction,
    )
    result.point_data[image.active_scalars_name or "values"] = reduced.reshape(-1)
    too_long = ", ".join(f"{n} along {axis}" for n, axis, f in zip(dims, "xyz", factors) if f > 1)
    warnings.warn(
        f"image: {too_long} exceed the GPU's {limit}-voxel 3D texture; rendering a copy averaged over "
        f"blocks of {factors[0]}x{factors[1]}x{factors[2]} voxels (spacing "
        f"{', '.join(f'{s:.3g}' for s in result.spacing)} mm)",
        SpinevtkWarning,
        stacklevel=3,
    )
    if mask is not None:
        mask = _block_any(mask, factors[::-1])
    return result, mask


def _block_mean(values: np.ndarray, factors) -> np.ndarray:
    """Mean over blocks of ``factors`` voxels (z, y, x); the last, partial block is completed with
    copies of its last voxel layer, so every mean sits at the same offset from its block start."""
    reduced = values
    for axis, f in enumerate(factors):
        if f == 1:
            continue
        n = reduced.shape[axis]
        starts = np.arange(0, n, f)
        sums = np.add.reduceat(
            reduced, starts, axis=axis, dtype=np.float64 if reduced.dtype.itemsize > 4 else np.float32
        )
        missing = f - (n - starts[-1])
        if missing:
            last = np.take(reduced, [n - 1], axis=axis).astype(sums.dtype)
            index = [slice(None)] * reduced.ndim
            index[axis] = slice(len(starts) - 1, len(starts))
            sums[tuple(index)] += missing * last
        reduced = sums / f
    if np.issubdtype(values.dtype, np.integer):
        info = np.iinfo(values.dtype)
        return np.clip(np.rint(reduced), info.min, info.max).astype(values.dtype)
    return reduced.astype(values.dtype, copy=False)


def _block_any(mask: np.ndarray, factors) -> np.ndarray:
    for axis, f in enumerate(factors):
        if f > 1:
            mask = np.logical_or.reduceat(mask, np.arange(0, mask.shape[axis], f), axis=axis)
    return mask
