"""Which DICOM files a volume, or a mask drawn on it, came from.

:func:`spinevtk.read_dicom` records the files it read in the volume's metadata
(``get_metadata(img)["source_paths"]``) and here, by the volume's grid. A mask made from the volume
(``segment_spine``, ``label_vertebrae``) has the same grid but no metadata of its own, so
:func:`source_files` finds its source by that grid, and only when exactly one set of files read in
this process lies on it: two series on one grid are never guessed between.
"""

from __future__ import annotations

import json
from collections import OrderedDict

import numpy as np

__all__ = ["remember_source", "source_files", "SOURCE_PATHS_KEY"]

SOURCE_PATHS_KEY = "source_paths"
MAX_REMEMBERED = 64  # volumes read in this process whose grids are kept (the oldest forgotten first)
_BY_GRID: OrderedDict[tuple, set[tuple[str, ...]]] = OrderedDict()


def _grid_key(image) -> tuple:
    """The grid of ``image`` (dimensions, and origin, spacing and directions rounded to 1 µm)."""
    return (
        tuple(int(n) for n in image.dimensions),
        tuple(np.round(np.asarray(image.origin, float), 3).tolist()),
        tuple(np.round(np.asarray(image.spacing, float), 6).tolist()),
        tuple(np.round(np.asarray(image.direction_matrix, float).ravel(), 6).tolist()),
    )


def remember_source(image, files) -> None:
    """Record that ``image`` was read from ``files`` (called by :func:`spinevtk.read_dicom`)."""
    key = _grid_key(image)
    _BY_GRID.setdefault(key, set()).add(tuple(str(f) for f in files))
    _BY_GRID.move_to_end(key)
    while len(_BY_GRID) > MAX_REMEMBERED:
        _BY_GRID.popitem(last=False)


def source_files(image) -> tuple[list[str] | None, str]:
    """The DICOM files ``image`` (a volume, or a mask on a volume's grid) was read from.

    Returns
    -------
    (files, why)
        ``files`` from the image's own metadata, else from the one volume read by
        :func:`spinevtk.read_dicom` in this process on the same grid; None and the reason when
        neither says (no volume on that grid, or several series on it).
    """
    from .reader import METADATA_KEY

    if METADATA_KEY in image.field_data.keys():
        paths = json.loads(str(image.field_data[METADATA_KEY][0])).get(SOURCE_PATHS_KEY)
        if paths:
            return list(paths), "from the image's metadata"
    candidates = _BY_GRID.get(_grid_key(image), set())
    if len(candidates) == 1:
        return list(next(iter(candidates))), "from the volume read on this grid"
    if candidates:
        return None, f"{len(candidates)} series read in this process lie on the image's grid"
    return None, "no volume read by read_dicom in this process lies on the image's grid"
