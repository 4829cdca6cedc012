"""Control points and the checks every transfer-function input goes through.

A point is ``(x, (r, g, b), opacity)``; :func:`_arrange` sorts points by x and turns two points
at one x into a step (see :mod:`spinevtk.transfer`).
"""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError

#: Width of a step realised as two control points (in the transfer function's own units).
STEP_EPSILON = 1e-3
#: VTK sharpness used for ``interpolation="smooth"`` (midpoint is always 0.5).
SMOOTH_SHARPNESS = 0.1
_MIDPOINT = 0.5
_UNITS = ("HU", "normalized")
_INTERPOLATIONS = ("linear", "smooth")


class ControlPoint(NamedTuple):
    """One control point of a transfer function.

    Attributes
    ----------
    x : float
        Position, in the transfer function's units (HU / image units, or normalized 0..1).
    color : tuple of 3 float
        Red, green, blue in 0..1.
    opacity : float
        Opacity (alpha) in 0..1; 0 is fully transparent.
    """

    x: float
    color: tuple
    opacity: float


# --------------------------------------------------------------------------- validation


def _real(value, field: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise ParameterError(f"{field}: must be a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"{field}: must be finite, got {value!r}")
    return out


def _unit_interval(value, field: str) -> float:
    out = _real(value, field)
    if not 0.0 <= out <= 1.0:
        raise ParameterError(f"{field}: must be in 0..1, got {value!r}")
    return out


def _color(value, field: str) -> tuple:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        raise ParameterError(f"{field}: must be 3 numbers (r, g, b) in 0..1, got {value!r}")
    return tuple(_unit_interval(c, f"{field}[{i}]") for i, c in enumerate(value))


def _control_point(value, field: str) -> ControlPoint:
    if isinstance(value, dict):
        missing = [k for k in ("x", "color", "opacity") if k not in value]
        if missing:
            raise ParameterError(f"{field}: missing key(s) {missing}")
        extra = sorted(set(value) - {"x", "color", "opacity"})
        if extra:
            raise ParameterError(f"{field}: unknown key(s) {extra}")
        x, color, opacity = value["x"], value["color"], value["opacity"]
    else:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
            raise ParameterError(f"{field}: must be (x, (r, g, b), opacity), got {value!r}")
        x, color, opacity = value
    return ControlPoint(
        _real(x, f"{field}.x"),
        _color(color, f"{field}.color"),
        _unit_interval(opacity, f"{field}.opacity"),
    )


def _choice(value, allowed, field: str) -> str:
    if isinstance(value, str):
        for a in allowed:
            if value.lower() == a.lower():
                return a
    raise ParameterError(f"{field}: must be one of {list(allowed)}, got {value!r}")


def _scalar_range(scalar_range, field: str = "scalar_range") -> tuple:
    """(lo, hi) floats from a pair or from an image (its active scalars' range)."""
    if hasattr(scalar_range, "get_data_range"):
        scalar_range = scalar_range.get_data_range()
    if (
        isinstance(scalar_range, (str, bytes))
        or not hasattr(scalar_range, "__len__")
        or len(scalar_range) != 2
    ):
        raise ParameterError(f"{field}: must be (lo, hi) in image units, got {scalar_range!r}")
    lo, hi = _real(scalar_range[0], f"{field}[0]"), _real(scalar_range[1], f"{field}[1]")
    if not hi > lo:
        raise ParameterError(f"{field}: needs hi > lo, got {scalar_range!r}")
    return lo, hi


def _arrange(entries: list, field: str = "points") -> list:
    """Sort ``(x, color, opacity, tag)`` entries by x (stable) and resolve equal x as steps.

    Of two entries with the same x the earlier one moves left (see the module docstring).
    """
    entries = sorted(entries, key=lambda e: e[0])
    out = []
    i = 0
    while i < len(entries):
        j = i
        while j + 1 < len(entries) and entries[j + 1][0] == entries[i][0]:
            j += 1
        group = entries[i : j + 1]
        if len(group) > 2:
            raise ParameterError(
                f"{field}: {len(group)} points at x={group[0][0]!r}; at most two points may share an "
                "x (a step)"
            )
        if len(group) == 2:
            x = group[0][0]
            prev = out[-1][0] if out else -math.inf
            cand = x - STEP_EPSILON
            if cand == x:
                cand = float(np.nextafter(x, -math.inf))
            if cand <= prev:
                cand = 0.5 * (prev + x)
            if not (prev < cand < x) or not math.isfinite(cand):
                raise ParameterError(
                    f"{field}: no room for a step at x={x!r} (its left neighbour is too near)"
                )
            out.append((cand,) + tuple(group[0][1:]))
            out.append(group[1])
        else:
            out.append(group[0])
        i = j + 1
    return out
