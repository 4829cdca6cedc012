"""NIfTI-1/2 (``.nii``, ``.nii.gz``) through nibabel; RAS world coordinates turned to LPS.

See :mod:`spinevtk.io.formats` for why nibabel and which affine is used.
"""

from __future__ import annotations

import gzip
import warnings
from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..errors import FormatError, SpinevtkWarning
from .formats import Volume, check_size, clean_name, integer_if_exact, make_image, require

RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0, 1.0])  # its own inverse
_DESCRIP_PREFIX = "spinevtk:"
_UNITS_TO_MM = {"meter": 1000.0, "mm": 1.0, "micron": 0.001, "unknown": 1.0}


def read(path: Path):
    nib = require("nibabel", "reading NIfTI")
    image = nib.load(str(path), mmap=False)  # own the voxels: no read-only map of a file that may be replaced
    if not isinstance(image, (nib.Nifti1Image, nib.Nifti2Image)):
        raise FormatError(f"not a NIfTI image (nibabel reads it as {type(image).__name__})", path)
    header = image.header
    shape = image.shape
    while len(shape) > 3 and shape[-1] == 1:
        shape = shape[:-1]
    if len(shape) > 3:
        raise FormatError(
            f"a {len(shape)}-D image of shape {image.shape}; spinevtk reads 3-D scalar volumes", path
        )
    check_size(
        image.shape, header.get_data_dtype().itemsize, path, compressed=path.name.lower().endswith(".gz")
    )
    raw = np.asanyarray(image.dataobj.get_unscaled()).reshape(shape + (1,) * (3 - len(shape)), order="F")
    if raw.dtype.fields is not None or not (
        np.issubdtype(raw.dtype, np.integer) or np.issubdtype(raw.dtype, np.floating)
    ):
        raise FormatError(f"values of type {raw.dtype} (RGB or complex); spinevtk reads scalar volumes", path)
    # nibabel moves scl_slope/scl_inter from the loaded header into the array proxy (1 and 0 when unset)
    slope, intercept = float(image.dataobj.slope), float(image.dataobj.inter)
    values = integer_if_exact(raw, slope, intercept)

    sform_code, qform_code = int(header["sform_code"]), int(header["qform_code"])
    source = "sform" if sform_code > 0 else "qform" if qform_code > 0 else "pixdim (no sform or qform)"
    if source.startswith("pixdim"):
        # NIfTI-1's method 1 (nifti1.h): x = pixdim[1] i, y = pixdim[2] j, z = pixdim[3] k; nibabel's
        # get_best_affine would give ANALYZE's centred, x-mirrored affine instead
        zooms = [abs(float(z)) or 1.0 for z in header.get_zooms()[:3]]
        affine = np.diag(zooms + [1.0] * (4 - len(zooms)))
    else:
        affine = header.get_best_affine()  # sform if sform_code > 0, else qform if qform_code > 0
    unit = header.get_xyzt_units()[0]
    messages = []
    scale = _UNITS_TO_MM.get(unit, 1.0)
    if scale != 1.0:
        affine = affine.copy()
        affine[:3] *= scale
        messages.append(f"spatial unit {unit}: converted to mm")
    if source.startswith("pixdim"):
        messages.append("no sform or qform: the voxel sizes alone place the image (origin 0, axes RAS)")
    lps = RAS_TO_LPS @ affine
    descrip = header["descrip"].item().decode("latin-1", "replace").strip("\x00 ")
    name = clean_name(descrip[len(_DESCRIP_PREFIX) :]) if descrip.startswith(_DESCRIP_PREFIX) else "values"
    metadata = {
        "format": "nifti",
        "path": str(path),
        "affine_source": source,
        "sform_code": sform_code,
        "qform_code": qform_code,
        "scl_slope": slope,
        "scl_inter": intercept,
        "stored_dtype": str(raw.dtype),
        "dtype": str(values.dtype),
        "description": descrip,
        "warnings": messages,
    }
    for message in messages:
        warnings.warn(f"{path}: {message}", SpinevtkWarning, stacklevel=3)  # read_image's caller
    return make_image(values, lps, name, metadata, path)


def write(volume: Volume, path: Path) -> None:
    """sform and qform both hold the affine (code 1, scanner); a sheared grid gets no qform."""
    nib = require("nibabel", "writing NIfTI")
    affine = RAS_TO_LPS @ volume.lps_affine
    data = volume.xyz
    header = nib.Nifti1Header()
    header.set_data_dtype(data.dtype)
    header.set_xyzt_units("mm")
    header["descrip"] = (_DESCRIP_PREFIX + clean_name(volume.name)).encode()[:79]
    image = nib.Nifti1Image(data, affine, header)
    image.set_sform(affine, code=1)
    if volume.orthonormal:
        image.set_qform(affine, code=1)
    else:  # a quaternion cannot hold a shear: leave it unset rather than wrong
        image.set_qform(None, code=0)
    image.header.set_slope_inter(1.0, 0.0)  # values are stored exactly, never rescaled
    payload = image.to_bytes()
    with atomic_path(path) as tmp:
        if path.name.lower().endswith(".gz"):
            with gzip.open(tmp, "wb", compresslevel=4) as out:
                out.write(payload)
        else:
            Path(tmp).write_bytes(payload)
