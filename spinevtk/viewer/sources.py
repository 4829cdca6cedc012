"""What the viewer shows: an image (a DICOM path, an ImageData or the built-in phantom) and a
saved session."""

from __future__ import annotations

import json
from pathlib import Path

import pyvista as pv

from ..errors import ParameterError

__all__ = ["load_image", "load_session"]


def load_image(path_or_image=None, series=None):
    """An ImageData as it is, a DICOM path or list of files read, or (None) the built-in phantom.

    ``series`` chooses the volume of a DICOM path (see :func:`spinevtk.read_dicom`).
    """
    from ..data import spine_phantom
    from ..io import read_dicom

    if path_or_image is None or isinstance(path_or_image, pv.ImageData):
        if series is not None:
            raise ParameterError("series= chooses among DICOM series; it needs a DICOM path")
        return spine_phantom(seed=0)[0] if path_or_image is None else path_or_image
    return read_dicom(path_or_image, series=series)


def load_session(path) -> dict:
    """A session saved by :meth:`Viewer.save_state`, read from its JSON file."""
    try:
        state = json.loads(Path(path).read_text())
    except (OSError, ValueError, TypeError) as exc:
        raise ParameterError(f"cannot read the session {path}: {exc}") from None
    if not isinstance(state, dict):
        raise ParameterError(f"the session {path} must be a JSON object")
    return state
