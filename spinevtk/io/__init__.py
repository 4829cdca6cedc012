"""Reading DICOM series (from a folder, files or a DICOMweb server: :mod:`.dicomweb`; and NIfTI,
NRRD, MetaImage files: :mod:`.formats`) into :class:`pyvista.ImageData` (patient LPS millimetres, HU)."""

from .dicom_seg import write_dicom_seg
from .formats import read_image, write_image
from .mesh import write_mesh
from .reader import get_metadata, read_dicom
from .series import SeriesInfo, SeriesList, list_series

__all__ = [
    "read_dicom",
    "read_image",
    "write_image",
    "write_mesh",
    "write_dicom_seg",
    "list_series",
    "get_metadata",
    "SeriesInfo",
    "SeriesList",
]
