"""``read_dicom``: a DICOM series as a :class:`pyvista.ImageData` in patient LPS millimetres."""

from __future__ import annotations

import json
import os
import warnings

import numpy as np
import pyvista as pv

from ..errors import DicomError, ParameterError, SpinevtkWarning
from .dicomweb import connection_arguments, fetch_for_reading, is_dicomweb_url
from .geometry import Stack, stack_geometry
from .limits import claimed_size_problem, default_memory_budget
from .pixels import (
    CT_AIR_HU,
    read_stored_values,
    read_values_in_one_pass,
    to_modality_values,
    worker_count,
)
from .provenance import SOURCE_PATHS_KEY, remember_source
from .resample import remove_shear, resample_along_normal, uniform_positions
from .series import SeriesInfo, SeriesList, list_series

__all__ = ["read_dicom", "get_metadata", "METADATA_KEY"]

METADATA_KEY = "spinevtk_metadata"
_TILT_CHOICES = ("resample", "shear", "error")


def read_dicom(
    path,
    series=None,
    tilt="resample",
    spacing="resample",
    progress=None,
    max_memory=None,
    workers=None,
    study=None,
    *,
    auth=None,
    token=None,
    headers=None,
    verify=None,
) -> pv.ImageData:
    """Read one DICOM series as a volume with its true geometry and values.

    Parameters
    ----------
    path : str, os.PathLike or sequence of them
        A folder (searched recursively), a list of files or one multi-frame file; or a DICOMweb
        root (``http://...`` or a :class:`spinevtk.pacs.DicomwebServer`), whose instances are
        fetched into a local cache (keyed by SOPInstanceUID) and read like a folder.
    series : int, str, SeriesInfo or None
        Which series: its index in :func:`list_series`, its SeriesInstanceUID, or a SeriesInfo.
        None takes the largest axial CT volume (original images before derived ones) and warns
        when there was more than one candidate.
    tilt : {"resample", "shear", "error"}
        A gantry-tilted (sheared) stack is resampled onto an orthogonal grid with the slice
        plane's axes, so that every input pixel keeps its patient position ("resample"); kept on
        its raw grid with a sheared direction matrix ("shear"); or refused ("error").
    spacing : {"resample", "error"} or float
        Irregular slice spacing or missing slices are resampled linearly to the smallest gap
        ("resample", with a warning), refused ("error"), or resampled to this spacing in mm.
        A stack whose spacing changes part-way (regular parts of different spacings, as when
        the table speed changes) is resampled to the smallest regular spacing, not to the
        short gap where two parts meet. More than three slices missing in a row are refused
        unless a spacing in mm is given.
    progress : bool or None
        Progress bars; None shows them only on a terminal.
    max_memory : int or None
        Largest volume, in bytes, the reader may allocate; checked against the sizes in the
        headers before any pixel is read. None: half of the machine's physical memory, and at most
        half of the address space left under ``RLIMIT_AS`` (``ulimit -v``).
    workers : int or None
        Processes that decode compressed slices (None: every core this process may use; 1
        decodes everything here). The volume does not depend on it.
    study : str, optional
        StudyInstanceUID: read from that study only (needed for a DICOMweb root that holds
        more than one study). With a DICOMweb root and a SeriesInstanceUID only that series is
        fetched.
    auth, token, headers, verify
        For a DICOMweb URL: HTTP basic ``(user, password)``, a bearer token (default
        ``$SPINEVTK_DICOMWEB_TOKEN``), extra request headers, and HTTPS certificate checking
        (True by default, a CA bundle's path, or False, which warns); see
        :class:`spinevtk.pacs.DicomwebServer`. Never shown in errors, logs or the cache.

    Returns
    -------
    pyvista.ImageData
        Point scalars "HU" for CT (int16 when every rescaled value is an integer that fits,
        float32 otherwise; "intensity" for other modalities), array order (slice, row, column)
        with the column index fastest. ``origin`` is the centre of the first voxel,
        ``spacing`` (column, row, slice) in mm and ``direction_matrix`` holds the row, column and
        stacking directions (LPS). :func:`get_metadata` returns the header fields and warnings.

    Raises
    ------
    DicomError
        If nothing readable is there, the series is not a volume, or the policy refuses it.
    ParameterError
        If an argument is not one of the documented values.

    Examples
    --------
    >>> import spinevtk as sv
    >>> img = sv.read_dicom("exam/")                  # doctest: +SKIP
    >>> img.spacing, sv.get_metadata(img)["Modality"]  # doctest: +SKIP
    """
    if tilt not in _TILT_CHOICES:
        raise ParameterError(f"tilt must be one of {_TILT_CHOICES}, got {tilt!r}")
    target_spacing = _check_spacing(spacing)
    workers = worker_count(workers)
    connection = connection_arguments(auth, token, headers, verify)
    if is_dicomweb_url(path):
        path = fetch_for_reading(path, study, series, progress=progress, **connection)
    elif connection:
        raise ParameterError(f"{', '.join(sorted(connection))}: only for a DICOMweb URL, not {path}")
    found = list_series(path, progress=progress, study=study)
    info, choice = _choose(found, series, path)
    if not info.is_volume:
        raise DicomError(f"{info.label} is not a volume: {info.reason}", path)
    messages = list(info.notes)
    first = info.frames[0]
    stack = stack_geometry([f.position for f in info.frames], first.orientation, first.pixel_spacing, path)
    frames = [info.frames[i] for i in stack.order]
    _check_policies(stack, tilt, spacing, path)
    _check_memory(frames, stack, target_spacing, max_memory, path)

    try:
        one_pass = read_values_in_one_pass(frames, progress=progress)
        if one_pass is not None:  # the common CT case: the same values, one pass over the volume
            values, pixel_info, value_range = one_pass
        else:
            stored = read_stored_values(frames, progress=progress, workers=workers)
            values, pixel_info = to_modality_values(stored, frames, first.modality)
            del stored
            value_range = None
    except MemoryError:  # a max_memory= beyond what the machine (or ulimit -v) can give
        raise DicomError(
            f"not enough memory for the volume ({len(frames)} x {first.rows} x {first.columns}) within "
            f"max_memory={max_memory}; the default budget ({default_memory_budget() / 2**30:.3g} GiB "
            "here) checks it before reading",
            path,
        ) from None
    messages += pixel_info.pop("warnings")
    fill = CT_AIR_HU if first.modality == "CT" else float(values.min(initial=0))

    distances = stack.distances
    if stack.n_slices > 1 and (not stack.is_regular or target_spacing is not None):
        targets = uniform_positions(distances, target_spacing, path, default_step=stack.resample_step)
        if not stack.is_regular:
            messages.append(
                f"{stack.spacing_problem()}: resampled linearly to {len(targets)} slices "
                f"{_slice_step(stack, targets, first, messages):.4g} mm apart"
                + (
                    " (the smallest regular spacing)"
                    if target_spacing is None and stack.regular_parts()
                    else ""
                )
            )
        values = resample_along_normal(values, distances, targets)
        distances = targets
        value_range = None
    slice_step = _slice_step(stack, distances, first, messages)

    origin = stack.origin.copy()
    sheared = stack.is_tilted and tilt == "shear"
    if stack.is_tilted:
        messages.append(
            f"gantry tilt of {stack.tilt_degrees:.3f} degrees (header GantryDetectorTilt: "
            f"{first.gantry_tilt if first.gantry_tilt is not None else 'absent'})"
            + ("; kept as a sheared grid" if sheared else "; resampled onto an orthogonal grid")
        )
        if not sheared:
            values, origin = _unshear(values, stack, distances, origin, fill)
            value_range = None
    image = pv.ImageData(
        dimensions=(values.shape[2], values.shape[1], values.shape[0]),
        spacing=(
            stack.pixel_spacing[0],
            stack.pixel_spacing[1],
            stack.stacking_step(slice_step) if sheared else slice_step,
        ),
        origin=tuple(origin),
        direction_matrix=stack.direction_matrix(sheared),
    )
    low, high = value_range or (float(values.min()), float(values.max()))
    if low == high:
        messages.append(f"every voxel has the value {low:g}")
    pixel_info["value_range"] = [low, high]
    name = "HU" if first.modality == "CT" else "intensity"
    image.point_data[name] = values.reshape(-1)
    image.point_data.active_scalars_name = name
    metadata = _metadata(info, choice, stack, tilt, sheared, pixel_info, messages, values.dtype)
    metadata[SOURCE_PATHS_KEY] = [os.path.abspath(name) for name in info.files]
    image.field_data[METADATA_KEY] = np.array([json.dumps(metadata)])
    remember_source(image, metadata[SOURCE_PATHS_KEY])
    for message in messages:
        warnings.warn(f"{info.label}: {message}", SpinevtkWarning, stacklevel=2)
    return image


def get_metadata(image: pv.ImageData) -> dict:
    """The DICOM metadata and warnings :func:`read_dicom` stored with ``image`` ({} if none).

    Parameters
    ----------
    image : pyvista.ImageData
        A volume from :func:`read_dicom` (or any image: those without metadata give {}).

    Returns
    -------
    dict
        Header fields, rescale, padding, tilt and every warning, as plain JSON data.
    """
    if METADATA_KEY not in image.field_data.keys():
        return {}
    return json.loads(str(image.field_data[METADATA_KEY][0]))


def _check_spacing(spacing):
    if isinstance(spacing, str):
        if spacing not in ("resample", "error"):
            raise ParameterError(f"spacing must be 'resample', 'error' or a number of mm, got {spacing!r}")
        return None
    try:
        value = float(spacing)
    except (TypeError, ValueError):
        raise ParameterError(
            f"spacing must be 'resample', 'error' or a number of mm, got {spacing!r}"
        ) from None
    if not (np.isfinite(value) and value > 0):
        raise ParameterError(f"spacing must be a positive number of mm, got {spacing!r}")
    return value


def _choose(found: SeriesList, series, path) -> tuple[SeriesInfo, str]:
    if not found:
        reasons = "; ".join(sorted({f.reason for f in found.skipped})) or "no files"
        raise DicomError(f"no DICOM image series found ({reasons})", path)
    if isinstance(series, SeriesInfo):

        def key(s: SeriesInfo):
            return s.series_uid, s.split, s.n_images, s.rows, s.columns, s.orientation, s.pixel_spacing

        matches = [s for s in found if key(s) == key(series)]
        if not matches:
            raise ParameterError(f"the SeriesInfo {series.label} is not among the series found in {path}")
        # groups of one UID can still look alike (an axial and a coronal stack of the same size)
        return next((s for s in matches if s.index == series.index), matches[0]), "as requested"
    if series is not None:
        return _by_uid_or_index(found, series, path), "as requested"
    volumes = [s for s in found if s.is_volume]
    if not volumes:
        listing = "; ".join(f"{s.label}: {s.reason}" for s in found)
        raise DicomError(f"no series is a volume ({listing})", path)

    def preference(s: SeriesInfo):
        # a stack before a lone slice (a bolus-tracking image is axial too), then axial, original
        return (s.modality == "CT", s.n_images > 1, s.orientation == "axial", s.is_original, s.n_voxels)

    best = max(volumes, key=preference)
    patients = sorted({s.patient_id for s in volumes})
    if len(patients) > 1:
        warnings.warn(
            f"volumes of {len(patients)} patients found ({', '.join(map(repr, patients[:5]))}); "
            f"reading patient {best.patient_id!r} only",
            SpinevtkWarning,
            stacklevel=3,
        )
    choice = (
        "the largest axial CT volume" if preference(best)[:3] == (True, True, True) else "the largest volume"
    )
    if len(volumes) > 1:
        warnings.warn(
            f"{len(volumes)} volumes found; reading {best.label}, {choice}; pass series= to choose",
            SpinevtkWarning,
            stacklevel=3,
        )
    return best, f"{choice} of {len(volumes)}"


def _by_uid_or_index(found: SeriesList, key, path) -> SeriesInfo:
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        if 0 <= key < len(found):
            return found[key]
        raise ParameterError(f"series index {key} is out of range: {len(found)} series found in {path}")
    if isinstance(key, str):
        matches = [s for s in found if s.series_uid == key]
        if not matches:
            raise ParameterError(f"no series with SeriesInstanceUID {key!r} in {path}")
        volumes = [s for s in matches if s.is_volume]
        chosen = max(volumes or matches, key=lambda s: s.n_voxels)
        if len(volumes) > 1:
            warnings.warn(
                f"SeriesInstanceUID {key!r} holds {len(volumes)} volumes ({', '.join(s.label for s in volumes)}); "
                f"reading {chosen.label}, the largest; pass its index to choose",
                SpinevtkWarning,
                stacklevel=4,
            )
        return chosen
    raise ParameterError(f"series must be an index, a SeriesInstanceUID or a SeriesInfo, got {key!r}")


def _check_memory(frames, stack: Stack, target_spacing, max_memory, path) -> None:
    if max_memory is not None and (not isinstance(max_memory, (int, np.integer)) or max_memory <= 0):
        raise ParameterError(f"max_memory must be a positive number of bytes, got {max_memory!r}")
    budget = default_memory_budget() if max_memory is None else int(max_memory)
    first = frames[0]
    # worst case: the stored values and a float32 copy of them exist at once
    slice_bytes = first.rows * first.columns * (max(first.bits_allocated, 8) // 8 + 4)
    slices = len(frames)
    if stack.n_slices > 1 and (not stack.is_regular or target_spacing is not None):
        gap = target_spacing or stack.resample_step
        slices += int(stack.distances[-1] / max(gap, 1e-3)) + 1
    needed = slice_bytes * slices * (2 if stack.is_tilted else 1)
    if needed > budget:
        raise DicomError(
            f"the volume needs up to {needed / 2**30:.3g} GiB ({len(frames)} x {first.rows} x {first.columns}), "
            f"more than the memory budget of {budget / 2**30:.3g} GiB; pass max_memory= to allow more",
            path,
        )
    problem = claimed_size_problem(frames)
    if problem is not None:
        raise problem


# More slices missing in a row than this are not made up by the default spacing="resample"
MAX_FILLED_SLICES_IN_A_ROW = 3


def _check_policies(stack: Stack, tilt: str, spacing, path) -> None:
    if stack.is_tilted and tilt == "error":
        raise DicomError(f"gantry tilt of {stack.tilt_degrees:.3f} degrees and tilt='error'", path)
    if spacing == "error" and not stack.is_regular:
        raise DicomError(f"{stack.spacing_problem()} and spacing='error'", path)
    if spacing == "resample" and stack.regular_parts():
        # parts of different spacing: only the gaps where they meet can be holes
        for gap, spacing_mm in stack.junction_gaps():
            if gap > (MAX_FILLED_SLICES_IN_A_ROW + 1.5) * spacing_mm:
                raise DicomError(
                    f"a gap of {gap:.4g} mm between slices, {gap / spacing_mm:.0f} times the "
                    f"{spacing_mm:.4g} mm spacing beside it: filling it would make up "
                    f"{round(gap / spacing_mm) - 1} slices in a row. Pass spacing=<mm> to resample "
                    "across it anyway, or read the slices on each side as separate lists of files",
                    path,
                )
    elif spacing == "resample" and not stack.is_regular:
        gaps = stack.gaps
        median, widest = float(np.median(gaps)), float(gaps.max())
        if widest > (MAX_FILLED_SLICES_IN_A_ROW + 1.5) * median:
            raise DicomError(
                f"a gap of {widest:.4g} mm between slices, {widest / median:.0f} times the usual "
                f"{median:.4g} mm: filling it would make up {round(widest / median) - 1} slices in a row. "
                "Pass spacing=<mm> to resample across it anyway, or read the slices on each side as "
                "separate lists of files",
                path,
            )


def _slice_step(stack: Stack, distances: np.ndarray, first, messages: list[str]) -> float:
    if len(distances) > 1:
        return float(distances[-1] / (len(distances) - 1))  # least squares, not the first gap
    step = first.spacing_between_slices or first.slice_thickness or 1.0
    messages.append(f"a single slice: its thickness is taken as {step:g} mm")
    return float(step)


def _unshear(values, stack: Stack, distances, origin, fill):
    shift_mm = np.outer(distances, stack.shear)
    shifts_ij = np.column_stack(
        [shift_mm @ stack.row / stack.pixel_spacing[0], shift_mm @ stack.column / stack.pixel_spacing[1]]
    )
    values, (i0, j0) = remove_shear(values, shifts_ij, fill)
    origin = origin + i0 * stack.pixel_spacing[0] * stack.row + j0 * stack.pixel_spacing[1] * stack.column
    return values, origin


def _metadata(info: SeriesInfo, choice, stack: Stack, tilt, sheared, pixel_info, messages, dtype) -> dict:
    first = info.frames[0]
    return {
        "series": info.label,
        "series_choice": choice,
        "SeriesInstanceUID": info.series_uid,
        "SeriesNumber": info.series_number,
        "SeriesDescription": info.description,
        "StudyInstanceUID": info.study_uid,
        "PatientID": info.patient_id,
        "Modality": info.modality,
        "ImageType": list(info.image_type),
        "SliceThickness": first.slice_thickness,
        "GantryDetectorTilt": first.gantry_tilt,
        "window": list(first.window) if first.window else None,
        "source_frames": info.n_images,
        "source_files": len(info.files),
        "source_slice_spacing_mm": stack.slice_spacing,
        "tilt_degrees": stack.tilt_degrees if stack.is_tilted else 0.0,
        "tilt_handling": ("shear" if sheared else "resampled") if stack.is_tilted else None,
        "dtype": str(dtype),
        **pixel_info,
        **{k: v for k, v in first.extra.items() if v not in ("", None)},
        "warnings": messages,
    }
