"""Reading DICOM series into :class:`pyvista.ImageData` (patient LPS millimetres, HU)."""

from .reader import get_metadata, read_dicom
from .series import SeriesInfo, SeriesList, list_series

__all__ = ["read_dicom", "list_series", "get_metadata", "SeriesInfo", "SeriesList"]
