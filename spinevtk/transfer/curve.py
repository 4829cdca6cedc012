"""The curve between control points: VTK's own formula, so numpy gives VTK's numbers."""

from __future__ import annotations

import numpy as np

from .points import _MIDPOINT


def _evaluate(xs: np.ndarray, ys: np.ndarray, values, sharpness: float) -> np.ndarray:
    """VTK's vtkPiecewiseFunction::GetTable formula (clamping on, midpoint 0.5), vectorised.

    ``ys`` is (n,) or (n, k); the result has shape ``values.shape`` (+ (k,)). NaN gives NaN.
    """
    v = np.asarray(values, dtype=np.float64)
    flat = v.reshape(-1)
    ys2 = ys.reshape(len(xs), -1)
    out = np.empty((flat.size, ys2.shape[1]), dtype=np.float64)
    idx = np.searchsorted(xs, flat, side="left")  # VTK: advance while x > node.X
    nan = np.isnan(flat)
    below = (idx == 0) & ~nan
    above = (idx >= len(xs)) & ~nan
    mid = ~(below | above | nan)
    out[below] = ys2[0]
    out[above] = ys2[-1]
    out[nan] = np.nan
    if mid.any():
        k = idx[mid]
        x1, x2 = xs[k - 1], xs[k]
        y1, y2 = ys2[k - 1], ys2[k]
        s = (flat[mid] - x1) / (x2 - x1)
        m = _MIDPOINT
        s = np.where(s < m, 0.5 * s / m, 0.5 + 0.5 * (s - m) / (1.0 - m))
        if sharpness < 0.01:
            s = s[:, None]
            res = (1 - s) * y1 + s * y2
        else:
            e = 1.0 + 10 * sharpness
            with np.errstate(invalid="ignore"):
                lo = 0.5 * np.power(s * 2, e)
                hi = 1.0 - 0.5 * np.power((1.0 - s) * 2, e)
            s = np.where(s < 0.5, lo, np.where(s > 0.5, hi, s))[:, None]
            ss = s * s
            sss = ss * s
            h1 = 2 * sss - 3 * ss + 1
            h2 = -2 * sss + 3 * ss
            h3 = sss - 2 * ss + s
            h4 = sss - ss
            t = (1.0 - sharpness) * (y2 - y1)
            res = h1 * y1 + h2 * y2 + h3 * t + h4 * t
            res = np.clip(res, np.minimum(y1, y2), np.maximum(y1, y2))
        out[mid] = res
    shape = v.shape if ys.ndim == 1 else v.shape + (ys2.shape[1],)
    return out.reshape(shape)
