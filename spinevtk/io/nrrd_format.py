"""NRRD (``.nrrd``, and ``.nhdr`` with a detached data file) through pynrrd, turned to LPS.

pynrrd returns ``space directions`` with one row per axis (the spacing included) and
``space origin``; the ``space`` field says which world frame they are in. See
:mod:`spinevtk.io.formats`.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..errors import FormatError, SpinevtkWarning
from .formats import Volume, check_size, clean_name, companion, make_image, require

# world frame of the file -> the signs that take it to LPS
_SPACES = {
    "left-posterior-superior": (1.0, 1.0, 1.0),
    "lps": (1.0, 1.0, 1.0),
    "right-anterior-superior": (-1.0, -1.0, 1.0),
    "ras": (-1.0, -1.0, 1.0),
    "left-anterior-superior": (1.0, -1.0, 1.0),
    "las": (1.0, -1.0, 1.0),
}


def read(path: Path):
    nrrd = require("nrrd", "reading NRRD")
    header = nrrd.read_header(str(path))
    datatype = getattr(nrrd.reader, "_determine_datatype", None)  # pynrrd's type table, if it keeps the name
    if datatype is not None and "sizes" in header and "type" in header:
        detached = "data file" in header or "datafile" in header
        check_size(
            header["sizes"],
            np.dtype(datatype(header)).itemsize,
            path,
            compressed=detached or header.get("encoding", "raw") not in ("raw",),
        )
    data, header = nrrd.read(str(path), index_order="F")  # data[i, j, k], i fastest in the file
    if data.ndim not in (2, 3):
        raise FormatError(
            f"a {data.ndim}-D NRRD of sizes {list(data.shape)}; spinevtk reads 2-D and 3-D scalar volumes",
            path,
        )
    if data.dtype.kind not in "iuf":
        raise FormatError(f"values of type {data.dtype}; spinevtk reads scalar volumes", path)
    messages = []
    space = str(header.get("space", "")).strip().lower()
    if space and space not in _SPACES:
        if space.endswith("-time"):
            raise FormatError(f"space {space!r}: a time series; spinevtk reads 3-D volumes", path)
        messages.append(f"space {space!r} is not anatomical: its axes are taken as LPS")
    signs = np.asarray(_SPACES.get(space, (1.0, 1.0, 1.0)))
    n = data.ndim
    if "space directions" in header:
        directions = np.asarray(header["space directions"], dtype=float)  # rows: axes
        if directions.shape[0] != n or np.isnan(directions).any():
            raise FormatError(
                f"space directions {directions.tolist()} do not give every axis a direction", path
            )
        if not space:
            messages.append("no space field: the space directions are taken as LPS")
        columns = directions.T  # (space dimension, axes)
        origin = np.asarray(header.get("space origin", np.zeros(columns.shape[0])), dtype=float)
    else:
        spacings = np.asarray(header.get("spacings", np.ones(n)), dtype=float)
        spacings = np.where(np.isfinite(spacings), spacings, 1.0)
        columns, origin = np.diag(spacings), np.zeros(n)
        messages.append("no space directions: axes taken as LPS, origin 0")
    if columns.shape[0] == 2:  # a 2-D world: embed it in z = 0
        columns, origin = np.vstack([columns, np.zeros(columns.shape[1])]), np.append(origin, 0.0)
    if columns.shape[1] == 2:
        columns = np.column_stack(
            [
                columns,
                np.cross(columns[:, 0], columns[:, 1])
                / max(np.linalg.norm(np.cross(columns[:, 0], columns[:, 1])), 1e-12),
            ]
        )
    if columns.shape != (3, 3) or origin.shape != (3,):
        raise FormatError(f"a {columns.shape[0]}-D world space; spinevtk reads 3-D patient space", path)
    affine = np.eye(4)
    affine[:3, :3] = signs[:, None] * columns
    affine[:3, 3] = signs * origin
    content = str(header.get("content", "")).strip()
    metadata = {
        "format": "nrrd",
        "path": str(path),
        "space": space or None,
        "encoding": header.get("encoding"),
        "content": content or None,
        "dtype": str(data.dtype),
        "warnings": messages,
    }
    for message in messages:
        warnings.warn(f"{path}: {message}", SpinevtkWarning, stacklevel=3)  # read_image's caller
    return make_image(data, affine, clean_name(content) if content else "values", metadata, path)


def write(volume: Volume, path: Path) -> None:
    """LPS space, gzip encoding; ``.nhdr`` writes ``<name>.raw.gz`` beside it, then the header."""
    nrrd = require("nrrd", "writing NRRD")
    header = {
        "space": "left-posterior-superior",
        "space directions": (volume.direction * volume.spacing).T,  # one row per axis
        "space origin": volume.origin,
        "kinds": ["domain", "domain", "domain"],
        "endian": "little",
        "encoding": "gzip",
        "content": clean_name(volume.name),
    }
    data = np.ascontiguousarray(volume.values).astype(volume.values.dtype.newbyteorder("<"), copy=False)
    data = data.transpose(2, 1, 0)
    if path.suffix.lower() != ".nhdr":
        with atomic_path(path) as tmp:
            nrrd.write(tmp, data, header, index_order="F", compression_level=4)  # 9 is 10x slower
        return
    data_path = companion(path, ".raw.gz")
    # pynrrd detaches the data only for a file named .nhdr; write header and data to memory and
    # split them at the blank line that ends a NRRD header
    buffer = io.BytesIO()
    nrrd.write(buffer, data, header, index_order="F", compression_level=4)
    text, payload = buffer.getvalue().split(b"\n\n", 1)
    text += f"\ndata file: {data_path.name}".encode("latin-1")  # pynrrd drops a given one
    with atomic_path(path) as tmp_header, atomic_path(data_path) as tmp_data:  # data renamed first
        Path(tmp_data).write_bytes(payload)
        Path(tmp_header).write_bytes(text + b"\n\n")
