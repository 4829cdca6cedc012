"""The named transfer functions (:func:`transfer_presets`) and colour maps sampled into points.

Each preset is a builder returning ``(points, units)`` and the keywords it takes with their
defaults; :meth:`TransferFunction.preset <spinevtk.TransferFunction.preset>` and
:meth:`TransferFunction.from_colormap <spinevtk.TransferFunction.from_colormap>` make the
functions from them.
"""

from __future__ import annotations

import numbers

import numpy as np

from ..errors import ParameterError
from .points import _UNITS, STEP_EPSILON, ControlPoint, _choice, _scalar_range, _unit_interval

_BLUE = (0.3, 0.5, 1.0)
_WHITE = (1.0, 1.0, 1.0)
_DENSE = (1.0, 0.95, 0.7)


def _spine(soft_tissue_opacity, bone_opacity, dense_opacity):
    e = STEP_EPSILON
    return [
        (0.0, _BLUE, 0.0),
        (0.2 - e, _BLUE, 0.0),
        (0.2, _BLUE, soft_tissue_opacity),
        (0.5 - e, _BLUE, soft_tissue_opacity),
        (0.5, _WHITE, bone_opacity),
        (0.8 - e, _WHITE, bone_opacity),
        (0.8, _DENSE, dense_opacity),
        (1.0, _DENSE, dense_opacity),
    ], "normalized"


def _ct_bone():
    return [
        (-1024.0, (0.55, 0.45, 0.35), 0.0),
        (150.0, (0.85, 0.75, 0.60), 0.0),
        (300.0, (0.90, 0.82, 0.68), 0.15),
        (700.0, (0.96, 0.91, 0.80), 0.6),
        (1200.0, (1.0, 0.98, 0.94), 0.9),
        (3071.0, (1.0, 1.0, 1.0), 0.9),
    ], "HU"


def _ct_soft_tissue():
    return [
        (-1024.0, (0.0, 0.0, 0.0), 0.0),
        (-300.0, (0.55, 0.25, 0.15), 0.0),
        (-200.0, (0.80, 0.55, 0.35), 0.05),
        (0.0, (0.80, 0.30, 0.25), 0.15),
        (200.0, (0.90, 0.40, 0.35), 0.25),
        (300.0, (0.95, 0.90, 0.85), 0.05),
        (3071.0, (1.0, 1.0, 1.0), 0.1),
    ], "HU"


def _grayscale():
    return [(0.0, (0.0, 0.0, 0.0), 0.0), (1.0, (1.0, 1.0, 1.0), 1.0)], "normalized"


_PRESETS = {
    "spine": (_spine, {"soft_tissue_opacity": 0.08, "bone_opacity": 0.6, "dense_opacity": 0.95}),
    "ct-bone": (_ct_bone, {}),
    "ct-soft-tissue": (_ct_soft_tissue, {}),
    "grayscale": (_grayscale, {}),
}


def transfer_presets() -> list:
    """Names accepted by :meth:`TransferFunction.preset`.

    Examples
    --------
    >>> transfer_presets()
    ['spine', 'ct-bone', 'ct-soft-tissue', 'grayscale']
    """
    return list(_PRESETS)


def colormap_points(name: str, opacity, units: str, n: int, scalar_range) -> tuple[list, str]:
    """``n`` control points sampled from a colour map, and their units.

    Parameters as for :meth:`TransferFunction.from_colormap
    <spinevtk.TransferFunction.from_colormap>`, which makes the function from them.
    """
    units = _choice(units, _UNITS, "units")
    if isinstance(n, bool) or not isinstance(n, (numbers.Integral, np.integer)) or n < 2:
        raise ParameterError(f"n: must be an integer >= 2, got {n!r}")
    n = int(n)
    t = np.linspace(0.0, 1.0, n)
    if not isinstance(name, str):
        raise ParameterError(f"name: must be a colour map name, got {name!r}")
    if name.lower() in ("grayscale", "greyscale"):
        colors = np.repeat(t[:, None], 3, axis=1)
    else:
        import matplotlib

        names = list(matplotlib.colormaps)
        match = name if name in names else next((m for m in names if m.lower() == name.lower()), None)
        if match is None:
            raise ParameterError(
                f"name: unknown colour map {name!r}; try 'grayscale', 'rainbow', 'bone', 'viridis', "
                f"'plasma', 'gray', 'jet' (any of matplotlib's {len(names)})"
            )
        colors = np.asarray(matplotlib.colormaps[match](t))[:, :3]
    if isinstance(opacity, (numbers.Real, np.number)) and not isinstance(opacity, bool):
        opac = np.full(n, _unit_interval(opacity, "opacity"))
    else:
        if isinstance(opacity, (str, bytes)) or not hasattr(opacity, "__len__") or len(opacity) < 2:
            raise ParameterError(f"opacity: must be a number or >= 2 numbers in 0..1, got {opacity!r}")
        o = np.array([_unit_interval(a, f"opacity[{i}]") for i, a in enumerate(opacity)])
        opac = np.interp(t, np.linspace(0.0, 1.0, len(o)), o)
    if units == "HU":
        if scalar_range is None:
            raise ParameterError("scalar_range: required when units='HU' (where the map starts and ends)")
        lo, hi = _scalar_range(scalar_range)
        xs = lo + t * (hi - lo)
    else:
        xs = t
    colors = np.clip(colors, 0.0, 1.0)
    pts = [
        ControlPoint(float(x), tuple(float(c) for c in col), float(np.clip(a, 0.0, 1.0)))
        for x, col, a in zip(xs, colors, opac)
    ]
    return pts, units
