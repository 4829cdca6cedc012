"""Saving a segmentation: a DICOM SEG (highdicom) that references its source series, or any
format of :func:`~spinevtk.write_image`.

A DICOM SEG is only meaningful beside the images it was drawn on: each of its frames references
one source slice (SOPInstanceUID), and the whole references the source series and its frame of
reference. So the mask must lie on the source series' own grid (the grid :func:`read_dicom`
returns for an untilted, regularly spaced series), and the source files must be known: given as
``source=``, or recorded by :func:`read_dicom` for the volume the mask was drawn on
(:func:`spinevtk.io.provenance.source_files`). The frames are matched to the source slices by
position, orientation and pixel spacing, never by file order.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pyvista as pv

from .._files import atomic_path
from ..errors import FormatError, ParameterError, SpinevtkWarning
from .formats import image_format, require, write_image
from .provenance import SOURCE_PATHS_KEY, source_files

__all__ = ["save_segmentation", "write_dicom_seg"]

POSITION_TOLERANCE_MM = 0.01
_TYPE2_COPIED = (
    "PatientName",
    "PatientID",
    "PatientBirthDate",
    "PatientSex",
    "StudyDate",
    "StudyTime",
    "ReferringPhysicianName",
    "StudyID",
    "AccessionNumber",
)
# CIELab display colours of the segments (bone orange first, then distinct hues), as RGB 0..255
_COLOURS = [
    (230, 160, 60),
    (80, 170, 230),
    (120, 200, 90),
    (220, 90, 90),
    (170, 120, 220),
    (240, 220, 80),
    (90, 200, 190),
    (230, 130, 190),
    (150, 150, 150),
    (200, 110, 40),
]


def save_segmentation(segmentation, path, *, source=None, names=None):
    """What :meth:`Segmentation.save` does: ``.dcm`` -> :func:`write_dicom_seg`, else write_image."""
    path = Path(path)
    mask = getattr(segmentation, "mask", segmentation)
    if image_format(path) != "dicom":
        return write_image(mask, path)
    method = getattr(segmentation, "method", None)
    return write_dicom_seg(
        mask,
        path,
        source=source,
        names=names,
        algorithm=f"spinevtk segment_spine method={method}" if method else "spinevtk",
    )


def write_dicom_seg(mask, path, *, source=None, names=None, algorithm="spinevtk") -> Path:
    """Write a label mask as a DICOM Segmentation (binary, one segment per label).

    Parameters
    ----------
    mask : pyvista.ImageData
        Active scalars: 0 outside, a positive integer per segment (a 0/1 mask is one segment,
        "Spine"; a level map one segment per level). Its grid must be the source series' grid.
    path : str or os.PathLike
        The ``.dcm`` file to write (atomically).
    source : str, os.PathLike, sequence of them, or None
        The DICOM folder or files of the series the mask was segmented from. None: the files
        :func:`spinevtk.read_dicom` recorded for the volume (its metadata, or the one volume read
        in this process on the mask's grid).
    names : dict of int to str, optional
        Segment labels by mask value (default "Spine" for 1, "label N" otherwise).
    algorithm : str
        The AlgorithmName recorded with every segment.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FormatError
        No ``source`` given or known, no source series on the mask's grid, an empty mask,
        highdicom missing.
    """
    hd = require("highdicom", "writing a DICOM SEG")
    from pydicom.sr.codedict import codes
    from pydicom.sr.coding import Code

    path = Path(path)
    if not isinstance(mask, pv.ImageData) or mask.active_scalars is None:
        raise ParameterError("write_dicom_seg: mask must be a pyvista.ImageData with active scalars")
    if source is None:
        source, why = source_files(mask)
        if source is None:
            raise FormatError(
                "a DICOM SEG references the images it was drawn on, and they are not known "
                f"({why}): pass source= the DICOM folder or files the image was read from, or segment "
                "the volume sv.read_dicom returned (it records its files: sv.get_metadata(img)"
                f"['{SOURCE_PATHS_KEY}']); a mask from NIfTI/NRRD/MetaImage cannot be saved as "
                "DICOM SEG: save it as .nii.gz, .nrrd or .mha",
                path,
            )
    nx, ny, nz = mask.dimensions
    values = np.asarray(mask.active_scalars).reshape(nz, ny, nx)
    if np.issubdtype(values.dtype, np.floating) and not np.all(values == np.rint(values)):
        raise ParameterError("write_dicom_seg: the mask holds non-integer values; need labels")
    labels = [int(v) for v in np.unique(values) if v > 0]
    if not labels:
        raise FormatError("the mask is empty: a DICOM SEG needs at least one segmented voxel", path)
    if len(labels) > 255:
        raise ParameterError(f"write_dicom_seg: {len(labels)} labels; at most 255 segments")
    datasets = _source_slices(mask, source, path)
    label_map = np.zeros(values.shape, np.uint8)
    for number, label in enumerate(labels, start=1):
        label_map[values == label] = number
    names = dict(names or {})
    descriptions = []
    for number, label in enumerate(labels, start=1):
        text = names.get(label) or ("Spine" if labels == [1] else f"label {label}")
        kind = Code("421060004", "SCT", "Spine") if labels == [1] else codes.SCT.Vertebra
        red, green, blue = _COLOURS[(number - 1) % len(_COLOURS)]
        descriptions.append(
            hd.seg.SegmentDescription(
                segment_number=number,
                segment_label=str(text)[:64],
                segmented_property_category=codes.SCT.AnatomicalStructure,
                segmented_property_type=kind,
                algorithm_type=hd.seg.SegmentAlgorithmTypeValues.AUTOMATIC,
                algorithm_identification=hd.AlgorithmIdentificationSequence(
                    name=algorithm[:64], family=codes.cid7162.MorphologicalOperations, version="0.1.0"
                ),
                display_color=hd.color.CIELabColor.from_rgb(red, green, blue),
            )
        )
    try:
        seg = _segmentation(hd, datasets, label_map, descriptions)
    except (ValueError, TypeError, AttributeError, KeyError) as exc:
        raise FormatError(f"highdicom refused the DICOM SEG: {type(exc).__name__}: {exc}", path) from None
    with atomic_path(path) as tmp:
        seg.save_as(tmp)
    return path


def _segmentation(hd, datasets, label_map, descriptions):
    return hd.seg.Segmentation(
        source_images=datasets,
        pixel_array=label_map,
        segmentation_type=hd.seg.SegmentationTypeValues.BINARY,
        segment_descriptions=descriptions,
        series_instance_uid=hd.UID(),
        series_number=int(getattr(datasets[0], "SeriesNumber", 0) or 0) + 1000,
        sop_instance_uid=hd.UID(),
        instance_number=1,
        manufacturer="spinevtk",
        manufacturer_model_name="spinevtk",
        software_versions="0.1.0",
        device_serial_number="0",
        series_description="spinevtk segmentation",
        omit_empty_frames=True,
    )


def _source_slices(mask: pv.ImageData, source, path) -> list:
    """The source datasets (no pixel data) of every mask slice, in slice order."""
    import pydicom

    from .series import list_series

    direction = np.asarray(mask.direction_matrix, float)
    spacing = np.asarray(mask.spacing, float)
    nx, ny, nz = mask.dimensions
    wanted = np.asarray(mask.origin, float) + np.outer(np.arange(nz) * spacing[2], direction[:, 2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SpinevtkWarning)
        found = list_series(source, progress=False)
    reasons = []
    for info in found:
        if not info.is_volume or info.rows != ny or info.columns != nx:
            continue
        frames = info.frames
        if any(f.orientation is None or f.position is None for f in frames):
            continue
        if len({f.path for f in frames}) != len(frames):
            reasons.append(f"{info.label}: multi-frame sources are not supported")
            continue
        row, column = np.asarray(frames[0].orientation[:3]), np.asarray(frames[0].orientation[3:])
        if not (
            np.allclose(row, direction[:, 0], atol=1e-4)
            and np.allclose(column, direction[:, 1], atol=1e-4)
            and np.allclose(frames[0].pixel_spacing, (spacing[1], spacing[0]), atol=1e-4)
        ):
            reasons.append(f"{info.label}: another orientation or pixel spacing")
            continue
        positions = np.array([f.position for f in frames], float)
        chosen = []
        for k in range(nz):
            distance = np.linalg.norm(positions - wanted[k], axis=1)
            best = int(np.argmin(distance))
            if distance[best] > POSITION_TOLERANCE_MM:
                break
            chosen.append(frames[best].path)
        if len(chosen) == nz:
            datasets = [pydicom.dcmread(p, stop_before_pixels=True) for p in chosen]
            for ds in datasets:  # type 2 attributes highdicom copies: present, possibly empty
                for keyword in _TYPE2_COPIED:
                    if keyword not in ds:
                        setattr(ds, keyword, "")
            return datasets
        reasons.append(
            f"{info.label}: no source slice at the mask's slice {len(chosen)} "
            f"({np.round(wanted[len(chosen)], 3).tolist()} mm)"
        )
    detail = "; ".join(reasons) or "no series of the mask's size"
    raise FormatError(
        f"no series in {_describe_source(source)} lies on the mask's grid ({detail}); a DICOM SEG "
        "needs the mask on "
        "its source slices (a resampled or tilt-corrected volume has none)",
        path,
    )


def _describe_source(source) -> str:
    """``source`` as it was given, or a list of files by its count and first file."""
    if isinstance(source, (str, Path)) or not source:
        return str(source)
    files = list(source)
    return str(files[0]) if len(files) == 1 else f"the {len(files)} source files ({files[0]}, ...)"
