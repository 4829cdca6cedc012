"""Grouping DICOM frames into series, and telling volumes from everything else."""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field

import numpy as np

from .._progress import progress_bar
from ..errors import DicomError, ParameterError
from .dicomweb import connection_arguments, fetch_for_reading, is_dicomweb_url
from .geometry import duplicate_groups, orientation_label, stack_geometry
from .headers import Frame, SkippedFile, find_files, read_frames
from .limits import default_memory_budget
from .pixels import frame_digest

__all__ = ["SeriesInfo", "SeriesList", "list_series"]

SECONDARY_CAPTURE_PREFIX = "1.2.840.10008.5.1.4.1.1.7"
ORIENTATION_TOLERANCE = 1e-3  # direction cosines closer than this belong to one stack
# Keys that can tell apart frames that share a position inside one series (tried in this order).
_SPLIT_KEYS = ("series_number", "acquisition_number", "temporal_index", "echo_number")


@dataclass
class SeriesInfo:
    """One group of frames that belong together, and whether they form a volume.

    Attributes
    ----------
    index : int
        Position in the list returned by :func:`list_series`; pass it as ``series=`` to
        :func:`read_dicom`.
    series_uid, series_number, description, modality, patient_id, study_uid
        From the headers.
    image_type : tuple of str
        ImageType of the first frame.
    n_images : int
        Number of 2D frames (after exact duplicates were dropped).
    rows, columns : int
        Frame size in pixels.
    orientation : str
        "axial", "coronal", "sagittal", "oblique" or "unknown".
    pixel_spacing : tuple of float or None
        (x, y) in mm.
    slice_spacing : float or None
        Median distance between slices along the normal, mm.
    tilt_degrees : float
        Angle between stacking direction and slice normal (0 without gantry tilt).
    is_volume : bool
        Whether the frames can be stacked into a volume.
    reason : str or None
        Why not, when ``is_volume`` is False.
    notes : list of str
        What was noticed on the way (exact duplicates dropped, split by acquisition).
    spacing_problem : str or None
        Irregular spacing or missing slices, described; None for a regular stack.
    files : tuple of str
        The files holding the frames.
    frames : list
        The frames' parsed headers, in the order read (what :func:`read_dicom` stacks).
    is_original : bool
        False when ImageType says DERIVED (a reconstruction rather than the acquired images).
    split : str
        Where one SeriesInstanceUID held several stacks, what told this one apart (", acquisition
        2"), shown in its label and table row; "" otherwise.
    """

    index: int
    series_uid: str
    series_number: int | None
    description: str
    modality: str
    patient_id: str
    study_uid: str
    image_type: tuple[str, ...]
    n_images: int
    rows: int
    columns: int
    orientation: str
    pixel_spacing: tuple[float, float] | None
    slice_spacing: float | None
    tilt_degrees: float
    is_volume: bool
    reason: str | None
    notes: list[str]
    spacing_problem: str | None
    files: tuple[str, ...] = field(repr=False)
    frames: list[Frame] = field(repr=False, default_factory=list)
    is_original: bool = True
    split: str = ""

    @property
    def n_voxels(self) -> int:
        return self.n_images * self.rows * self.columns

    @property
    def label(self) -> str:
        """A short human description: number, description, size."""
        number = "?" if self.series_number is None else self.series_number
        text = f"#{self.index} series {number}"
        if self.description:
            text += f" '{self.description}'"
        return f"{text} ({self.modality or '?'}, {self.n_images} x {self.rows} x {self.columns}{self.split})"


class SeriesList(list):
    """A list of :class:`SeriesInfo`, with the files that were skipped and a table view.

    Parameters
    ----------
    items : iterable of SeriesInfo
        The series, in the order of their ``index``.
    skipped : iterable
        The files that are not images of a series, each with the reason (``.skipped``).
    """

    def __init__(self, items=(), skipped=()):
        super().__init__(items)
        self.skipped: list[SkippedFile] = list(skipped)

    def table(self) -> str:
        """The series as a fixed-width text table, then the skipped DICOM files and their reasons."""
        several_patients = len({s.patient_id for s in self}) > 1
        header = ("#", "series", "modality", "images", "size", "orientation", "spacing mm", "tilt", "volume")
        if several_patients:
            header = ("patient",) + header
        rows = [header]
        for s in self:
            spacing = (
                f"{s.pixel_spacing[0]:.3g} x {s.pixel_spacing[1]:.3g} x {s.slice_spacing:.3g}"
                if s.pixel_spacing and s.slice_spacing
                else "-"
            )
            name = f"{s.series_number if s.series_number is not None else '?'} {s.description}".strip()
            row = (
                str(s.index),
                name[:28] + s.split,
                s.modality,
                str(s.n_images),
                f"{s.columns}x{s.rows}",
                s.orientation,
                spacing,
                f"{s.tilt_degrees:.1f}" if s.tilt_degrees else "0",
                "yes" if s.is_volume else f"no: {s.reason}",
            )
            rows.append(((s.patient_id[:20] or "?",) if several_patients else ()) + row)
        widths = [max(len(r[i]) for r in rows) for i in range(len(header) - 1)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r[:-1], widths)) + "  " + r[-1] for r in rows]
        unreadable = [f for f in self.skipped if f.is_dicom]
        quiet = len(self.skipped) - len(unreadable)
        for f in unreadable:
            lines.append(f"skipped {f.path}: {f.reason}")
        if quiet:
            lines.append(f"skipped {quiet} file(s) that are not DICOM")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def list_series(
    path, progress=None, study=None, *, auth=None, token=None, headers=None, verify=None
) -> SeriesList:
    """Find every DICOM series under ``path`` and say which ones are volumes.

    Parameters
    ----------
    path : str, os.PathLike or sequence of them
        A folder (searched recursively), a list of files or a single (multi-frame) file; or a
        DICOMweb root (``http://...``, or a :class:`spinevtk.pacs.DicomwebServer`): the study's
        instances are fetched into the local cache and listed like a folder.
    progress : bool or None
        Show a progress bar while reading headers; None shows one only on a terminal.
    study : str, optional
        StudyInstanceUID: only that study's series. Needed for a DICOMweb root that holds more
        than one study.
    auth, token, headers, verify
        For a DICOMweb root: credentials and certificate checking, as :func:`spinevtk.read_dicom`.

    Returns
    -------
    SeriesList
        The series, largest volumes of each study first, and ``.skipped``: the files not used,
        each with its reason (non-DICOM files, DICOMDIR index files, unreadable files).

    Raises
    ------
    DicomError
        If ``path`` does not exist or holds no file at all.

    Examples
    --------
    >>> import spinevtk as sv
    >>> series = sv.list_series("exam/")             # doctest: +SKIP
    >>> print(series.table())                         # doctest: +SKIP
    """
    connection = connection_arguments(auth, token, headers, verify)
    if is_dicomweb_url(path):
        path = fetch_for_reading(path, study, None, progress=progress, **connection)
    elif connection:
        raise ParameterError(f"{', '.join(sorted(connection))}: only for a DICOMweb URL, not {path}")
    files = find_files(path)
    if not files:
        raise DicomError("the folder holds no files", path)
    frames: list[Frame] = []
    skipped: list[SkippedFile] = []
    for name in progress_bar(files, "reading headers", progress):
        result = read_frames(name)
        if isinstance(result, SkippedFile):
            skipped.append(result)
        else:
            frames.extend(result)
    groups: dict[tuple, list[Frame]] = defaultdict(list)
    for frame in frames:
        groups[_group_key(frame)].append(frame)
    infos: list[SeriesInfo] = []
    for members in groups.values():
        for cluster in _orientation_clusters(members):
            infos.extend(_describe(cluster))
    if study is not None:
        infos = [info for info in infos if info.study_uid == study]
        if not infos:
            raise DicomError(f"no series of study {study!r}", path)
    infos.sort(
        key=lambda s: (
            s.study_uid,
            s.series_number if s.series_number is not None else 1 << 30,
            s.series_uid,
            not s.is_volume,
            -s.n_voxels,
        )
    )
    for index, info in enumerate(infos):
        info.index = index
    return SeriesList(infos, skipped)


def _group_key(frame: Frame) -> tuple:
    image_type = frame.image_type
    return (
        frame.patient_id,
        frame.study_uid,
        # without a SeriesInstanceUID (anonymised exports) the SeriesNumber keeps series apart
        frame.series_uid or ("no SeriesInstanceUID", frame.series_number),
        frame.sop_class_uid.startswith(SECONDARY_CAPTURE_PREFIX),
        image_type[:1],
        "LOCALIZER" in image_type,
        frame.rows,
        frame.columns,
        frame.samples_per_pixel,
        # two fields of view reconstructed under one UID are two volumes (0.001 mm: header jitter)
        None if frame.pixel_spacing is None else tuple(round(float(v), 3) for v in frame.pixel_spacing),
    )


def _orientation_clusters(frames: list[Frame]) -> list[list[Frame]]:
    """Frames split by orientation, within ORIENTATION_TOLERANCE per direction cosine.

    Rounding would put cosines that differ by 1e-9 into different bins; clusters do not. Each
    cluster's frames get the cluster's mean orientation, so header jitter cannot tilt a volume.
    """
    clusters: list[tuple[np.ndarray, list[Frame]]] = []
    without: list[Frame] = []
    for frame in frames:
        if frame.orientation is None:
            without.append(frame)
            continue
        cosines = np.asarray(frame.orientation, dtype=float)
        for reference, members in clusters:
            if np.max(np.abs(cosines - reference)) <= ORIENTATION_TOLERANCE:
                members.append(frame)
                break
        else:
            clusters.append((cosines, [frame]))
    result = []
    for _, members in clusters:
        mean = tuple(float(v) for v in np.mean([f.orientation for f in members], axis=0))
        for frame in members:
            frame.orientation = mean
        result.append(members)
    if without:
        if result:
            result[0].extend(without)  # reported as missing geometry with the series they belong to
        else:
            result.append(without)
    return result


def _describe(frames: list[Frame]) -> list[SeriesInfo]:
    """SeriesInfo for one group, split further where frames share positions."""
    frames, dropped = _drop_frames_without_geometry(frames)
    frames, duplicates = _drop_exact_duplicates(frames)
    notes = _uid_notes(frames) + dropped + duplicates  # UIDs of the images kept: a dropped copy is said once
    reason = _not_volume_reason(frames[0]) or _missing_geometry(frames)
    if reason is None:
        clash = _position_clash(frames)
        if clash is not None:
            parts = _split_on_clash(frames)
            if parts is not None:
                key, subsets = parts
                return [
                    _info(
                        subset,
                        notes + [f"split from series by {key.replace('_', ' ')}"],
                        None,
                        f", {key.split('_')[0]} {value}",
                    )
                    for value, subset in subsets
                ]
            reason = clash
    return [_info(frames, notes, reason)]


def _info(frames: list[Frame], notes: list[str], reason: str | None, split: str = "") -> SeriesInfo:
    first = frames[0]
    slice_spacing, tilt, spacing_problem = None, 0.0, None
    if reason is None:
        try:
            stack = stack_geometry([f.position for f in frames], first.orientation, first.pixel_spacing)
            if stack.n_slices > 1:
                slice_spacing = stack.slice_spacing
            if stack.is_tilted:
                tilt = stack.tilt_degrees
            spacing_problem = stack.spacing_problem()
        except DicomError as exc:
            reason = str(exc)
    return SeriesInfo(
        index=-1,
        series_uid=first.series_uid,
        series_number=first.series_number,
        description=first.series_description,
        modality=first.modality,
        patient_id=first.patient_id,
        study_uid=first.study_uid,
        image_type=first.image_type,
        n_images=len(frames),
        rows=first.rows,
        columns=first.columns,
        orientation=orientation_label(first.orientation) if first.orientation else "unknown",
        pixel_spacing=(first.pixel_spacing[1], first.pixel_spacing[0]) if first.pixel_spacing else None,
        slice_spacing=slice_spacing,
        tilt_degrees=tilt,
        is_volume=reason is None,
        reason=reason,
        notes=notes,
        spacing_problem=spacing_problem,
        files=tuple(dict.fromkeys(f.path for f in frames)),
        frames=frames,
        is_original=first.image_type[:1] != ("DERIVED",),
        split=split,
    )


def _uid_notes(frames: list[Frame]) -> list[str]:
    """What is missing or repeated among the identifiers that usually tell images apart."""
    notes = []
    if not frames[0].series_uid:
        number = frames[0].series_number
        notes.append(
            "no SeriesInstanceUID (empty or missing): images grouped by StudyInstanceUID, "
            f"SeriesNumber ({'absent' if number is None else number}), image type, size and orientation"
        )
    empty = [f for f in frames if not f.sop_instance_uid]
    if empty:
        notes.append(
            f"{len(empty)} of {len(frames)} images have no SOPInstanceUID (empty or missing), "
            f"e.g. {empty[0].path}: images told apart by position and pixel content"
        )
    counts = Counter((f.sop_instance_uid, f.frame_index) for f in frames if f.sop_instance_uid)
    repeated = sum(n for n in counts.values() if n > 1)
    if repeated:
        notes.append(
            f"{repeated} images share {sum(1 for n in counts.values() if n > 1)} SOPInstanceUID(s): "
            "images told apart by position and pixel content"
        )
    return notes


def _drop_frames_without_geometry(frames: list[Frame]) -> tuple[list[Frame], list[str]]:
    """Frames that lack ImagePositionPatient, ImageOrientationPatient or PixelSpacing, left out
    when fewer than the frames that have them (these must then form a volume on their own).

    A geometry attribute present but not numbers is damage, not absence: such frames stay, and
    make the group's reason.
    """
    without = [f for f in frames if _lacks_geometry(f)]
    if not without or len(without) >= len(frames) - len(without) or len(frames) - len(without) < 2:
        return frames, []
    if any(f.geometry_error for f in frames):
        return frames, []
    kept = [f for f in frames if not _lacks_geometry(f)]
    return kept, [
        f"left out {len(without)} image(s) without patient geometry (ImagePositionPatient, "
        f"ImageOrientationPatient or PixelSpacing missing), e.g. {without[0].path}"
    ]


def _lacks_geometry(frame: Frame) -> bool:
    return frame.position is None or frame.orientation is None or frame.pixel_spacing is None


# Identifiers that must agree for two images at one position with the same pixels to be one image
_SAME_IMAGE_KEYS = (
    "frame_index",
    "series_number",
    "acquisition_number",
    "temporal_index",
    "echo_number",
    "slope",
    "intercept",
)


def _drop_exact_duplicates(frames: list[Frame]) -> tuple[list[Frame], list[str]]:
    """Drop copies of one image: same position, orientation, pixels and identifiers.

    SOPInstanceUIDs alone never merge images (anonymisers empty or repeat them): two frames are
    one image when their positions and pixel values are identical, their SOPInstanceUIDs equal or
    at least one of them empty, and their series, acquisition, temporal and echo numbers and
    rescale agree.
    Pixels are compared only between frames that share a position, and only where the sizes their
    headers claim fit the file and the memory budget (:func:`~spinevtk.io.pixels.frame_digest`).
    """
    by_place: dict[tuple, list[Frame]] = defaultdict(list)
    for frame in frames:
        if frame.position is not None and frame.orientation is not None:
            by_place[(frame.position, frame.orientation)].append(frame)
    dropped: set[int] = set()
    budget_bytes = default_memory_budget()
    decoded: dict = {}  # one decode per multi-frame file, and one try per damaged file
    unreadable: set[str] = set()
    for members in by_place.values():
        if len(members) < 2:
            continue
        digests = [frame_digest(f, budget_bytes, decoded, unreadable) for f in members]
        for a in range(len(members)):
            if id(members[a]) in dropped or digests[a] is None:
                continue
            for b in range(a + 1, len(members)):
                if (
                    id(members[b]) not in dropped
                    and digests[b] == digests[a]
                    and _same_image(members[a], members[b])
                ):
                    dropped.add(id(members[b]))
    kept = [f for f in frames if id(f) not in dropped]
    notes = []
    if dropped:
        example = next(f.path for f in frames if id(f) in dropped)
        notes.append(
            f"dropped {len(dropped)} exact duplicate(s) (same position, pixels and identifiers), e.g. {example}"
        )
    return kept, notes


def _same_image(a: Frame, b: Frame) -> bool:
    if a.sop_instance_uid and b.sop_instance_uid and a.sop_instance_uid != b.sop_instance_uid:
        return False
    return all(getattr(a, key) == getattr(b, key) for key in _SAME_IMAGE_KEYS)


def _not_volume_reason(frame: Frame) -> str | None:
    if frame.sop_class_uid.startswith(SECONDARY_CAPTURE_PREFIX):
        return "secondary capture"
    if "LOCALIZER" in frame.image_type:
        return "localizer (scout)"
    if frame.rows == 0 or frame.columns == 0:
        return "no pixel data"
    if frame.samples_per_pixel != 1:
        return f"colour image ({frame.photometric})"
    return None


def _missing_geometry(frames: list[Frame]) -> str | None:
    damaged = next((f for f in frames if f.geometry_error), None)
    if damaged is not None:
        return f"no patient geometry in {damaged.path} ({damaged.geometry_error})"
    if any(f.position is None or f.orientation is None for f in frames):
        return "no patient geometry (ImagePositionPatient or ImageOrientationPatient missing)"
    if any(f.pixel_spacing is None for f in frames[1:]):
        return "no valid PixelSpacing in some frames"
    if frames[0].pixel_spacing is None or min(frames[0].pixel_spacing) <= 0:
        return "no valid PixelSpacing"
    spacings = np.array([f.pixel_spacing for f in frames], dtype=float)
    if np.max(np.ptp(spacings, axis=0) / spacings.mean(axis=0)) > 1e-4:
        return "PixelSpacing differs between frames"
    return None


def _position_clash(frames: list[Frame]) -> str | None:
    first = frames[0]
    try:
        stack = stack_geometry([f.position for f in frames], first.orientation, first.pixel_spacing)
    except DicomError:
        return None  # reported by _info
    runs = duplicate_groups(stack.distances)
    if not runs:
        return None
    files = [frames[stack.order[i]].path for i in runs[0][:2]]
    return (
        f"{sum(len(r) for r in runs)} frames share {len(runs)} position(s), e.g. {files[0]} and {files[1]} "
        f"at {stack.distances[runs[0][0]]:.4g} mm from the first slice; pass one file list per volume"
    )


def _split_on_clash(frames: list[Frame]):
    for key in _SPLIT_KEYS:
        values = {getattr(f, key) for f in frames}
        if len(values) < 2 or None in values:
            continue
        subsets = [(v, [f for f in frames if getattr(f, key) == v]) for v in sorted(values)]
        if all(_position_clash(subset) is None for _, subset in subsets):
            return key, subsets
    return None
