"""``write_mesh``: a surface (pyvista.PolyData, patient mm) as STL, PLY, OBJ or VTP, atomically."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pyvista as pv

from .._files import atomic_path
from ..errors import FormatError, ParameterError

__all__ = ["write_mesh", "MESH_FORMATS"]

MESH_FORMATS = (".stl", ".ply", ".obj", ".vtp")


def write_mesh(surface, path) -> Path:
    """Write a triangle surface in the coordinates it holds (patient LPS mm for ``mask_to_surface``).

    Parameters
    ----------
    surface : pyvista.PolyData
    path : str or os.PathLike
        ``.stl`` (binary), ``.ply`` (binary), ``.obj`` or ``.vtp``; written through a temporary
        file and a rename.

    Examples
    --------
    >>> sv.write_mesh(sv.mask_to_surface(seg.mask), "spine.stl")   # doctest: +SKIP
    """
    path = Path(path)
    check_mesh_path(path)
    if not isinstance(surface, pv.PolyData):
        raise ParameterError(f"write_mesh: need a pyvista.PolyData, got {type(surface).__name__}")
    if path.is_dir():
        raise FormatError("is a folder; give the mesh file to write", path)
    writer = _writer(path.suffix.lower())
    try:
        with atomic_path(path) as tmp:
            # VTK's PLY library appends ".ply" to a name without it: write under the real extension
            named = f"{tmp}{path.suffix.lower()}"
            try:
                writer.SetFileName(named)
                writer.SetInputData(surface)
                if not writer.Write() or not os.path.exists(named):
                    raise OSError(5, "the VTK writer failed")
                os.replace(named, tmp)
            finally:
                with contextlib.suppress(OSError):
                    os.unlink(named)
    except OSError as exc:
        raise FormatError(f"cannot write: {exc.strerror or exc}", path) from None
    return path


def check_mesh_path(path) -> None:
    """A FormatError unless ``path`` ends in one of MESH_FORMATS."""
    if Path(path).suffix.lower() not in MESH_FORMATS:
        raise FormatError(f"unknown mesh file extension; spinevtk writes {', '.join(MESH_FORMATS)}", path)


def _writer(extension: str):
    if extension == ".stl":
        from vtkmodules.vtkIOGeometry import vtkSTLWriter

        writer = vtkSTLWriter()
        writer.SetFileTypeToBinary()
    elif extension == ".ply":
        from vtkmodules.vtkIOPLY import vtkPLYWriter

        writer = vtkPLYWriter()
        writer.SetFileTypeToBinary()
    elif extension == ".obj":
        from vtkmodules.vtkIOGeometry import vtkOBJWriter

        writer = vtkOBJWriter()
    else:
        from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

        writer = vtkXMLPolyDataWriter()
    return writer
