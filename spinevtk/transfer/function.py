"""The transfer function itself: :class:`TransferFunction`, its editing, units, JSON, evaluation
and VTK converters (module docstring of :mod:`spinevtk.transfer` for the decisions).
"""

from __future__ import annotations

import json
import numbers

import numpy as np

from ..errors import ParameterError
from .curve import _evaluate
from .points import (
    _INTERPOLATIONS,
    _MIDPOINT,
    _UNITS,
    SMOOTH_SHARPNESS,
    ControlPoint,
    _arrange,
    _choice,
    _color,
    _control_point,
    _real,
    _scalar_range,
    _unit_interval,
)
from .presets import _PRESETS, colormap_points
from .visible import visible_ranges

_FORMAT_VERSION = 1


class TransferFunction:
    """Colour and opacity as functions of intensity, ``TF(v) = [R, G, B, alpha](v)``.

    Parameters
    ----------
    points : sequence
        At least two control points, each a :class:`ControlPoint`, an ``(x, (r, g, b), opacity)``
        tuple or a ``{"x", "color", "opacity"}`` dict. Colours and opacities in 0..1, x finite.
        They are sorted by x; two points at the same x make a step (module docstring).
    units : {"HU", "normalized"}
        ``"HU"``: x in the image's units (HU for CT). ``"normalized"``: x in 0..1 of the image's
        scalar range (paper eq. 2).
    interpolation : {"linear", "smooth"}
        ``"linear"``: piecewise linear. ``"smooth"``: VTK's Hermite curve, midpoint 0.5,
        sharpness :data:`SMOOTH_SHARPNESS`. Both are clamped outside the first/last point.

    Raises
    ------
    ParameterError
        A point, ``units`` or ``interpolation`` is invalid; the message names it.

    Examples
    --------
    >>> tf = TransferFunction([(0, (0, 0, 0), 0.0), (1000, (1, 1, 1), 0.8)], units="HU")
    >>> float(tf.opacity_at(500))
    0.4
    >>> ctf, otf = tf.to_vtk()
    >>> otf.GetValue(500)
    0.4
    """

    def __init__(self, points, units: str = "normalized", interpolation: str = "linear"):
        self._units = _choice(units, _UNITS, "units")
        self._interpolation = _choice(interpolation, _INTERPOLATIONS, "interpolation")
        self._set_points(self._validate_points(points))

    # -- internals ------------------------------------------------------------------------

    @staticmethod
    def _validate_points(points, field: str = "points") -> list:
        if isinstance(points, (str, bytes, dict)) or not hasattr(points, "__iter__"):
            raise ParameterError(f"{field}: must be a sequence of control points, got {points!r}")
        pts = [_control_point(p, f"{field}[{i}]") for i, p in enumerate(points)]
        if len(pts) < 2:
            raise ParameterError(f"{field}: needs at least 2 control points, got {len(pts)}")
        return pts

    def _set_points(self, pts, tag_of_interest=None):
        entries = [(p.x, p.color, p.opacity, i) for i, p in enumerate(pts)]
        arranged = _arrange(entries)
        self._points = tuple(ControlPoint(float(x), tuple(c), float(a)) for x, c, a, _ in arranged)
        if tag_of_interest is None:
            return None
        return next(k for k, e in enumerate(arranged) if e[3] == tag_of_interest)

    def _index(self, index) -> int:
        n = len(self._points)
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (numbers.Integral, np.integer)):
            raise ParameterError(f"index: must be an integer, got {index!r}")
        index = int(index)
        if not -n <= index < n:
            raise ParameterError(f"index: {index} is out of range for {n} points")
        return index % n

    @property
    def _sharpness(self) -> float:
        return 0.0 if self._interpolation == "linear" else SMOOTH_SHARPNESS

    def _arrays(self, scalar_range=None):
        """x, colours, opacities in image units (or the TF's own units when no range is needed)."""
        tf = self if scalar_range is None or self._units == "HU" else self.in_units(scalar_range)
        xs = np.array([p.x for p in tf._points], dtype=np.float64)
        colors = np.array([p.color for p in tf._points], dtype=np.float64)
        opac = np.array([p.opacity for p in tf._points], dtype=np.float64)
        return xs, colors, opac

    # -- properties -----------------------------------------------------------------------

    @property
    def points(self) -> tuple:
        """tuple of ControlPoint: the control points, x strictly increasing."""
        return self._points

    @property
    def units(self) -> str:
        """str: ``"HU"`` (image units) or ``"normalized"`` (0..1 of the scalar range)."""
        return self._units

    @property
    def interpolation(self) -> str:
        """str: ``"linear"`` or ``"smooth"``; settable."""
        return self._interpolation

    @interpolation.setter
    def interpolation(self, value):
        self._interpolation = _choice(value, _INTERPOLATIONS, "interpolation")

    # -- editing --------------------------------------------------------------------------

    def add_point(self, x, color=None, opacity=None) -> int:
        """Insert a control point and return its index in :attr:`points`.

        Parameters
        ----------
        x : float
            Position in the function's units.
        color : (r, g, b), optional
            Floats in 0..1; by default the function's current colour at ``x``.
        opacity : float, optional
            In 0..1; by default the function's current opacity at ``x``.

        Returns
        -------
        int
            Index of the new point. If a point already sits at ``x`` the two make a step: the
            old one moves to ``x - STEP_EPSILON`` and the new one takes ``x``.

        Examples
        --------
        >>> tf = TransferFunction.preset("grayscale")
        >>> tf.add_point(0.5, opacity=0.1)
        1
        """
        x = _real(x, "x")
        color = tuple(float(c) for c in self.color_at(x)) if color is None else _color(color, "color")
        opacity = float(self.opacity_at(x)) if opacity is None else _unit_interval(opacity, "opacity")
        pts = list(self._points) + [ControlPoint(x, color, opacity)]
        return self._set_points(pts, tag_of_interest=len(pts) - 1)

    def move_point(self, index, x=None, color=None, opacity=None) -> int:
        """Change a control point; return its (possibly new) index.

        Moving a point past a neighbour is allowed: the points are re-sorted and the point's new
        index is returned. Landing exactly on another point's x makes a step (that other point
        moves to ``x - STEP_EPSILON``, the moved one takes ``x``).

        Parameters
        ----------
        index : int
            Index into :attr:`points` (negative counts from the end).
        x, color, opacity : optional
            New values; ``None`` keeps the old one.

        Raises
        ------
        ParameterError
            ``index`` out of range, or a bad ``x``/``color``/``opacity``.
        """
        index = self._index(index)
        old = self._points[index]
        new = ControlPoint(
            old.x if x is None else _real(x, "x"),
            old.color if color is None else _color(color, "color"),
            old.opacity if opacity is None else _unit_interval(opacity, "opacity"),
        )
        pts = [p for i, p in enumerate(self._points) if i != index] + [new]
        return self._set_points(pts, tag_of_interest=len(pts) - 1)

    def remove_point(self, index) -> None:
        """Remove a control point; at least two must remain (ParameterError otherwise)."""
        index = self._index(index)
        if len(self._points) <= 2:
            raise ParameterError("index: cannot remove a point, a transfer function keeps at least 2")
        self._points = self._points[:index] + self._points[index + 1 :]

    def copy(self) -> "TransferFunction":
        """An independent copy."""
        return TransferFunction(self._points, self._units, self._interpolation)

    def __eq__(self, other):
        if not isinstance(other, TransferFunction):
            return NotImplemented
        return (self._units, self._interpolation, self._points) == (
            other._units,
            other._interpolation,
            other._points,
        )

    __hash__ = None

    def __repr__(self):
        return (
            f"TransferFunction({len(self._points)} points, units={self._units!r}, "
            f"interpolation={self._interpolation!r})"
        )

    # -- serialisation --------------------------------------------------------------------

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready): ``{"version", "units", "interpolation", "points": [{"x",
        "color", "opacity"}, ...]}``. :meth:`from_dict` restores it exactly."""
        return {
            "version": _FORMAT_VERSION,
            "units": self._units,
            "interpolation": self._interpolation,
            "points": [{"x": p.x, "color": list(p.color), "opacity": p.opacity} for p in self._points],
        }

    @classmethod
    def from_dict(cls, d) -> "TransferFunction":
        """Build from :meth:`to_dict`'s output; ParameterError names any bad field."""
        if not isinstance(d, dict):
            raise ParameterError(f"transfer function: must be a dict, got {type(d).__name__}")
        extra = sorted(set(d) - {"version", "units", "interpolation", "points"})
        if extra:
            raise ParameterError(f"transfer function: unknown key(s) {extra}")
        if "version" in d and (d["version"] != _FORMAT_VERSION or isinstance(d["version"], bool)):
            raise ParameterError(f"version: only {_FORMAT_VERSION} is known, got {d['version']!r}")
        if "points" not in d:
            raise ParameterError("points: missing")
        return cls(
            d["points"], units=d.get("units", "normalized"), interpolation=d.get("interpolation", "linear")
        )

    def to_json(self, indent=None) -> str:
        """JSON text of :meth:`to_dict` (floats written exactly, as Python's repr)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text) -> "TransferFunction":
        """Parse :meth:`to_json`'s text; ParameterError for bad JSON or a bad field."""
        try:
            d = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"transfer function JSON: cannot parse ({exc})") from None
        return cls.from_dict(d)

    # -- units ----------------------------------------------------------------------------

    def in_units(self, scalar_range) -> "TransferFunction":
        """The same function in image units (``units="HU"``).

        Parameters
        ----------
        scalar_range : (lo, hi) or pyvista.ImageData
            The image's ``(Vmin, Vmax)`` in its units; normalized ``x`` maps to ``lo + x*(hi-lo)``.
            Ignored (a copy is returned) when the function is already in image units.

        Examples
        --------
        >>> tf = TransferFunction.preset("grayscale").in_units((-1024, 3071))
        >>> tf.points[-1].x
        3071.0
        """
        if self._units == "HU":
            return self.copy()
        lo, hi = _scalar_range(scalar_range)
        pts = [ControlPoint(lo + p.x * (hi - lo), p.color, p.opacity) for p in self._points]
        return TransferFunction(pts, "HU", self._interpolation)

    def with_opacity_below(self, threshold) -> "TransferFunction":
        """A copy that is transparent below ``threshold`` (in the function's units), with a step there.

        This is the paper's density threshold. Above the threshold the curve keeps its values at
        the control points; with ``interpolation="smooth"`` the two points added at the step
        also reshape the curve between the neighbouring points.

        Examples
        --------
        >>> tf = TransferFunction.preset("grayscale").with_opacity_below(0.5)
        >>> float(tf.opacity_at(0.4)), float(tf.opacity_at(0.75))
        (0.0, 0.75)
        """
        threshold = _real(threshold, "threshold")
        if threshold <= self._points[0].x:
            return self.copy()
        color = tuple(float(c) for c in self.color_at(threshold))
        below = [ControlPoint(p.x, p.color, 0.0) for p in self._points if p.x < threshold]
        above = [p for p in self._points if p.x > threshold]
        if not above:  # everything lies below: transparent throughout
            return TransferFunction(
                below + [ControlPoint(threshold, color, 0.0)], self._units, self._interpolation
            )
        step = [
            ControlPoint(threshold, color, 0.0),
            ControlPoint(threshold, color, float(self.opacity_at(threshold))),
        ]
        return TransferFunction(below + step + above, self._units, self._interpolation)

    # -- evaluation -----------------------------------------------------------------------

    def color_at(self, values, scalar_range=None) -> np.ndarray:
        """Colour at ``values``, the numbers VTK's colour function gives there.

        Parameters
        ----------
        values : float or array_like
            Intensities in image units, or normalized 0..1 when the function is normalized and
            ``scalar_range`` is None.
        scalar_range : (lo, hi) or pyvista.ImageData, optional
            Places a normalized function on the image (see :meth:`in_units`).

        Returns
        -------
        ndarray of float, shape ``values.shape + (3,)``
            RGB in 0..1; NaN for NaN input.

        Examples
        --------
        >>> TransferFunction.preset("grayscale").color_at([0.0, 0.5]).tolist()
        [[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]]
        """
        xs, colors, _ = self._arrays(scalar_range)
        return _evaluate(xs, colors, values, self._sharpness)

    def opacity_at(self, values, scalar_range=None) -> np.ndarray:
        """Opacity (0..1) at ``values``, as VTK's opacity function gives it; arguments as in
        :meth:`color_at`; shape ``values.shape``."""
        xs, _, opac = self._arrays(scalar_range)
        return _evaluate(xs, opac, values, self._sharpness)

    # -- VTK ------------------------------------------------------------------------------

    def to_vtk(self, scalar_range=None):
        """New VTK functions in image units.

        Parameters
        ----------
        scalar_range : (lo, hi) or pyvista.ImageData
            Required when ``units="normalized"``; ignored for ``units="HU"``.

        Returns
        -------
        (vtkColorTransferFunction, vtkPiecewiseFunction)
            Colour (RGB space) and scalar opacity, clamping on, one node per control point with
            midpoint 0.5 and sharpness 0 (linear) or :data:`SMOOTH_SHARPNESS` (smooth).

        Examples
        --------
        >>> ctf, otf = TransferFunction.preset("spine").to_vtk((-1024, 3071))
        >>> otf.GetSize()
        8
        """
        from vtkmodules.vtkCommonDataModel import vtkPiecewiseFunction
        from vtkmodules.vtkRenderingCore import vtkColorTransferFunction

        ctf, otf = vtkColorTransferFunction(), vtkPiecewiseFunction()
        self.update_vtk(ctf, otf, scalar_range)
        return ctf, otf

    def update_vtk(self, color_function, opacity_function, scalar_range=None) -> None:
        """Refill existing VTK functions in place (same objects, new nodes).

        Parameters
        ----------
        color_function : vtkColorTransferFunction or None
        opacity_function : vtkPiecewiseFunction or None
            ``None`` leaves that one alone.
        scalar_range : (lo, hi) or pyvista.ImageData
            As in :meth:`to_vtk`.
        """
        if self._units == "normalized" and scalar_range is None:
            raise ParameterError(
                "scalar_range: required for a normalized transfer function (the image's (Vmin, Vmax))"
            )
        xs, colors, opac = self._arrays(scalar_range)
        sharp = self._sharpness
        if color_function is not None:
            if not hasattr(color_function, "AddRGBPoint"):
                raise ParameterError(
                    f"color_function: must be a vtkColorTransferFunction, got {color_function!r}"
                )
            color_function.RemoveAllPoints()
            color_function.SetColorSpaceToRGB()
            color_function.SetClamping(1)
            color_function.SetAllowDuplicateScalars(0)
            for x, (r, g, b) in zip(xs, colors):
                color_function.AddRGBPoint(float(x), float(r), float(g), float(b), _MIDPOINT, sharp)
        if opacity_function is not None:
            if not hasattr(opacity_function, "AddPoint") or hasattr(opacity_function, "AddRGBPoint"):
                raise ParameterError(
                    f"opacity_function: must be a vtkPiecewiseFunction, got {opacity_function!r}"
                )
            opacity_function.RemoveAllPoints()
            opacity_function.SetClamping(1)
            opacity_function.SetAllowDuplicateScalars(0)
            for x, a in zip(xs, opac):
                opacity_function.AddPoint(float(x), float(a), _MIDPOINT, sharp)

    # -- empty-space skipping -------------------------------------------------------------

    def visible_ranges(self, scalar_range=None) -> list:
        """Intervals of intensity where the opacity is above 0.

        Parameters
        ----------
        scalar_range : (lo, hi) or pyvista.ImageData, optional
            Places a normalized function on the image; without it a normalized function's ranges
            are in normalized units.

        Returns
        -------
        list of (lo, hi) floats
            Sorted, non-overlapping; ``lo`` may be ``-inf`` and ``hi`` ``+inf`` (the function is
            clamped, so a visible first/last point makes everything below/above visible). The set
            where opacity > 0 is exactly the union of the *open* intervals ``(lo, hi)``: the ends
            themselves have opacity 0, and a value outside every range has opacity exactly 0.
            Treating them as closed is conservative. For ``"smooth"`` this is the same set (the
            curve is strictly between its two end values inside a segment); in floating point a
            value within ~1e-100 of a zero end may evaluate to 0, never the other way round.

        Examples
        --------
        >>> TransferFunction.preset("spine").visible_ranges()
        [(0.199, inf)]
        """
        xs, _, opac = self._arrays(scalar_range)
        return visible_ranges(xs, opac)

    # -- presets and colour maps ----------------------------------------------------------

    @classmethod
    def preset(cls, name: str, **kw) -> "TransferFunction":
        """A named transfer function; see :func:`transfer_presets`.

        * ``"spine"`` (normalized; the paper's, section IV.D): v < 0.2 transparent; 0.2 <= v < 0.5
          soft tissue, blue (0.3, 0.5, 1.0), opacity ``soft_tissue_opacity`` (0.08); 0.5 <= v < 0.8
          bone, white, ``bone_opacity`` (0.6); v >= 0.8 (our choice, the paper is silent) dense
          bone / metal, bright white-yellow (1.0, 0.95, 0.7), nearly opaque ``dense_opacity``
          (0.95). Each step is two points ``STEP_EPSILON`` apart ending at the threshold, so the
          value at exactly 0.2, 0.5, 0.8 is the upper class's.
        * ``"ct-bone"`` (HU): transparent below 150 HU, opacity ramp to 0.9 at 1200 HU, ivory
          to white.
        * ``"ct-soft-tissue"`` (HU): fat and soft tissue -200..200 HU reddish (opacity 0.05 to
          0.25), bone faint (opacity 0.05..0.1, ivory).
        * ``"grayscale"`` (normalized): black -> white, opacity 0 -> 1.

        Parameters
        ----------
        name : str
            One of :func:`transfer_presets`.
        **kw
            ``interpolation`` for every preset; ``"spine"`` also takes ``soft_tissue_opacity``,
            ``bone_opacity``, ``dense_opacity``.

        Examples
        --------
        >>> tf = TransferFunction.preset("spine")
        >>> float(tf.opacity_at(0.1))
        0.0
        """
        key = _choice(name, tuple(_PRESETS), "name")
        interpolation = kw.pop("interpolation", "linear")
        builder, knobs = _PRESETS[key]
        unknown = sorted(set(kw) - set(knobs))
        if unknown:
            raise ParameterError(
                f"preset {key!r}: unknown keyword(s) {unknown}; it takes {sorted(knobs) + ['interpolation']}"
            )
        args = {k: _unit_interval(kw.get(k, v), k) for k, v in knobs.items()}
        points, units = builder(**args)
        return cls(points, units=units, interpolation=interpolation)

    @classmethod
    def from_colormap(
        cls,
        name: str,
        opacity=(0.0, 1.0),
        units: str = "normalized",
        n: int = 16,
        scalar_range=None,
        interpolation: str = "linear",
    ) -> "TransferFunction":
        """Sample a colour map into ``n`` evenly spaced control points.

        Parameters
        ----------
        name : str
            ``"grayscale"`` (exact black -> white), or any matplotlib colour map name
            (``matplotlib.colormaps``), e.g. ``"rainbow"``, ``"bone"``, ``"viridis"``; matched
            case-insensitively when there is no exact match.
        opacity : float or sequence of float
            A constant, or opacities evenly spaced over the range (``(0, 1)`` is a ramp) that are
            interpolated linearly at the control points.
        units : {"normalized", "HU"}
            Normalized: points span 0..1. HU: they span ``scalar_range``, which is then required.
        n : int
            Number of control points (>= 2). The colour is exact at the points (matplotlib's
            value at that x) and linear between them.

        Examples
        --------
        >>> tf = TransferFunction.from_colormap("grayscale", n=2)
        >>> tf.points[1].color
        (1.0, 1.0, 1.0)
        """
        points, units = colormap_points(name, opacity, units, n, scalar_range)
        return cls(points, units=units, interpolation=interpolation)
