"""Where a transfer function is visible: the intensity ranges the empty-space skipping keeps.

:func:`visible_ranges` is what :meth:`TransferFunction.visible_ranges
<spinevtk.TransferFunction.visible_ranges>` returns; the renderer's skipping
(:mod:`spinevtk.render.skipping`, :mod:`spinevtk.render.brick_leaping`) leaps over every brick
whose values all lie outside these ranges.
"""

from __future__ import annotations

import math

import numpy as np


def visible_ranges(xs: np.ndarray, opacities: np.ndarray) -> list:
    """Open intervals of x where a clamped piecewise curve through ``(xs, opacities)`` is above 0.

    Parameters
    ----------
    xs : ndarray
        Control point positions, strictly increasing.
    opacities : ndarray
        Opacity at each position.

    Returns
    -------
    list of (lo, hi) floats
        As :meth:`spinevtk.TransferFunction.visible_ranges` describes them.
    """
    ranges = []
    start = -math.inf if opacities[0] > 0 else None
    n = len(xs)
    for i in range(n):
        if opacities[i] == 0 and start is not None:
            ranges.append((float(start), float(xs[i])))
            start = None
        if i < n - 1 and start is None and (opacities[i] > 0 or opacities[i + 1] > 0):
            start = xs[i]
    if start is not None:
        ranges.append((float(start), math.inf))
    return ranges
