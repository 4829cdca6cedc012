"""Built-in data: the synthetic spine phantom and a writer for DICOM versions of it."""

from .dicom_writer import write_dicom_series
from .levels_phantom import spine_levels_phantom
from .phantom import spine_phantom

__all__ = ["spine_phantom", "spine_levels_phantom", "write_dicom_series"]
