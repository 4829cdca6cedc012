"""Transfer functions: intensity -> colour and opacity (paper eq. 9 / 17).

A :class:`TransferFunction` is plain data - a sorted list of :class:`ControlPoint` - with
converters to VTK (``vtkColorTransferFunction`` + ``vtkPiecewiseFunction``) and a numpy evaluator
that gives the same numbers as those VTK functions.

Units
-----
``units="HU"`` means the image's own units (HU for a CT from :func:`spinevtk.read_dicom`, 0..255
for the uint8 output of :func:`spinevtk.normalize`). ``units="normalized"`` means the paper's
``v = (V - Vmin) / (Vmax - Vmin)`` in 0..1 (eq. 2 without the factor 255); such a function needs
the image's ``scalar_range = (Vmin, Vmax)`` to be placed on an image: ``x_image = lo + x*(hi-lo)``.

Decisions
---------
* Interpolation ``"linear"``: piecewise linear between points, clamped (constant) outside the
  first and last point - VTK's midpoint 0.5 / sharpness 0.
* Interpolation ``"smooth"``: VTK's own midpoint/sharpness Hermite curve with midpoint 0.5 and
  sharpness :data:`SMOOTH_SHARPNESS` (0.1). Per segment it passes through both control points
  with zero slope there (ease in / ease out, C1 overall), through the mean of the two values at
  the segment's centre, and it is monotone between the two points (never overshoots). The numpy
  evaluator implements the same formula, so ``to_vtk`` gives the same curve.
* Equal x: VTK's functions keep only one point per x (a second ``AddPoint`` at the same x
  replaces the first), so a :class:`TransferFunction` keeps its x strictly increasing. Two points
  given at the same x are read as a *step*: the one given first (for :meth:`add_point` and
  :meth:`move_point`: the point already there) is moved left to ``x - STEP_EPSILON`` (or halfway
  to its left neighbour when that is nearer), the later one keeps ``x``. The value *at* ``x`` is
  thus the later point's, which matches the paper's half-open intervals ``a <= v < b``. Three or
  more points at one x raise :class:`~spinevtk.errors.ParameterError`.
* Steps in the presets are written the same way, as two points :data:`STEP_EPSILON` (1e-3, in
  the function's own units) apart, ending at the threshold.
"""

from .function import TransferFunction
from .points import SMOOTH_SHARPNESS, STEP_EPSILON, ControlPoint
from .presets import transfer_presets

__all__ = [
    "ControlPoint",
    "TransferFunction",
    "transfer_presets",
    "STEP_EPSILON",
    "SMOOTH_SHARPNESS",
]
