"""Intensity normalisation (paper eq. 2)."""

from __future__ import annotations

import numpy as np
import pyvista as pv

from .errors import ParameterError

__all__ = ["normalize"]


def normalize(image, vmin: float | None = None, vmax: float | None = None):
    """Map intensities linearly to uint8 0..255, as in eq. (2) of the paper.

    ``V_norm = (V - V_min) / (V_max - V_min) * 255``, rounded to the nearest integer (halves to
    even) after clipping to [V_min, V_max].

    Parameters
    ----------
    image : pyvista.ImageData or ndarray
        The volume; for ImageData its active point scalars are used.
    vmin, vmax : float, optional
        The values that map to 0 and 255, in the image's units (HU for CT). By default the
        smallest and largest finite values of the image.

    Returns
    -------
    pyvista.ImageData or ndarray
        Same kind and geometry as ``image``; an ImageData gets one uint8 point array
        "normalized". A constant image (V_max == V_min) maps to 0. NaN maps to 0, +inf to 255
        and -inf to 0.

    Examples
    --------
    >>> import numpy as np
    >>> normalize(np.array([-1000, 0, 1000]))
    array([  0, 128, 255], dtype=uint8)
    """
    if isinstance(image, pv.ImageData):
        values = image.active_scalars
        if values is None:
            raise ParameterError("normalize: the image has no active point scalars")
        result = pv.ImageData(
            dimensions=image.dimensions,
            spacing=image.spacing,
            origin=image.origin,
            direction_matrix=image.direction_matrix,
        )
        result.point_data["normalized"] = _normalize_array(np.asarray(values).reshape(-1), vmin, vmax)
        return result
    return _normalize_array(np.asarray(image), vmin, vmax)


def _normalize_array(values: np.ndarray, vmin, vmax) -> np.ndarray:
    if values.dtype == np.bool_ or not np.issubdtype(values.dtype, np.number):
        if values.dtype != np.bool_:
            raise ParameterError(f"normalize: needs numbers, got dtype {values.dtype}")
        values = values.view(np.uint8)
    low, high = _bounds(values, vmin, vmax)
    if values.dtype in (np.int16, np.uint16, np.int8, np.uint8):
        return _lookup(values, low, high)
    out = np.zeros(values.shape, dtype=np.uint8)
    if high <= low:
        return out
    scaled = (values.astype(np.float64) - low) * 255.0 / (high - low)  # see _lookup on the order
    np.clip(scaled, 0, 255, out=scaled)
    np.rint(scaled, out=scaled)
    np.copyto(out, scaled, casting="unsafe", where=np.isfinite(scaled))
    return out


def _bounds(values: np.ndarray, vmin, vmax) -> tuple[float, float]:
    for name, v in (("vmin", vmin), ("vmax", vmax)):
        if v is not None and not np.isfinite(v):
            raise ParameterError(f"normalize: {name} must be finite, got {v!r}")
    if vmin is None or vmax is None:
        finite = values if np.issubdtype(values.dtype, np.integer) else values[np.isfinite(values)]
        if finite.size == 0:
            return 0.0, 0.0
        vmin = float(finite.min()) if vmin is None else vmin
        vmax = float(finite.max()) if vmax is None else vmax
    return float(vmin), float(vmax)


def _lookup(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """Small integer types through a table: exact, and without a float copy of the volume."""
    info = np.iinfo(values.dtype)
    levels = np.arange(info.min, info.max + 1, dtype=np.float64)
    table = np.zeros(levels.size, dtype=np.uint8)
    if high > low:
        # (v - low) * 255 is exact for integers, so one division leaves an exact half exact and
        # rint takes it to even; multiplying by 255 / (high - low) can push a half over it
        table[:] = np.rint(np.clip((levels - low) * 255.0 / (high - low), 0, 255))
    unsigned = values.view(np.dtype(f"u{values.itemsize}"))
    if info.min < 0:  # int16 value v sits at index v - min, i.e. its bit pattern with the sign bit flipped
        unsigned = unsigned ^ np.array(1 << (8 * values.itemsize - 1), dtype=unsigned.dtype)
    return table[unsigned]
