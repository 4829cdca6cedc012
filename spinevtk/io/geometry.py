"""Slice order, spacing and gantry tilt of a stack of parallel DICOM frames.

All quantities are patient LPS millimetres. A stack is described by the slice plane axes
(``row``, ``column``: the direction cosines of ImageOrientationPatient), the slice normal
``normal = row x column``, the signed distance of every slice along the normal, and an in-plane
``shear`` vector: slice k lies at ``origin + d_k * (normal + shear)``. A stack without gantry tilt
has ``shear == 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DicomError

__all__ = ["Stack", "stack_geometry", "DUPLICATE_TOLERANCE_MM"]

DUPLICATE_TOLERANCE_MM = 0.01  # slices closer than this along the normal share a position
# The three tolerances below are floors: each grows to RELATIVE_TOLERANCE of the pixel size or
# of the slice spacing, whichever is smaller, so that positions written with one decimal (0.05 mm
# of rounding per coordinate, 0.09 mm along an oblique direction) are not taken for damage.
LINE_TOLERANCE_MM = 0.05  # slice positions may stray this far from their fitted line
TILT_TOLERANCE_MM = 0.05  # an in-plane drift below this over the whole stack is not a tilt
POSITION_TOLERANCE_MM = 0.1  # a slice further than this from the uniform grid makes the stack irregular
RELATIVE_TOLERANCE = 0.25
MIN_RUN_GAPS = 3  # equal gaps in a row that make a regular part of a stack whose spacing changes


@dataclass
class Stack:
    """Geometry of sorted, parallel slices.

    Attributes
    ----------
    order : ndarray of int
        Indices into the input frames, sorted by position along the normal.
    row, column, normal : ndarray, shape (3,)
        Unit vectors of the slice axes (LPS).
    pixel_spacing : tuple of float
        (x, y) spacing in mm: between columns, between rows.
    distances : ndarray
        Position of every sorted slice along the normal, relative to the first slice, mm.
    origin : ndarray, shape (3,)
        ImagePositionPatient of the first sorted slice (centre of its first pixel), mm.
    shear : ndarray, shape (3,)
        In-plane drift of the slice origin per mm along the normal (zero without tilt).
    tolerance_mm : float
        RELATIVE_TOLERANCE of the smaller of pixel size and median slice gap, mm: how far
        header rounding may move a position (each check has its own floor in mm).
    """

    order: np.ndarray
    row: np.ndarray
    column: np.ndarray
    normal: np.ndarray
    pixel_spacing: tuple[float, float]
    distances: np.ndarray
    origin: np.ndarray
    shear: np.ndarray
    tolerance_mm: float = 0.0

    def _tolerance(self, floor: float) -> float:
        return max(floor, self.tolerance_mm)

    @property
    def n_slices(self) -> int:
        return len(self.order)

    @property
    def gaps(self) -> np.ndarray:
        return np.diff(self.distances)

    @property
    def slice_spacing(self) -> float:
        """Median distance between neighbouring slices along the normal, mm (0 for one slice)."""
        return float(np.median(self.gaps)) if self.n_slices > 1 else 0.0

    @property
    def is_tilted(self) -> bool:
        drift = np.linalg.norm(self.shear) * (self.distances[-1] if self.n_slices > 1 else 0.0)
        return bool(drift > self._tolerance(TILT_TOLERANCE_MM))

    @property
    def tilt_degrees(self) -> float:
        """Signed angle between the stacking direction and the slice normal, degrees.

        Positive when slice origins drift toward +column as the stack advances along the normal
        (the sign Philips writes in GantryDetectorTilt; vendors differ, so compare magnitudes).
        """
        along_column = float(np.dot(self.shear, self.column))
        magnitude = float(np.degrees(np.arctan(np.linalg.norm(self.shear))))
        return magnitude if along_column >= 0 else -magnitude

    @property
    def mean_step(self) -> float:
        """The least-squares spacing of a regular stack: extent / (slices - 1), mm."""
        return float(self.distances[-1] / (self.n_slices - 1)) if self.n_slices > 1 else 0.0

    @property
    def grid_tolerance_mm(self) -> float:
        """How far a slice may lie from the uniform grid: 0.1 mm, or more with coarse pixels
        and slices (:attr:`tolerance_mm`), never more than a quarter of the step."""
        return min(self._tolerance(POSITION_TOLERANCE_MM), 0.25 * self.mean_step)

    @property
    def is_regular(self) -> bool:
        """Whether every slice lies within :attr:`grid_tolerance_mm` of a uniform grid."""
        if self.n_slices < 3:
            return True
        step = self.mean_step
        deviation = np.abs(self.distances - step * np.arange(self.n_slices)).max()
        return bool(deviation <= self.grid_tolerance_mm)

    def regular_parts(self) -> list[tuple[int, int, float]] | None:
        """The regular parts of a stack whose spacing changes part-way, or None.

        A part is at least MIN_RUN_GAPS equal gaps in a row (equal within twice the grid
        tolerance). The stack has parts when it is irregular, consists only of such parts and
        at most one other gap between two neighbouring parts (where they meet, or a missing
        slice), and at least two parts have different spacings.

        Returns
        -------
        list of (first slice, number of gaps, spacing mm), in stacking order; or None.
        """
        if self.is_regular or self.n_slices < 2 * MIN_RUN_GAPS + 1:
            return None
        gaps, tolerance = self.gaps, 2 * self.grid_tolerance_mm
        runs, start = [], 0
        for k in range(1, len(gaps) + 1):
            if k == len(gaps) or abs(gaps[k] - np.mean(gaps[start:k])) > tolerance:
                runs.append((start, k - start))
                start = k
        parts = [
            (first, count, float(np.mean(gaps[first : first + count])))
            for first, count in runs
            if count >= MIN_RUN_GAPS
        ]
        if len(parts) < 2 or runs[0][1] < MIN_RUN_GAPS or runs[-1][1] < MIN_RUN_GAPS:
            return None
        if any(a[1] < MIN_RUN_GAPS and b[1] < MIN_RUN_GAPS for a, b in zip(runs, runs[1:])):
            return None  # two odd gaps in a row: irregular, not parts
        spacings = [p[2] for p in parts]
        if max(spacings) - min(spacings) <= tolerance:
            return None  # one spacing with holes: missing slices, not a change of spacing
        return parts

    def junction_gaps(self) -> list[tuple[float, float]]:
        """Each gap between two regular parts, with the larger spacing of the two parts (mm)."""
        parts = self.regular_parts() or []
        out = []
        for a, b in zip(parts, parts[1:]):
            for k in range(a[0] + a[1], b[0]):
                out.append((float(self.gaps[k]), max(a[2], b[2])))
        return out

    @property
    def resample_step(self) -> float:
        """The step ``spacing="resample"`` uses: the smallest regular spacing of a stack whose
        spacing changes part-way (a short gap where two parts meet would make up slices that
        carry no data), else the smallest gap."""
        parts = self.regular_parts()
        if parts:
            return min(p[2] for p in parts)
        return float(np.min(self.gaps))

    def spacing_problem(self) -> str | None:
        """A sentence describing irregular spacing or missing slices, or None."""
        if self.is_regular:
            return None
        parts = self.regular_parts()
        if parts:
            text = "slice spacing changes: " + ", then ".join(
                f"{spacing:.4g} mm ({count + 1} slices)" for _, count, spacing in parts
            )
            meet = [gap for gap, _ in self.junction_gaps()]
            if meet:
                text += "; " + ", ".join(f"{g:.4g}" for g in meet) + " mm where they meet"
            return text
        gaps = self.gaps
        median = float(np.median(gaps))
        ratios = gaps / median
        missing = np.flatnonzero(np.abs(ratios - np.round(ratios)) < 0.05 * np.round(ratios))
        missing = missing[np.round(ratios[missing]) >= 2]
        irregular = f"slice gaps vary from {gaps.min():.4g} to {gaps.max():.4g} mm (median {median:.4g} mm)"
        if missing.size:
            where = ", ".join(f"{self.distances[i] + median:.4g} mm" for i in missing[:5])
            count = int(np.sum(np.round(ratios[missing]) - 1))
            return f"{count} missing slice(s) (first at {where} from the first slice); {irregular}"
        return irregular

    def direction_matrix(self, sheared: bool) -> np.ndarray:
        """3x3 matrix whose columns are the i, j, k axes; k follows the stack when ``sheared``."""
        k_axis = self.normal + self.shear if sheared else self.normal
        return np.column_stack([self.row, self.column, k_axis / np.linalg.norm(k_axis)])

    def stacking_step(self, spacing_along_normal: float) -> float:
        """Distance in mm between slice origins that are ``spacing_along_normal`` apart."""
        return float(spacing_along_normal * np.linalg.norm(self.normal + self.shear))


def stack_geometry(positions, orientation, pixel_spacing, where=None) -> Stack:
    """Sort slices and measure their spacing and tilt.

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        ImagePositionPatient of every frame, mm.
    orientation : array_like, shape (6,)
        ImageOrientationPatient shared by the frames.
    pixel_spacing : (float, float)
        PixelSpacing as in DICOM: (row spacing, column spacing), mm.
    where : str, optional
        The series or folder, for error messages.

    Returns
    -------
    Stack

    Raises
    ------
    DicomError
        If the orientation is degenerate or the slice positions do not lie on a line.
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    row, column = _unit_axes(orientation, where)
    normal = np.cross(row, column)
    normal /= np.linalg.norm(normal)
    along = positions @ normal
    order = np.argsort(along, kind="stable")
    positions, along = positions[order], along[order]
    distances = along - along[0]
    offsets = positions - positions[0] - np.outer(distances, normal)
    shear = np.zeros(3)
    spacing_row, spacing_column = (float(v) for v in pixel_spacing)
    tolerance = RELATIVE_TOLERANCE * min(
        spacing_row, spacing_column, float(np.median(np.diff(distances))) if len(order) > 1 else np.inf
    )
    if len(order) > 1 and distances[-1] > DUPLICATE_TOLERANCE_MM:
        shear = (distances @ offsets) / (distances @ distances)
        residual = np.linalg.norm(offsets - np.outer(distances, shear), axis=1).max()
        if residual > max(LINE_TOLERANCE_MM, tolerance):
            raise DicomError(
                f"slice positions do not lie on a line (off by up to {residual:.3g} mm); "
                "the frames are not one volume",
                where,
            )
    return Stack(
        order=order,
        row=row,
        column=column,
        normal=normal,
        pixel_spacing=(spacing_column, spacing_row),
        distances=distances,
        origin=positions[0],
        shear=shear,
        tolerance_mm=float(tolerance) if np.isfinite(tolerance) else 0.0,
    )


def duplicate_groups(distances_sorted: np.ndarray) -> list[np.ndarray]:
    """Runs of sorted positions closer than :data:`DUPLICATE_TOLERANCE_MM`, as index arrays."""
    if len(distances_sorted) < 2:
        return []
    apart = np.diff(distances_sorted) > DUPLICATE_TOLERANCE_MM
    if apart.all():  # the usual case: no two slices share a position (np.split would make n arrays)
        return []
    breaks = np.flatnonzero(apart) + 1
    return [run for run in np.split(np.arange(len(distances_sorted)), breaks) if len(run) > 1]


def orientation_label(orientation) -> str:
    """Name it "axial", "coronal" or "sagittal" by the patient axis closest to the slice normal.

    "oblique" when the normal is more than 30 degrees from every patient axis; a gantry tilt of
    20 degrees still makes an axial series.
    """
    try:
        row, column = _unit_axes(orientation, None)
    except DicomError:
        return "unknown"
    normal = np.abs(np.cross(row, column))
    axis = int(np.argmax(normal))
    if normal[axis] < np.cos(np.radians(30)):
        return "oblique"
    return ("sagittal", "coronal", "axial")[axis]


def _unit_axes(orientation, where) -> tuple[np.ndarray, np.ndarray]:
    values = np.asarray(orientation, dtype=np.float64)
    if values.shape != (6,) or not np.all(np.isfinite(values)):
        raise DicomError(f"ImageOrientationPatient must hold 6 numbers, got {orientation!r}", where)
    row, column = values[:3], values[3:]
    norms = np.linalg.norm(row), np.linalg.norm(column)
    if min(norms) < 1e-6:
        raise DicomError(f"ImageOrientationPatient has a zero axis: {orientation!r}", where)
    row, column = row / norms[0], column / norms[1]
    if abs(np.dot(row, column)) > 1e-3:
        raise DicomError(
            f"ImageOrientationPatient axes are not perpendicular (cosine {np.dot(row, column):.4f})", where
        )
    return row, column
