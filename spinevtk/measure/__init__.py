"""Measurements of the spine: straightening along the canal (the CPR grid and the maps between it
and the patient) and per-level figures. Reads the segment stage's results; knows no rendering."""

from .straighten import StraightenedSpine, straighten

__all__ = ["straighten", "StraightenedSpine"]
