"""Finding DICOM files and reading the header fields a volume needs.

Only the handful of attributes that grouping, geometry and pixel decoding need are parsed
(``specific_tags``), and parsing stops before the pixel data, whose byte offset is kept so that
uncompressed pixels can later be read straight into the volume without going through pydicom.
"""

from __future__ import annotations

import os
import stat
import struct
from dataclasses import dataclass, field
from pathlib import Path

import pydicom
from pydicom.datadict import dictionary_VR
from pydicom.dataelem import RawDataElement
from pydicom.tag import Tag

from .scan import scan_header

__all__ = ["Frame", "find_files", "read_frames", "SkippedFile"]

DICOMDIR_SOP_CLASS = "1.2.840.10008.1.3.10"
NATIVE_LITTLE_ENDIAN = {"1.2.840.10008.1.2", "1.2.840.10008.1.2.1"}
DEFLATED = "1.2.840.10008.1.2.1.99"
_PIXEL_ELEMENTS = {0x0010: 0, 0x0008: 32, 0x0009: 64}  # (7FE0,xxxx): pixel data, float, double float

# Top-level attributes read from every file. Functional-group sequences are read whole: enhanced
# (multi-frame) images keep their per-frame geometry there.
_KEYWORDS = (
    "SpecificCharacterSet",
    "ImageType",
    "SOPClassUID",
    "SOPInstanceUID",
    "Modality",
    "Manufacturer",
    "SeriesDescription",
    "PatientID",
    "PatientName",
    "StudyInstanceUID",
    "SeriesInstanceUID",
    "SeriesNumber",
    "AcquisitionNumber",
    "InstanceNumber",
    "ImagePositionPatient",
    "ImageOrientationPatient",
    "TemporalPositionIdentifier",
    "EchoNumbers",
    "SliceThickness",
    "SpacingBetweenSlices",
    "GantryDetectorTilt",
    "KVP",
    "BodyPartExamined",
    "SamplesPerPixel",
    "PhotometricInterpretation",
    "NumberOfFrames",
    "Rows",
    "Columns",
    "PixelSpacing",
    "BitsAllocated",
    "BitsStored",
    "HighBit",
    "PixelRepresentation",
    "PixelPaddingValue",
    "PixelPaddingRangeLimit",
    "WindowCenter",
    "WindowWidth",
    "RescaleIntercept",
    "RescaleSlope",
    "RescaleType",
    "SharedFunctionalGroupsSequence",
    "PerFrameFunctionalGroupsSequence",
    "DirectoryRecordSequence",
    "FloatPixelData",
    "DoubleFloatPixelData",
)
_KEYWORD_TAGS = {keyword: int(Tag(keyword)) for keyword in _KEYWORDS}
_WANTED = {tag: keyword for keyword, tag in _KEYWORD_TAGS.items()}
_WANTED_VRS: dict[int, str] = {}
_TAGS = list(_KEYWORD_TAGS.values())
_TEXT_VRS = {
    "AE",
    "AS",
    "CS",
    "DA",
    "DS",
    "DT",
    "IS",
    "LO",
    "LT",
    "PN",
    "SH",
    "ST",
    "TM",
    "UC",
    "UI",
    "UR",
    "UT",
}
_BINARY_VRS = {"US": "H", "SS": "h", "UL": "I", "SL": "i", "FL": "f", "FD": "d"}


@dataclass(frozen=True)
class SkippedFile:
    """A file that was not used, and why."""

    path: str
    reason: str
    is_dicom: bool = True  # False for files that are not DICOM at all (skipped quietly)


@dataclass
class Frame:
    """One 2D image: a single-frame file, or one frame of a multi-frame file.

    Positions and orientations are patient LPS millimetres and direction cosines, as in the header.
    """

    path: str
    frame_index: int
    n_frames_in_file: int
    sop_instance_uid: str
    sop_class_uid: str
    series_uid: str
    study_uid: str
    patient_id: str
    series_number: int | None
    series_description: str
    modality: str
    image_type: tuple[str, ...]
    rows: int
    columns: int
    position: tuple[float, float, float] | None
    orientation: tuple[float, ...] | None
    pixel_spacing: tuple[float, float] | None  # (row spacing, column spacing), mm
    slope: float
    intercept: float
    bits_allocated: int
    bits_stored: int
    pixel_representation: int
    samples_per_pixel: int
    photometric: str
    padding_value: int | None
    padding_limit: int | None
    transfer_syntax: str
    pixel_offset: int | None  # byte offset of this frame's native pixel values, else None
    float_bits: int = 0  # 32 or 64 for Float/Double Float Pixel Data, else 0
    instance_number: int | None = None
    acquisition_number: int | None = None
    temporal_index: int | None = None
    echo_number: int | None = None
    slice_thickness: float | None = None
    spacing_between_slices: float | None = None
    gantry_tilt: float | None = None
    window: tuple[float, float] | None = None  # (centre, width) in HU
    has_rescale: bool = True  # False when neither RescaleSlope nor RescaleIntercept was in the header
    geometry_error: str | None = None  # a geometry attribute present but not numbers (damage, never guessed)
    extra: dict = field(default_factory=dict, repr=False)

    @property
    def frame_bytes(self) -> int:
        return self.rows * self.columns * self.samples_per_pixel * self.bits_allocated // 8


def find_files(path) -> list[str]:
    """Every regular file under ``path``.

    Parameters
    ----------
    path : str, os.PathLike or sequence of them
        A folder (searched recursively, following no symbolic links to folders already visited),
        a single file or a list of files.

    Returns
    -------
    list of str
        File paths, in a stable (sorted) order. The order carries no meaning: slices are sorted
        by position later.
    """
    from ..errors import DicomError

    if isinstance(path, (str, os.PathLike)):
        paths = [path]
    else:
        paths = list(path)
        if not paths:
            raise DicomError("the list of files is empty")
    found: list[str] = []
    for p in paths:
        try:
            mode = os.stat(p).st_mode  # one system call, where is_dir() and is_file() made two
        except (FileNotFoundError, NotADirectoryError, ValueError):
            mode = None
        except OSError as exc:
            raise DicomError(f"cannot be read ({exc.strerror or exc})", Path(p)) from None
        if mode is not None and stat.S_ISDIR(mode):
            found.extend(_walk(Path(p)))
        elif mode is not None and stat.S_ISREG(mode):
            found.append(str(p))
        elif mode is None:
            raise DicomError("no such file or folder", Path(p))
        else:
            raise DicomError("not a regular file or folder", Path(p))
    return found


def _walk(folder: Path) -> list[str]:
    seen: set[tuple[int, int]] = set()
    out: list[str] = []
    for root, dirs, files in os.walk(folder, followlinks=True):
        st = os.stat(root)
        if (st.st_dev, st.st_ino) in seen:  # a symbolic-link loop
            dirs[:] = []
            continue
        seen.add((st.st_dev, st.st_ino))
        dirs.sort()
        out.extend(os.path.join(root, f) for f in sorted(files) if os.path.isfile(os.path.join(root, f)))
    return out


def sniff(path: str) -> tuple[bool, bool]:
    """Whether ``path`` looks like DICOM, and whether it needs ``force`` (no 128-byte preamble).

    A file is DICOM if it has "DICM" at byte 128, or if it starts with a plausible group 0x0002 or
    0x0008 element (files written without preamble, in either byte order).
    """
    with open(path, "rb") as fp:
        head = fp.read(132)
    if len(head) >= 132 and head[128:132] == b"DICM":
        return True, False
    if len(head) < 8:
        return False, False
    group_le, group_be = struct.unpack("<H", head[:2])[0], struct.unpack(">H", head[:2])[0]
    if group_le in (0x0002, 0x0008) or group_be == 0x0008:
        return True, True
    return False, False


def read_frames(path: str) -> list[Frame] | SkippedFile:
    """Parse one file's header into :class:`Frame` records, or say why it was skipped.

    Common files are scanned straight from their bytes (:mod:`spinevtk.io.scan`); pydicom reads
    every other one. Both give the same records.
    """
    frames = _read_frames_fast(path)
    if frames is not None:
        return frames
    return _read_frames_pydicom(path)


def _read_frames_fast(path: str) -> list[Frame] | SkippedFile | None:
    try:
        with open(path, "rb") as fp:
            header = scan_header(fp, _WANTED, _wanted_vrs(), _TEXT_VRS, _BINARY_VRS)
    except OSError:  # said by the pydicom path, which opens the file again
        return None
    if header is None or header.media_sop_class == DICOMDIR_SOP_CLASS:
        return None
    try:
        return _frames_from_values(
            path, header.transfer_syntax, header, None, None, header.pixel_offset, 0, header.size
        )
    except Exception:  # whatever surprised the scan: pydicom's path says it properly
        return None


def _read_frames_pydicom(path: str) -> list[Frame] | SkippedFile:
    try:
        is_dicom, force = sniff(path)
    except OSError as exc:
        return SkippedFile(path, f"unreadable: {exc.strerror or exc}")
    if not is_dicom:
        return SkippedFile(path, "not a DICOM file", is_dicom=False)
    try:
        with open(path, "rb") as fp:
            ds = pydicom.dcmread(fp, stop_before_pixels=True, specific_tags=_TAGS, force=force)
            pixel_offset, float_bits = _pixel_element(fp, ds)
    except Exception as exc:  # pydicom raises many kinds on damaged files
        return SkippedFile(path, f"unreadable DICOM header ({type(exc).__name__}: {exc})")
    try:
        return _classify(path, ds, force, pixel_offset, float_bits)
    except Exception as exc:  # values are converted lazily: damage can surface here too
        return SkippedFile(path, f"invalid header value ({type(exc).__name__}: {exc})")


def _classify(path: str, ds, force: bool, pixel_offset, float_bits) -> list[Frame] | SkippedFile:
    meta = getattr(ds, "file_meta", None)
    if (meta is not None and meta.get("MediaStorageSOPClassUID") == DICOMDIR_SOP_CLASS) or (
        "DirectoryRecordSequence" in ds
    ):
        return SkippedFile(path, "DICOMDIR index file")
    if force and not ("SOPClassUID" in ds or "Rows" in ds or "Modality" in ds):
        return SkippedFile(path, "not a DICOM file", is_dicom=False)
    if float_bits is None:
        if "Rows" in ds or "SOPClassUID" not in ds:
            return SkippedFile(
                path, f"no pixel data: the file ends at byte {os.path.getsize(path)} (truncated?)"
            )
        return SkippedFile(path, f"no image (SOP class {_sop_class_name(ds)})")
    return _frames_from_dataset(path, ds, pixel_offset, float_bits)


def _pixel_element(fp, ds) -> tuple[int | None, int | None]:
    """Where the pixel values start, and what they are.

    After ``stop_before_pixels`` pydicom leaves the file at the start of the pixel element.
    Returns ``(offset, float_bits)``: ``offset`` of native little-endian integer pixel values (else
    None: decoded by pydicom later), ``float_bits`` 0 for integer pixels, 32 or 64 for (7FE0,0008)
    / (7FE0,0009) float pixels, and None when the file has no pixel data at all.
    """
    if _syntax(ds) == DEFLATED:  # pydicom parsed an inflated copy: the file position means nothing
        return None, (0 if "Rows" in ds else None)
    start = fp.tell()
    head = fp.read(12)
    little = bool(ds.original_encoding[1])
    if len(head) < 8:
        return None, None
    group, element = struct.unpack("<HH" if little else ">HH", head[:4])
    if group != 0x7FE0 or element not in _PIXEL_ELEMENTS:
        return None, None
    float_bits = _PIXEL_ELEMENTS[element]
    implicit = bool(ds.original_encoding[0])
    if float_bits or _syntax(ds) not in NATIVE_LITTLE_ENDIAN or not little:
        return None, float_bits
    if implicit:
        length, header = struct.unpack("<I", head[4:8])[0], 8
    else:
        if len(head) < 12 or head[4:6] not in (b"OW", b"OB"):
            return None, 0
        length, header = struct.unpack("<I", head[8:12])[0], 12
    if length == 0xFFFFFFFF:  # encapsulated: compressed
        return None, 0
    return start + header, 0


def _sop_class_name(ds) -> str:
    uid = ds.get("SOPClassUID")
    return getattr(uid, "name", None) or str(uid or "unknown")


def _encoding(ds) -> tuple[bool, bool]:
    """(implicit VR, little endian) as the dataset was actually read."""
    implicit, little = ds.original_encoding
    return bool(implicit), bool(little)


def _syntax(ds) -> str:
    """The transfer syntax UID, inferred from the encoding when the file has no meta header."""
    meta = getattr(ds, "file_meta", None)
    syntax = str(meta.get("TransferSyntaxUID", "")) if meta is not None else ""
    if syntax:
        return syntax
    implicit, little = _encoding(ds)
    if not little:
        return "1.2.840.10008.1.2.2"
    return "1.2.840.10008.1.2" if implicit else "1.2.840.10008.1.2.1"


def _frames_from_dataset(
    path: str, ds, pixel_offset: int | None, float_bits: int
) -> list[Frame] | SkippedFile:
    return _frames_from_values(
        path,
        _syntax(ds),
        _HeaderValues(ds),
        ds.get("SharedFunctionalGroupsSequence"),
        ds.get("PerFrameFunctionalGroupsSequence"),
        pixel_offset,
        float_bits,
        os.path.getsize(path),
    )


def _frames_from_values(
    path: str,
    syntax: str,
    h,
    shared_sequence,
    per_frame,
    pixel_offset: int | None,
    float_bits: int,
    size: int,
) -> list[Frame] | SkippedFile:
    """Frame records from header values ``h`` (``.get(keyword)``, ``.text(keyword)``) and the
    functional-group sequences (None for classic files)."""
    n_frames = _int(h.get("NumberOfFrames")) or 1
    if not 1 <= n_frames <= size:  # every frame takes at least one byte
        return SkippedFile(path, f"NumberOfFrames {n_frames} is impossible in a file of {size} bytes")
    common = dict(
        path=path,
        n_frames_in_file=n_frames,
        sop_instance_uid=h.text("SOPInstanceUID"),
        sop_class_uid=h.text("SOPClassUID"),
        series_uid=h.text("SeriesInstanceUID"),
        study_uid=h.text("StudyInstanceUID"),
        patient_id=h.text("PatientID"),
        series_number=_int(h.get("SeriesNumber")),
        series_description=h.text("SeriesDescription"),
        modality=h.text("Modality"),
        image_type=tuple(str(v).upper() for v in _multi(h.get("ImageType"))),
        rows=_int(h.get("Rows")) or 0,
        columns=_int(h.get("Columns")) or 0,
        bits_allocated=_int(h.get("BitsAllocated")) or 0,
        bits_stored=_int(h.get("BitsStored")) or _int(h.get("BitsAllocated")) or 0,
        pixel_representation=_int(h.get("PixelRepresentation")) or 0,
        samples_per_pixel=_int(h.get("SamplesPerPixel")) or 1,
        photometric=h.text("PhotometricInterpretation"),
        padding_value=_int(h.get("PixelPaddingValue")),
        padding_limit=_int(h.get("PixelPaddingRangeLimit")),
        transfer_syntax=syntax,
        float_bits=float_bits,
        instance_number=_int(h.get("InstanceNumber")),
        acquisition_number=_int(h.get("AcquisitionNumber")),
        temporal_index=_int(h.get("TemporalPositionIdentifier")),
        echo_number=_int(_first(h.get("EchoNumbers"))),
        gantry_tilt=_float(h.get("GantryDetectorTilt")),
        extra={
            "Manufacturer": h.text("Manufacturer"),
            "KVP": _float(h.get("KVP")),
            "BodyPartExamined": h.text("BodyPartExamined"),
            "RescaleType": h.text("RescaleType"),
            "PatientName": h.text("PatientName"),
        },
    )
    shared = _seq_item(shared_sequence, 0)
    frames = []
    frame_bytes = (
        common["rows"] * common["columns"] * common["samples_per_pixel"] * common["bits_allocated"] // 8
    )
    for index in range(n_frames):
        groups = (_seq_item(per_frame, index), shared) if shared is not None or per_frame is not None else ()
        position = _group_attr(groups, "PlanePositionSequence", "ImagePositionPatient")
        orientation = _group_attr(groups, "PlaneOrientationSequence", "ImageOrientationPatient")
        spacing = _group_attr(groups, "PixelMeasuresSequence", "PixelSpacing")
        thickness = _float(_group_attr(groups, "PixelMeasuresSequence", "SliceThickness"))
        between = _float(_group_attr(groups, "PixelMeasuresSequence", "SpacingBetweenSlices"))
        slope = _float(_group_attr(groups, "PixelValueTransformationSequence", "RescaleSlope"))
        intercept = _float(_group_attr(groups, "PixelValueTransformationSequence", "RescaleIntercept"))
        centre = _float(_first(_group_attr(groups, "FrameVOILUTSequence", "WindowCenter")))
        width = _float(_first(_group_attr(groups, "FrameVOILUTSequence", "WindowWidth")))
        temporal = _int(_group_attr(groups, "FrameContentSequence", "TemporalPositionIndex"))
        top = n_frames == 1 or per_frame is None
        raw = {
            "ImagePositionPatient": _or_top(position, h, "ImagePositionPatient", top),
            "ImageOrientationPatient": _or_top(orientation, h, "ImageOrientationPatient", top),
            "PixelSpacing": _or_top(spacing, h, "PixelSpacing", True),
        }
        position, orientation, spacing = (_vector(v) for v in raw.values())
        top_slope, top_intercept = _float(h.get("RescaleSlope")), _float(h.get("RescaleIntercept"))
        has_rescale = any(v is not None for v in (slope, intercept, top_slope, top_intercept))
        frames.append(
            Frame(
                frame_index=index,
                position=tuple(position) if position and len(position) == 3 else None,
                orientation=tuple(orientation) if orientation and len(orientation) == 6 else None,
                pixel_spacing=tuple(spacing) if spacing and len(spacing) == 2 else None,
                geometry_error=None
                if (
                    position
                    and len(position) == 3
                    and orientation
                    and len(orientation) == 6
                    and spacing
                    and len(spacing) == 2
                )
                else _geometry_error(raw),
                has_rescale=has_rescale,
                slope=slope if slope is not None else (top_slope or 1.0),
                intercept=intercept if intercept is not None else (top_intercept or 0.0),
                pixel_offset=None if pixel_offset is None else pixel_offset + index * frame_bytes,
                slice_thickness=thickness if thickness is not None else _float(h.get("SliceThickness")),
                spacing_between_slices=between
                if between is not None
                else _float(h.get("SpacingBetweenSlices")),
                window=_window(centre, width, h),
                **{
                    **common,
                    "temporal_index": temporal if temporal is not None else common["temporal_index"],
                },
            )
        )
    return frames


def _or_top(value, h, keyword, use_top: bool):
    """A valid functional-group value, else the top-level attribute (when ``use_top``) if it is
    there, else the group's value as it is (absent, or present but not numbers)."""
    if _vector(value):
        return value
    fallback = h.get(keyword) if use_top else None
    return fallback if _multi(fallback) else value


_GEOMETRY_SIZES = {"ImagePositionPatient": 3, "ImageOrientationPatient": 6, "PixelSpacing": 2}


def _geometry_error(raw: dict) -> str | None:
    """Which geometry attribute is present but not the right count of numbers (None: each is
    either absent or valid)."""
    for keyword, value in raw.items():
        if not _multi(value):
            continue
        numbers = _vector(value)
        if numbers is None or len(numbers) != _GEOMETRY_SIZES[keyword]:
            return f"{keyword} {value!r} is not {_GEOMETRY_SIZES[keyword]} numbers"
    return None


def _window(centre, width, h):
    if centre is None or width is None:
        centre, width = _float(_first(h.get("WindowCenter"))), _float(_first(h.get("WindowWidth")))
    return None if centre is None or width is None else (centre, width)


class _HeaderValues:
    """Top-level attribute values, decoded from the raw bytes.

    pydicom's general value conversion costs more than reading the file; the few attributes
    needed here are plain ASCII strings or binary numbers, decoded directly. Values that are
    not plain ASCII (names in other character sets) and sequences go through pydicom.
    """

    def __init__(self, ds):
        self._ds = ds
        self._little = bool(ds.original_encoding[1])

    def get(self, keyword: str):
        tag = _KEYWORD_TAGS[keyword]
        try:
            elem = self._ds.get_item(tag)
        except KeyError:
            return None
        if elem is None:
            return None
        if not isinstance(elem, RawDataElement):
            return elem.value
        raw = elem.value
        if raw is None or raw == b"":
            return None
        vr = elem.VR or _dictionary_vr(tag)
        if vr in _BINARY_VRS and len(raw) % struct.calcsize(_BINARY_VRS[vr]) == 0:
            code = _BINARY_VRS[vr]
            values = struct.unpack(
                ("<" if self._little else ">") + code * (len(raw) // struct.calcsize(code)), raw
            )
            return values[0] if len(values) == 1 else list(values)
        if vr in _TEXT_VRS and raw.isascii():
            parts = [p.strip(" \x00") for p in raw.decode("ascii").split("\\")]
            return parts[0] if len(parts) == 1 else parts
        return self._ds[tag].value

    def text(self, keyword: str) -> str:
        value = self.get(keyword)
        if value is None:
            return ""
        return "\\".join(str(v) for v in value) if isinstance(value, (list, tuple)) else str(value)


def _wanted_vrs() -> dict[int, str]:
    """The dictionary VR of every wanted tag (what an implicit VR file's values are)."""
    if not _WANTED_VRS:
        _WANTED_VRS.update({tag: _dictionary_vr(tag) for tag in _WANTED})
    return _WANTED_VRS


def _dictionary_vr(tag: int) -> str:
    try:
        return dictionary_VR(tag).split(" ")[0]
    except KeyError:
        return "UN"


def _group_attr(groups, sequence: str, attribute: str):
    for group in groups:
        item = _seq_item(group.get(sequence) if group is not None else None, 0)
        if item is not None and attribute in item:
            return item.get(attribute)
    return None


def _seq_item(seq, index: int):
    try:
        return seq[index] if seq is not None and len(seq) > index else None
    except (TypeError, IndexError):
        return None


def _multi(value):
    if value is None:
        return ()
    if isinstance(value, (str, bytes)):
        return (value,)
    try:
        return tuple(value)
    except TypeError:
        return (value,)


def _first(value):
    values = _multi(value)
    return values[0] if values else None


def _float(value) -> float | None:
    if value.__class__ is not str and not isinstance(value, (int, float)):  # a str is its own first value
        value = _first(value)
    if value is None or value == "":
        return None
    try:
        result = float(value)
    except (TypeError, ValueError):
        return None
    return result if result == result and abs(result) != float("inf") else None


def _int(value) -> int | None:
    number = _float(value)
    return None if number is None else int(number)


def _vector(value) -> list[float] | None:
    values = _multi(value)
    if not values:
        return None
    numbers = [_float(v) for v in values]
    return None if any(n is None for n in numbers) else numbers
