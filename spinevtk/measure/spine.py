"""``measure_spine``: per level body heights, Genant grade, cancellous HU and canal, and the column's
angles (Cobb, lordosis, kyphosis), each with what it was measured from."""

from __future__ import annotations

import csv
import json
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ParameterError, SpinevtkWarning
from ._input import Grid, label_array, values_of
from .straighten import StraightenedSpine, straighten
from .vertebra import measure_level

__all__ = ["measure_spine", "SpineMeasurements", "SpineAngle", "genant_grade", "TABLE_KEYS"]

TABLE_KEYS = (
    "level",
    "body_height_anterior_mm",
    "body_height_middle_mm",
    "body_height_posterior_mm",
    "height_ratio_anterior",
    "height_ratio_middle",
    "height_ratio_posterior",
    "genant_grade",
    "cancellous_hu",
    "canal_area_mm2",
    "canal_ap_mm",
)
"""The columns of :attr:`SpineMeasurements.table`, in order."""

COBB_TOLERANCE_DEG = 5.0
"""A curve ends where the endplates' tilt turns back by more than this (smaller wiggles are noise)."""

NO_BODY = ("C1", "C2", "sacrum")
"""Levels without a body between two discs: no heights, no grade."""


@dataclass(frozen=True)
class SpineAngle:
    """An angle of the column and what it was measured from.

    Attributes
    ----------
    name : str
        ``"cobb"``, ``"lumbar_lordosis"`` or ``"thoracic_kyphosis"``.
    degrees : float
        Cobb: the magnitude; lordosis and kyphosis positive when the column curves the usual way
        (lordosis concave behind, kyphosis concave in front).
    upper, lower : str
        The endplates it is measured between (``"L1 superior endplate"``).
    plane : str
        ``"coronal"`` or ``"sagittal"``: the patient plane the endplates' normals are projected onto.
    """

    name: str
    degrees: float
    upper: str
    lower: str
    plane: str

    def as_dict(self):
        return {
            "name": self.name,
            "degrees": self.degrees,
            "upper": self.upper,
            "lower": self.lower,
            "plane": self.plane,
        }


@dataclass(frozen=True, eq=False)
class SpineMeasurements:
    """The result of :func:`measure_spine`.

    Attributes
    ----------
    table : list of dict
        One dict per level, top down, with the keys of :data:`TABLE_KEYS`: heights in mm (None
        for C1, C2 and the sacrum), the height ratios (anterior / posterior, middle / the larger
        of anterior and posterior, posterior / the mean posterior height of the levels above and
        below), ``genant_grade`` (0-3, None where not
        graded), ``cancellous_hu`` (median HU), ``canal_area_mm2`` and ``canal_ap_mm`` (None where
        the bony ring is open).
    cobb : SpineAngle or None
        The largest coronal curve and its end vertebrae' endplates (None with fewer than 2 levels).
    lordosis : SpineAngle or None
        L1 superior to S1 superior endplate (sagittal), where both are in view and named.
    kyphosis : SpineAngle or None
        T4 superior to T12 inferior endplate (sagittal), where both are in view and named.
    straightened : StraightenedSpine
        The canal's line the levels were measured along.
    warnings : list of str
    timings : dict
        Seconds.
    details : dict
        Name -> what was found for that level (its endplates' normals and body centre in patient
        mm, LPS; the heights' depth, the core's volume in mL), or None where no body was found.
    """

    table: list
    cobb: SpineAngle | None
    lordosis: SpineAngle | None
    kyphosis: SpineAngle | None
    straightened: StraightenedSpine
    warnings: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    details: dict = field(default_factory=dict, repr=False)

    @property
    def cobb_angle_deg(self):
        """The Cobb angle of the largest coronal curve (degrees), or None."""
        return None if self.cobb is None else self.cobb.degrees

    def angles(self):
        """The angles in view, as dicts."""
        return [a.as_dict() for a in (self.cobb, self.lordosis, self.kyphosis) if a is not None]

    def to_csv(self, path):
        """Write :attr:`table` as CSV (one row per level, :data:`TABLE_KEYS` columns). Returns the path."""
        path = Path(path)
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(TABLE_KEYS))
            writer.writeheader()
            for row in self.table:
                writer.writerow({k: "" if row[k] is None else row[k] for k in TABLE_KEYS})
        return path

    def as_dict(self):
        """The table, the angles and the warnings as plain JSON-ready values."""
        return {"levels": self.table, "angles": self.angles(), "warnings": list(self.warnings)}

    def to_json(self, path):
        """Write :meth:`as_dict` as JSON. Returns the path."""
        path = Path(path)
        path.write_text(json.dumps(self.as_dict(), indent=1))
        return path


def genant_grade(reduction):
    """Genant's semiquantitative grade of a height reduction (0..1): 0 below 20%, 1 for 20-25%,
    2 for 25-40%, 3 above 40%; None for NaN."""
    if reduction is None or not np.isfinite(reduction):
        return None
    if reduction < 0.20:
        return 0
    if reduction < 0.25:
        return 1
    if reduction <= 0.40:
        return 2
    return 3


def measure_spine(img, levels, *, names=None, straightened=None) -> SpineMeasurements:
    """Measure every vertebra and the column's angles.

    Parameters
    ----------
    img : pyvista.ImageData
        The CT in HU (LPS mm, any direction matrix).
    levels : VertebraLevels or label ImageData or ndarray (nz, ny, nx)
        One label per vertebra on the image's grid, e.g. from :func:`~spinevtk.label_vertebrae`
        or a reference map.
    names : dict of int to str, optional
        Label value -> name (``{20: "L1", 26: "sacrum"}``); needed for a label map, taken from a
        VertebraLevels. Unnamed levels are measured and shown by their value.
    straightened : StraightenedSpine, optional
        The canal's line to measure along (by default ``straighten(img, levels)``).

    Returns
    -------
    SpineMeasurements
        ``.table``, ``.cobb`` (``.cobb_angle_deg``), ``.lordosis``, ``.kyphosis``,
        ``.to_csv``, ``.to_json``.

    Notes
    -----
    Each body is measured on a rigid grid of LOCAL_MM in its own frame (the axis bisecting its
    endplates' normals), apart from the posterior elements (behind the body's posterior wall
    along the canal's centre line). The heights are the body's extent along that axis at 10%,
    50% and 90% of its depth, in the mid-sagittal plane (median over 5 lines 1 mm apart), each
    end at the endplate's edge in the image (the half maximum where the HU fall most steeply from
    the endplate into the disc, up to 8 mm inside the label's end and 1 mm outside it), so that a
    label holding part of a disc, or cut short by partial volume, measures the body itself. The
    Genant grade is from the largest reduction: 1 - anterior / posterior (wedge), 1 - middle /
    the larger of anterior and posterior (biconcave), 1 - posterior / the mean posterior height
    of the vertebrae above and below (crush; only where both are measured). The endplates are
    planes fitted to the body's top and bottom surfaces over the middle 60% of its footprint. A
    body whose height profile reaches the image's edge (cut by the field of view) has no heights.
    The cancellous HU is the median of the body's core, CORTEX_MM (3 mm) or more inside its
    surface, in the middle half of its height and the front two thirds of its depth (the
    screening's region of interest: the basivertebral veins behind it left out). The canal is
    measured on 64 rays in the plane
    across the body's axis through its middle, from the canal's centre to the spine's mask.

    Examples
    --------
    >>> import spinevtk as sv
    >>> img, truth = sv.data.spine_levels_phantom()
    >>> names = dict(n.split(":") for n in truth.field_data["names"])
    >>> m = sv.measure_spine(img, truth, names={int(k): v for k, v in names.items()})
    >>> m.table[0]["level"]
    'T10'
    """
    start = time.perf_counter()
    grid = Grid.of(img)
    hu = values_of(img)
    labels, given = label_array(levels, grid, "levels")
    if names is not None and not isinstance(names, dict):
        raise ParameterError(f"names: need a dict {{label value: name}}, got {type(names).__name__}")
    names = dict(given or {}) if names is None else {int(k): v for k, v in names.items()}
    present = [int(v) for v in np.unique(labels) if v != 0]
    if not present:
        raise ParameterError("levels: the label map is empty")
    cpr = straightened if straightened is not None else straighten(img, labels, width_mm=10.0, spacing=2.0)
    if not isinstance(cpr, StraightenedSpine):
        raise ParameterError("straightened: need a StraightenedSpine")
    spine = (labels != 0).astype(np.float32)
    hu32 = hu if hu.dtype == np.float32 else hu.astype(np.float32)
    notes, rows, details = [], [], {}
    order = _top_down(labels, present, grid, cpr)
    for value, s_mid, s_top in order:
        name = names.get(value) or str(value)
        level = (labels == value).astype(np.float32)
        is_sacrum = name == "sacrum"
        at = s_top - 15.0 if is_sacrum else s_mid
        found = measure_level(level, hu32, spine, grid, cpr.curve, at, sacrum=is_sacrum)
        if found is not None and not is_sacrum and not np.all(np.isfinite(found["height_mm"])):
            notes.append(f"measure_spine: {name}'s body is cut by the field of view (or open); no heights")
        elif found is None:
            notes.append(f"measure_spine: no vertebral body found for {name}")
        details[name] = found
        rows.append(_row(name, found))
    _grade(rows)
    result = SpineMeasurements(
        table=rows,
        cobb=_cobb(rows, details),
        lordosis=_sagittal(details, "L1", "superior", "sacrum", "superior", "lumbar_lordosis", -1),
        kyphosis=_sagittal(details, "T4", "superior", "T12", "inferior", "thoracic_kyphosis", +1),
        straightened=cpr,
        warnings=notes,
        timings={"total": time.perf_counter() - start},
        details=details,
    )
    for note in notes:
        warnings.warn(note, SpinevtkWarning, stacklevel=2)
    return result


def _top_down(labels, present, grid, cpr):
    """(value, arc length of the body's middle, arc length of its top) per level, top down."""
    out = []
    for value in present:
        idx = np.argwhere(labels == value)
        if len(idx) > 20000:
            idx = idx[:: len(idx) // 20000 + 1]
        xyz = cpr.from_patient(grid.to_world(idx[:, ::-1]))
        front = xyz[xyz[:, 1] < -2.0]
        use = front if len(front) >= 20 else xyz
        out.append((value, float(np.median(use[:, 2])), float(np.percentile(use[:, 2], 98))))
    return sorted(out, key=lambda r: -r[1])


def _row(name, found):
    row = dict.fromkeys(TABLE_KEYS)
    row["level"] = name
    if found is None:
        return row
    if name not in NO_BODY and "height_mm" in found:
        a, m, p = found["height_mm"]
        if np.all(np.isfinite(found["height_mm"])):  # all three or none: a cut body has no ratios
            row["body_height_anterior_mm"] = _num(a)
            row["body_height_middle_mm"] = _num(m)
            row["body_height_posterior_mm"] = _num(p)
    if "cancellous_hu" in found:
        if name != "C1":  # the atlas has no body: its "core" is a lateral mass or the dens
            row["cancellous_hu"] = _num(found["cancellous_hu"], 1)
        row["canal_area_mm2"] = _num(found["canal_area_mm2"], 1)
        row["canal_ap_mm"] = _num(found["canal_ap_mm"])
    return row


def _num(x, digits=2):
    return None if x is None or not np.isfinite(x) else round(float(x), digits)


def _grade(rows):
    """Height ratios and Genant grades in place (the crush term from the neighbours in the table)."""
    posterior = [r["body_height_posterior_mm"] for r in rows]
    for i, row in enumerate(rows):
        a, m, p = (
            row[k] for k in ("body_height_anterior_mm", "body_height_middle_mm", "body_height_posterior_mm")
        )
        if None in (a, m, p) or p <= 0:
            continue
        near = [posterior[j] for j in (i - 1, i + 1) if 0 <= j < len(rows) and posterior[j]]
        row["height_ratio_anterior"] = round(float(a / p), 3)
        row["height_ratio_middle"] = round(float(m / max(a, p)), 3)
        reductions = [1 - a / p, 1 - m / max(a, p)]
        if len(near) == 2:  # a crush is judged against the vertebrae above and below
            row["height_ratio_posterior"] = round(float(p / np.mean(near)), 3)
            reductions.append(1 - p / np.mean(near))
        if not row["level"].startswith("C"):
            row["genant_grade"] = genant_grade(max(reductions))


def _coronal(n):
    return float(np.degrees(np.arctan2(n[0], n[2])))


def _cobb(rows, details):
    """The largest coronal curve: end vertebrae whose endplates' tilt differs most, with no turn
    back of more than COBB_TOLERANCE_DEG between them."""
    ends = []  # (tilt, level, which), top down
    for row in rows:
        d = details.get(row["level"])
        if row["level"] in NO_BODY or d is None or d.get("inferior_normal") is None:
            continue
        if row["body_height_posterior_mm"] is None:  # cut by the field of view: its endplate is not seen
            continue
        ends.append((_coronal(d["superior_normal"]), row["level"], "superior"))
        ends.append((_coronal(d["inferior_normal"]), row["level"], "inferior"))
    if len(ends) < 4:
        return None
    best = None
    tilt = np.array([e[0] for e in ends])
    for i in range(0, len(ends), 2):  # an upper end vertebra's superior endplate
        for j in range(i + 3, len(ends), 2):  # a lower one's inferior endplate
            seg = tilt[i : j + 1]
            rise = seg[-1] - seg[0]
            sign = 1.0 if rise >= 0 else -1.0
            run = sign * seg
            if np.any(np.maximum.accumulate(run) - run > COBB_TOLERANCE_DEG):
                continue
            if np.any(run - np.minimum.accumulate(run[::-1])[::-1] > COBB_TOLERANCE_DEG):
                continue
            if best is None or abs(rise) > best[0]:
                best = (abs(rise), i, j)
    if best is None:
        return None
    _, i, j = best
    return SpineAngle(
        "cobb",
        round(best[0], 2),
        f"{ends[i][1]} superior endplate",
        f"{ends[j][1]} inferior endplate",
        "coronal",
    )


def _sagittal(details, upper, upper_end, lower, lower_end, name, sign):
    """The angle between two named endplates projected onto the sagittal plane."""
    a, b = details.get(upper), details.get(lower)
    if a is None or b is None:
        return None
    na, nb = a.get(f"{upper_end}_normal"), b.get(f"{lower_end}_normal")
    if na is None or nb is None:
        return None

    def tilt(n):  # towards anterior (-y) from superior, degrees
        return float(np.degrees(np.arctan2(-n[1], n[2])))

    degrees = sign * (tilt(na) - tilt(nb))
    lower_name = "S1" if lower == "sacrum" else lower
    return SpineAngle(
        name,
        round(degrees, 2),
        f"{upper} {upper_end} endplate",
        f"{lower_name} {lower_end} endplate",
        "sagittal",
    )
