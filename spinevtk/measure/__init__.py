"""Measurements of the spine: straightening along the canal (the CPR grid and the maps between it
and the patient) and per-level figures with the column's angles. Reads the segment stage's results;
knows no rendering."""

from .spine import TABLE_KEYS, SpineAngle, SpineMeasurements, genant_grade, measure_spine
from .straighten import StraightenedSpine, straighten

__all__ = [
    "straighten",
    "StraightenedSpine",
    "measure_spine",
    "SpineMeasurements",
    "SpineAngle",
    "genant_grade",
    "TABLE_KEYS",
]
