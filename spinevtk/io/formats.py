"""``read_image`` and ``write_image``: NIfTI, NRRD, MetaImage and DICOM folders, by extension.

Every format is turned into the same thing on reading: a :class:`pyvista.ImageData` in patient
LPS millimetres (DICOM's frame), with ``origin`` the centre of the first voxel, ``spacing`` in mm
and ``direction_matrix`` the LPS directions of the column (i), row (j) and slice (k) axes; point
scalars in array order (slice, row, column) with the column index fastest. Writing does the
reverse and goes through a temporary file and a rename (:func:`spinevtk._files.atomic_path`), so an
interrupted write never leaves half a file behind.

The readers, and why:

- NIfTI (``.nii``, ``.nii.gz``): nibabel, the reference implementation of the format in Python.
  NIfTI's world frame is RAS, so x and y are negated to get LPS. The affine is nibabel's
  ``get_best_affine``: the sform when ``sform_code > 0``, else the qform when ``qform_code > 0``,
  else the voxel sizes alone, the priority the NIfTI-1 header's comments give. ITK (SimpleITK)
  agrees when the sform code is 1 (scanner); where the sform code is 2 to 4 and the qform code
  is 1 ITK takes the qform instead, and there spinevtk follows nibabel. ``scl_slope`` and
  ``scl_inter`` are applied; the result stays integer (int16 when it fits) when every value is an
  integer, as :func:`~spinevtk.read_dicom` does.
- NRRD (``.nrrd``, ``.nhdr`` with its detached data file): pynrrd, the maintained pure-Python
  reader; its ``space directions`` (one row per axis, spacing included) and ``space origin`` are
  turned to LPS from the ``space`` field (left-posterior-superior, right-anterior-superior,
  left-anterior-superior). Files without a ``space`` are taken as LPS, with a warning.
- MetaImage (``.mha``, ``.mhd`` with its data file): the short ``key = value`` header is parsed
  here with numpy and zlib. VTK's vtkMetaImageReader (9.7) reads ``TransformMatrix`` as rows,
  the transpose of what ITK writes (ITK writes the direction matrix column by column), so an
  oblique MetaImage from ITK would come out rotated the wrong way; ITK's convention is followed
  here and checked against SimpleITK. ``AnatomicalOrientation`` is informational, as in ITK.
- DICOM (a folder, or a ``.dcm`` file): :func:`~spinevtk.read_dicom`.

nibabel and pynrrd are optional (``pip install 'spinevtk[io]'``); a missing one is named in a
one-line error.
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path

import numpy as np
import pyvista as pv

from ..errors import FormatError, ParameterError

__all__ = ["read_image", "write_image", "image_format", "READ_FORMATS", "WRITE_FORMATS"]

# extension -> format name, longest first so that ".nii.gz" wins over ".gz"
_EXTENSIONS = {
    ".nii.gz": "nifti",
    ".nii": "nifti",
    ".nrrd": "nrrd",
    ".nhdr": "nrrd",
    ".mha": "metaimage",
    ".mhd": "metaimage",
    ".dcm": "dicom",
}
READ_FORMATS = (".nii", ".nii.gz", ".nrrd", ".nhdr", ".mha", ".mhd", ".dcm", "a DICOM folder")
WRITE_FORMATS = (".nii", ".nii.gz", ".nrrd", ".nhdr", ".mha", ".mhd")
_PACKAGES = {"nibabel": "nibabel", "nrrd": "pynrrd", "highdicom": "highdicom"}
_MODULES = {"nifti": ".nifti", "nrrd": ".nrrd_format", "metaimage": ".metaimage"}


def image_format(path) -> str:
    """The format of ``path`` from its extension: "nifti", "nrrd", "metaimage" or "dicom".

    Raises
    ------
    FormatError
        When the extension is not one spinevtk reads or writes.
    """
    name = Path(path).name.lower()
    for extension, kind in _EXTENSIONS.items():
        if name.endswith(extension):
            return kind
    raise FormatError(f"unknown image file extension; spinevtk reads {', '.join(READ_FORMATS)}", path)


def read_image(path, **dicom_options) -> pv.ImageData:
    """Read a volume from a NIfTI, NRRD or MetaImage file or a DICOM folder, in LPS millimetres.

    Parameters
    ----------
    path : str, os.PathLike or a sequence of DICOM files
        ``.nii``, ``.nii.gz``, ``.nrrd``, ``.nhdr``, ``.mha``, ``.mhd``; a folder, a ``.dcm``
        file or a list of files is read by :func:`~spinevtk.read_dicom`.
    **dicom_options
        Passed to :func:`~spinevtk.read_dicom` (``series``, ``tilt``, ``spacing``, ...) for DICOM.

    Returns
    -------
    pyvista.ImageData
        One point array, active: the name spinevtk wrote into the file (``"HU"``, ``"mask"``), else
        ``"values"``. Integer files keep their type (int16 HU stays int16). ``origin`` is the first
        voxel's centre in LPS mm, ``direction_matrix`` the LPS axes (flipped and oblique ones kept).
        :func:`~spinevtk.get_metadata` returns ``format``, ``path``, the file's own frame and any
        warnings.

    Raises
    ------
    FormatError
        A missing file, an unknown extension, a file that is not what its extension says, a
        missing optional library (named), or content spinevtk cannot represent (4-D, vectors).

    Examples
    --------
    >>> import spinevtk as sv
    >>> img = sv.read_image("verse/sub-gl003_ct.nii.gz")        # doctest: +SKIP
    >>> img.direction_matrix, img.origin                         # doctest: +SKIP
    """
    if not isinstance(path, (str, os.PathLike)):  # a list of DICOM files
        from .reader import read_dicom

        return read_dicom(path, **dicom_options)
    path = Path(path)
    if path.is_dir():
        from .reader import read_dicom

        return read_dicom(path, **dicom_options)
    if not path.exists():
        raise FormatError("no such file or folder", path)
    kind = image_format(path)
    if kind == "dicom":
        from .reader import read_dicom

        return read_dicom(path, **dicom_options)
    if dicom_options:
        raise ParameterError(f"{path}: {', '.join(dicom_options)} only apply to DICOM")
    module = importlib.import_module(_MODULES[kind], __package__)
    try:
        return module.read(path)
    except (FormatError, ParameterError):
        raise
    except MemoryError:
        raise FormatError("not enough memory for the volume its header describes", path) from None
    except Exception as exc:  # a damaged file surfaces as many kinds of library error
        raise FormatError(f"cannot read as {kind}: {type(exc).__name__}: {_one_line(exc)}", path) from None


def write_image(image, path) -> Path:
    """Write an image or a mask (its active scalars and geometry) to a file chosen by extension.

    Parameters
    ----------
    image : pyvista.ImageData or Segmentation
        The active point scalars are written with their type (uint8 masks, int16 HU, float32...);
        a Segmentation writes its mask. The input is not modified.
    path : str or os.PathLike
        ``.nii``, ``.nii.gz``, ``.nrrd``, ``.nhdr`` (+ ``.raw.gz`` beside it), ``.mha``, ``.mhd``
        (+ ``.zraw`` beside it). Written through a temporary file and a rename.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    FormatError
        An unknown extension, a folder or unwritable place, a missing optional library.
    ParameterError
        When ``image`` is not an image with one-component scalars.

    Examples
    --------
    >>> sv.write_image(seg.mask, "spine.nii.gz")     # doctest: +SKIP
    """
    path = Path(path)
    kind = image_format(path)
    if kind == "dicom":
        raise FormatError(
            "write_image does not write DICOM images; a segmentation's "
            "Segmentation.save(path, source=...) writes a DICOM SEG",
            path,
        )
    volume = image_volume(image)
    if path.is_dir():
        raise FormatError("is a folder; give the file to write", path)
    module = importlib.import_module(_MODULES[kind], __package__)
    try:
        module.write(volume, path)
    except OSError as exc:
        raise FormatError(f"cannot write: {exc.strerror or _one_line(exc)}", path) from None
    except (ValueError, TypeError) as exc:  # the format library refusing the values (e.g. a dtype)
        raise FormatError(f"cannot write as {kind}: {type(exc).__name__}: {_one_line(exc)}", path) from None
    return path


class Volume:
    """What the writers need: values (nz, ny, nx) and the LPS geometry of an image."""

    def __init__(self, values, spacing, origin, direction, name):
        self.values = values
        self.spacing = np.asarray(spacing, float)
        self.origin = np.asarray(origin, float)
        self.direction = np.asarray(direction, float)
        self.name = name

    @property
    def xyz(self) -> np.ndarray:
        """The values as an (nx, ny, nz) view: the index order of NIfTI, NRRD and MetaImage."""
        return self.values.transpose(2, 1, 0)

    @property
    def lps_affine(self) -> np.ndarray:
        """4x4: voxel (i, j, k, 1) to LPS mm."""
        affine = np.eye(4)
        affine[:3, :3] = self.direction * self.spacing
        affine[:3, 3] = self.origin
        return affine

    @property
    def orthonormal(self) -> bool:
        return bool(np.allclose(self.direction.T @ self.direction, np.eye(3), atol=1e-6))


def image_volume(image) -> Volume:
    """A :class:`Volume` of an ImageData's active scalars, or a Segmentation's mask."""
    if hasattr(image, "mask") and isinstance(getattr(image, "mask"), pv.ImageData):
        image = image.mask
    if not isinstance(image, pv.ImageData):
        raise ParameterError(
            f"write_image: need a pyvista.ImageData or a Segmentation, got {type(image).__name__}"
        )
    scalars = image.active_scalars
    if scalars is None:
        raise ParameterError("write_image: the image has no active point scalars")
    scalars = np.asarray(scalars)
    if scalars.ndim != 1:
        raise ParameterError(f"write_image: the active scalars have {scalars.shape[1]} components, need 1")
    if scalars.dtype == np.bool_:
        scalars = scalars.view(np.uint8)
    if not (np.issubdtype(scalars.dtype, np.integer) or np.issubdtype(scalars.dtype, np.floating)):
        raise ParameterError(f"write_image: cannot write values of type {scalars.dtype}")
    nx, ny, nz = image.dimensions
    return Volume(
        scalars.reshape(nz, ny, nx),
        image.spacing,
        image.origin,
        image.direction_matrix,
        image.active_scalars_name or "values",
    )


def make_image(xyz_values, affine_lps, name, metadata, path) -> pv.ImageData:
    """An ImageData from (nx, ny, nz) values and a 4x4 voxel-to-LPS affine.

    The spacing is the length of each affine column; the direction matrix the columns divided by
    it, so a sheared affine stays sheared.
    """
    from .reader import METADATA_KEY

    values = np.asarray(xyz_values)
    if values.ndim == 2:
        values = values[:, :, None]
    if values.ndim != 3:
        raise FormatError(f"a {values.ndim}-D image; spinevtk reads 2-D and 3-D scalar volumes", path)
    linear = np.asarray(affine_lps, float)[:3, :3]
    spacing = np.linalg.norm(linear, axis=0)
    if not np.all(np.isfinite(linear)) or np.any(spacing <= 0):
        raise FormatError(
            f"the voxel-to-world matrix {linear.round(6).tolist()} has a zero or invalid axis", path
        )
    if abs(np.linalg.det(linear / spacing)) < 1e-6:
        raise FormatError("the voxel-to-world matrix is singular", path)
    nx, ny, nz = values.shape
    image = pv.ImageData(
        dimensions=(nx, ny, nz),
        spacing=tuple(spacing),
        origin=tuple(np.asarray(affine_lps, float)[:3, 3]),
        direction_matrix=linear / spacing,
    )
    image.point_data[name] = values.reshape(-1, order="F")
    image.point_data.active_scalars_name = name
    image.field_data[METADATA_KEY] = np.array([json.dumps(metadata)])
    return image


def integer_if_exact(raw: np.ndarray, slope: float, intercept: float) -> np.ndarray:
    """raw * slope + intercept, kept as raw's integer type, int16 or int32 when exact, else float32."""
    if slope == 1 and intercept == 0:
        return raw
    scaled = raw.astype(np.float64) * slope + intercept
    if (
        np.issubdtype(raw.dtype, np.integer)
        and np.all(np.isfinite(scaled))
        and np.all(scaled == np.rint(scaled))
    ):
        low, high = (float(scaled.min()), float(scaled.max())) if scaled.size else (0.0, 0.0)
        for dtype in (np.int16, np.int32):
            if np.iinfo(dtype).min <= low and high <= np.iinfo(dtype).max:
                return scaled.astype(dtype)
    return scaled.astype(np.float32)


def check_size(shape, itemsize, path, compressed: bool) -> None:
    """Refuse, before anything is allocated, a volume larger than the file can hold (uncompressed)
    or than the memory budget (half the physical memory, as :func:`read_dicom`)."""
    from .reader import default_memory_budget

    nbytes = int(np.prod([int(n) for n in shape], dtype=object)) * int(itemsize)
    if not compressed and nbytes > file_size(path):
        raise FormatError(
            f"the header describes {nbytes} bytes of voxels ({' x '.join(map(str, shape))}), "
            f"more than the file's {file_size(path)} bytes: truncated or damaged",
            path,
        )
    budget = default_memory_budget()
    if nbytes > budget:
        raise FormatError(
            f"the header describes a volume of {nbytes / 2**30:.3g} GiB "
            f"({' x '.join(map(str, shape))}), more than the memory budget of {budget / 2**30:.3g} GiB",
            path,
        )


def require(module: str, what: str):
    """Import an optional library, or a one-line FormatError naming the package to install."""
    try:
        return importlib.import_module(module)
    except ImportError:
        package = _PACKAGES.get(module, module)
        raise FormatError(
            f"{what} needs the {package} package: pip install {package} (or pip install 'spinevtk[io]')"
        ) from None


def companion(path: Path, suffix: str) -> Path:
    """The data file beside a detached header: ``scan.nhdr`` -> ``scan.raw.gz``."""
    return path.with_name(path.name[: -len(path.suffix)] + suffix)


def _one_line(exc) -> str:
    text = " ".join(str(exc).split())
    return text[:300] or type(exc).__name__


def clean_name(name: str) -> str:
    """A point-array name fit for a one-line header field."""
    text = "".join(c for c in str(name) if c.isprintable() and c not in "=\n\r:").strip()
    return text[:60] or "values"


def file_size(path) -> int:
    return os.stat(path).st_size
