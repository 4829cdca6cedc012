"""Rendered views as DICOM Secondary Capture images of the source study (highdicom)."""

from __future__ import annotations

import numpy as np

from ..errors import DicomError, ParameterError

__all__ = ["views_to_secondary_capture", "view_orientation", "SERIES_NUMBER"]

SERIES_NUMBER = 9901
SERIES_DESCRIPTION = "spinevtk 3D spine views"
# patient LPS axes as the letters of PatientOrientation (L/R, P/A, H/F)
_LETTERS = {0: ("L", "R"), 1: ("P", "A"), 2: ("H", "F")}


def view_orientation(view: str) -> tuple[str, str]:
    """PatientOrientation of a picture from :func:`spinevtk.render_png`: where its rows and columns run.

    The first letter is the patient direction of the screen's left-to-right, the second that of
    top-to-bottom, as the camera of ``view`` sees the patient (``anterior``: ``("L", "F")``).
    """
    from ..render.offscreen import VIEWS

    if view not in VIEWS:
        raise ParameterError(f"view must be one of {sorted(VIEWS)}, got {view!r}")
    towards, up = (np.asarray(v, dtype=float) for v in VIEWS[view])
    right = np.cross(-towards, up)  # looking along -towards with `up` at the top of the screen
    return _letter(right), _letter(-up)


def _letter(direction: np.ndarray) -> str:
    axis = int(np.argmax(np.abs(direction)))
    positive, negative = _LETTERS[axis]
    return positive if direction[axis] > 0 else negative


def views_to_secondary_capture(views: dict, reference, *, series_uid: str | None = None) -> list:
    """Secondary Capture images of rendered views, in a new series of the reference's study.

    Parameters
    ----------
    views : dict
        ``{view name: RGB uint8 array (rows, columns, 3)}``, as :func:`spinevtk.render_png` returns.
    reference : pydicom.Dataset or str or os.PathLike
        A source image (or its file) of the study: patient and study identifiers are copied
        from it; the new series refers to its series.
    series_uid : str, optional
        SeriesInstanceUID of the new series; by default one derived from the reference series
        and the view names, so that storing the same views again replaces them.

    Returns
    -------
    list of highdicom.sc.SCImage
        One image per view (ImageType DERIVED, SECONDARY; ConversionType WSD).
    """
    try:
        import highdicom as hd
        from pydicom.uid import generate_uid
    except ImportError:
        raise DicomError("Secondary Capture output needs highdicom: pip install 'spinevtk[io]'") from None
    import pydicom
    from pydicom.dataset import Dataset
    from pydicom.sequence import Sequence

    if not isinstance(reference, Dataset):
        try:
            reference = pydicom.dcmread(reference, stop_before_pixels=True)
        except Exception as exc:
            raise DicomError(f"cannot be read as the reference of the views ({exc})", reference) from None
    for keyword in ("StudyInstanceUID", "SeriesInstanceUID", "PatientID"):
        if keyword not in reference:
            raise DicomError(f"the reference image has no {keyword}")
    if not views:
        raise ParameterError("views is empty: nothing to store")
    source_series = str(reference.SeriesInstanceUID)
    names = sorted(views)
    series_uid = series_uid or generate_uid(entropy_srcs=[source_series, "spinevtk views", *names])
    images = []
    for number, name in enumerate(names, start=1):
        pixels = np.ascontiguousarray(views[name])
        if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != 3:
            raise ParameterError(
                f"view {name!r} must be an RGB uint8 array (rows, columns, 3), got "
                f"{pixels.dtype} {pixels.shape}"
            )
        image = hd.sc.SCImage.from_ref_dataset(
            ref_dataset=reference,
            pixel_array=pixels,
            photometric_interpretation="RGB",
            bits_allocated=8,
            coordinate_system="PATIENT",
            series_instance_uid=series_uid,
            series_number=SERIES_NUMBER,
            sop_instance_uid=generate_uid(entropy_srcs=[series_uid, name]),
            instance_number=number,
            manufacturer="spinevtk",
            patient_orientation=view_orientation(name),
        )
        image.SeriesDescription = SERIES_DESCRIPTION
        image.ImageComments = f"spinevtk volume rendering, {name} view"
        image.DerivationDescription = f"volume rendering of series {source_series}, {name} view"
        image.BurnedInAnnotation = "NO"
        item = Dataset()
        item.SeriesInstanceUID = source_series
        image.ReferencedSeriesSequence = Sequence([item])
        images.append(image)
    return images
