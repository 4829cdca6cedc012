"""spinevtk: interactive volume rendering of CT, the spine first, on VTK and PyVista.

The data flows one way: DICOM files -> :func:`read_dicom` (HU, LPS mm) -> :func:`normalize`
-> segmentation -> binary shell -> rendering. See the README for the two set-up commands.
"""

from . import batch, data, errors, pacs  # batch, pacs: many studies on Dask, DICOMweb (issue 16)
from .errors import DicomError, FormatError, ParameterError, SpinevtkError, SpinevtkWarning
from .intensity import normalize
from .io import (
    SeriesInfo,
    SeriesList,
    get_metadata,
    list_series,
    read_dicom,
    read_image,
    write_image,
    write_mesh,
)
from .measure import SpineMeasurements, StraightenedSpine, measure_spine, straighten
from .render import SpineVolume, add_volume, get_mode, modes, render_png
from .segment import (
    Segmentation,
    Threshold,
    VertebraLevels,
    dice,
    label_vertebrae,
    mask_to_surface,
    segment_spine,
)
from .shell import BinaryShell, binary_shell
from .transfer import ControlPoint, TransferFunction, transfer_presets
from .viewer import Viewer, view

__version__ = "0.1.0"

__all__ = [
    "read_dicom",
    "read_image",
    "write_image",
    "write_mesh",
    "list_series",
    "get_metadata",
    "normalize",
    "SeriesInfo",
    "segment_spine",
    "straighten",
    "StraightenedSpine",
    "measure_spine",
    "SpineMeasurements",
    "label_vertebrae",
    "VertebraLevels",
    "mask_to_surface",
    "dice",
    "Segmentation",
    "Threshold",
    "binary_shell",
    "BinaryShell",
    "TransferFunction",
    "ControlPoint",
    "transfer_presets",
    "SpineVolume",
    "Viewer",
    "view",
    "add_volume",
    "render_png",
    "modes",
    "get_mode",
    "SeriesList",
    "SpinevtkError",
    "DicomError",
    "FormatError",
    "ParameterError",
    "SpinevtkWarning",
    "data",
    "errors",
    "batch",
    "pacs",
]
