"""What the viewer shows: an image (a DICOM path, an ImageData or the built-in phantom) and a
saved session."""

from __future__ import annotations

import json
from pathlib import Path

import pyvista as pv

from ..errors import ParameterError

__all__ = ["load_image", "load_session", "window_title"]


def load_image(path_or_image=None, series=None, study=None, connection=None):
    """An ImageData as it is, or (None) the built-in phantom, or a volume read from any source
    the readers take: a DICOM folder, file or list of files, a NIfTI, NRRD or MetaImage file
    (:func:`spinevtk.read_image`), or a DICOMweb URL (:func:`spinevtk.read_dicom`).

    Parameters
    ----------
    path_or_image : str, os.PathLike, list of paths, pyvista.ImageData or None
        What to show.
    series : int or str, optional
        Chooses the volume of a DICOM source (see :func:`spinevtk.read_dicom`).
    study : str, optional
        StudyInstanceUID: the study of a DICOMweb server (or of a folder) to read.
    connection : dict, optional
        DICOMweb keywords (``auth``, ``token``, ``headers``, ``verify``); only with a URL.

    Raises
    ------
    ParameterError
        ``series``, ``study`` or ``connection`` given where they do not apply.
    """
    from ..data import spine_phantom
    from ..io import read_dicom, read_image
    from ..io.dicomweb import is_dicomweb_url

    connection = dict(connection or {})
    if path_or_image is None or isinstance(path_or_image, pv.ImageData):
        given = [name for name, v in (("series", series), ("study", study), ("connection", connection)) if v]
        if given:
            raise ParameterError(
                f"{'= and '.join(given)}= chooses among DICOM series; it needs a DICOM path (or a DICOMweb URL)"
            )
        return spine_phantom(seed=0)[0] if path_or_image is None else path_or_image
    if is_dicomweb_url(path_or_image):
        return read_dicom(path_or_image, series=series, study=study, **connection)
    if connection:
        raise ParameterError(f"{path_or_image}: DICOMweb credentials and certificates need a DICOMweb URL")
    dicom_options = {name: v for name, v in (("series", series), ("study", study)) if v is not None}
    return read_image(path_or_image, **dicom_options)


def load_session(path) -> dict:
    """A session saved by :meth:`Viewer.save_state`, read from its JSON file."""
    try:
        state = json.loads(Path(path).read_text())
    except (OSError, ValueError, TypeError) as exc:
        raise ParameterError(f"cannot read the session {path}: {exc}") from None
    if not isinstance(state, dict):
        raise ParameterError(f"the session {path} must be a JSON object")
    return state


def window_title(image) -> str:
    """The window's title: the series it shows (the phantom or an image without DICOM header: so)."""
    from ..io import get_metadata

    series = get_metadata(image).get("series")
    return f"spinevtk - {series}" if series else "spinevtk - image (no DICOM series)"
