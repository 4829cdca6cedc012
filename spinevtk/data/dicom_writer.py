"""Writing an HU volume as a CT DICOM series, including the hard cases real scanners produce.

The writer is the test bench of the reader: every variant (tilt, irregular spacing, missing
slices, localizers and secondary captures in the folder, compression, multi-frame, padding,
files without preamble) is written from a volume whose true geometry and values are known.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.sequence import Sequence
from pydicom.uid import (
    PYDICOM_IMPLEMENTATION_UID,
    CTImageStorage,
    EnhancedCTImageStorage,
    ExplicitVRLittleEndian,
    JPEG2000Lossless,
    RLELossless,
    SecondaryCaptureImageStorage,
    generate_uid,
)
from scipy import ndimage

from .._files import atomic_path
from ..errors import ParameterError

__all__ = ["write_dicom_series", "slice_world_positions"]

_COMPRESSION = {None: ExplicitVRLittleEndian, "rle": RLELossless, "jpeg2000": JPEG2000Lossless}
_STORAGE = ("uint12", "int16")
_SOP_UIDS = ("unique", "empty", "missing", "repeated")


def write_dicom_series(
    image,
    folder,
    *,
    seed: int = 0,
    tilt_degrees: float = 0.0,
    slice_positions_mm=None,
    drop_slices=(),
    shuffle_names: bool = False,
    localizer: bool = False,
    secondary_capture: bool = False,
    compression: str | None = None,
    multiframe: bool = False,
    storage: str = "uint12",
    rescale_slope: float = 1.0,
    rescale_intercept: float = -1024.0,
    padding_value: int | None = None,
    preamble: bool = True,
    series_number: int = 2,
    series_description: str = "spinevtk phantom",
    series_uid: str | None = None,
    sop_uids: str = "unique",
    rescale: bool = True,
    round_positions_mm: float | None = None,
    no_geometry=(),
) -> list[Path]:
    """Write ``image`` (HU) as a CT series into ``folder``; return the image files written.

    Parameters
    ----------
    image : pyvista.ImageData
        HU volume; its active scalars, geometry and direction matrix define the truth.
    folder : str or os.PathLike
        Created if needed. Files are named ``IM0001.dcm``... (random names with ``shuffle_names``).
    seed : int
        Makes UIDs and shuffled names reproducible.
    tilt_degrees : float
        Gantry tilt about the row (i) axis: slices are planes tilted by this angle, centred on
        the centres of the source slices, so their positions step along the source k axis while
        their normal is tilted. Pixel values are sampled from ``image`` (trilinear).
    slice_positions_mm : sequence of float, optional
        Distances along the source k axis (from the first source slice) of the slices to write,
        for irregular spacing. Values are interpolated linearly between source slices.
    drop_slices : sequence of int
        Indices of slices not to write (missing slices).
    shuffle_names : bool
        Random file names and shuffled InstanceNumbers, so that neither gives the order.
    localizer : bool
        Add a LOCALIZER image with the same SeriesInstanceUID (scanners keep scouts apart; this
        is the harder case).
    secondary_capture : bool
        Add a secondary-capture image (8-bit, other size) in another series.
    compression : {None, "rle", "jpeg2000"}
        Lossless compression of the pixel data.
    multiframe : bool
        One Enhanced CT file with shared and per-frame functional groups instead of one file
        per slice.
    storage : {"uint12", "int16"}
        Unsigned 12 bits stored in 16 (most scanners) or signed 16 bits.
    rescale_slope, rescale_intercept : float
        HU = stored * slope + intercept.
    padding_value : int, optional
        Write this stored value outside the scan circle (the inscribed circle of the slice) and
        declare it as PixelPaddingValue.
    preamble : bool
        False writes files without the 128-byte preamble and "DICM" marker.
    series_number, series_description : int, str
        Series identification.
    series_uid : str or None
        SeriesInstanceUID: None generates one; ``""`` writes it empty (what some anonymisers
        do); ``"missing"`` leaves the attribute out; any other text is written as it is.
    sop_uids : {"unique", "empty", "missing", "repeated"}
        SOPInstanceUID of the slices: a new UID each, empty, left out, or one UID for every slice
        (anonymisers that replace every UID by the same value).
    rescale : bool
        False leaves out RescaleSlope, RescaleIntercept and RescaleType: the stored values
        (``HU - rescale_intercept``) are then all a reader gets.
    round_positions_mm : float, optional
        Round every coordinate of ImagePositionPatient to a multiple of this (exporters that
        write positions with one decimal).
    no_geometry : sequence of int
        Indices (after ``drop_slices``) of slices written without ImagePositionPatient and
        ImageOrientationPatient.

    Returns
    -------
    list of pathlib.Path
        The CT image files, in slice order.
    """
    if compression not in _COMPRESSION:
        raise ParameterError(f"compression must be one of {list(_COMPRESSION)}, got {compression!r}")
    if storage not in _STORAGE:
        raise ParameterError(f"storage must be one of {_STORAGE}, got {storage!r}")
    if sop_uids not in _SOP_UIDS:
        raise ParameterError(f"sop_uids must be one of {_SOP_UIDS}, got {sop_uids!r}")
    if multiframe and (sop_uids != "unique" or not rescale or len(no_geometry)):
        raise ParameterError(
            "sop_uids, rescale=False and no_geometry apply to single-frame files, not multiframe"
        )
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    uids = _Uids(seed)
    positions, row, column = slice_world_positions(image, tilt_degrees, slice_positions_mm)
    keep = [k for k in range(len(positions)) if k not in set(drop_slices)]
    slices = [
        _sample_slice(image, positions[k], row, column, tilt_degrees, slice_positions_mm, k) for k in keep
    ]
    stored = [_encode(s, storage, rescale_slope, rescale_intercept, padding_value) for s in slices]
    base = _base_dataset(
        image,
        uids,
        series_number,
        series_description,
        storage,
        rescale_slope,
        rescale_intercept,
        padding_value,
        row,
        column,
        tilt_degrees,
    )
    if series_uid == "missing":
        del base.SeriesInstanceUID
    elif series_uid is not None:
        base.SeriesInstanceUID = series_uid
    if not rescale:
        for keyword in ("RescaleIntercept", "RescaleSlope", "RescaleType"):
            delattr(base, keyword)
    if round_positions_mm:
        positions = np.round(positions / round_positions_mm) * round_positions_mm
    repeated_uid = uids.next()
    without_geometry = set(no_geometry)
    names = _names(len(keep), shuffle_names, rng)
    numbers = rng.permutation(len(keep)) + 1 if shuffle_names else np.arange(len(keep)) + 1
    syntax = _COMPRESSION[compression]
    if multiframe:
        ds = _enhanced(base, uids, [positions[k] for k in keep], stored)
        written = [_save(ds, folder / "MF0001.dcm", syntax, preamble)]
    else:
        written = []
        for n, (k, pixels) in enumerate(zip(keep, stored)):
            ds = _copy(base)
            ds.SOPInstanceUID = {"unique": uids.next, "repeated": lambda: repeated_uid}.get(sop_uids, str)()
            if sop_uids == "missing":
                del ds.SOPInstanceUID
            ds.InstanceNumber = int(numbers[n])
            if n in without_geometry:
                del ds.ImageOrientationPatient
            else:
                ds.ImagePositionPatient = [float(v) for v in positions[k]]
                ds.SliceLocation = float(positions[k][2])
            ds.PixelData = pixels.tobytes()
            written.append(_save(ds, folder / names[n], syntax, preamble))
    if localizer:
        _save(_localizer(base, uids, image), folder / "LOCALIZER.dcm", ExplicitVRLittleEndian, preamble)
    if secondary_capture:
        _save(_secondary_capture(base, uids), folder / "CAPTURE.dcm", ExplicitVRLittleEndian, preamble)
    return written


def slice_world_positions(image, tilt_degrees: float = 0.0, slice_positions_mm=None):
    """ImagePositionPatient of every written slice, and the row and column direction cosines.

    Returns
    -------
    positions : ndarray, shape (n, 3)
        LPS mm of pixel (0, 0) of every slice.
    row, column : ndarray, shape (3,)
    """
    direction = np.asarray(image.direction_matrix, dtype=float)
    spacing = np.asarray(image.spacing, dtype=float)
    nx, ny, nz = image.dimensions
    i_axis, j_axis, k_axis = direction[:, 0], direction[:, 1], direction[:, 2]
    alpha = np.radians(tilt_degrees)
    row = i_axis
    column = np.cos(alpha) * j_axis + np.sin(alpha) * k_axis  # the sign Philips writes
    distances = (
        np.arange(nz) * spacing[2] if slice_positions_mm is None else np.asarray(slice_positions_mm, float)
    )
    origin = np.asarray(image.origin, dtype=float)
    half_j = (ny - 1) / 2 * spacing[1]
    centres = origin[None, :] + half_j * j_axis + distances[:, None] * k_axis
    positions = centres - half_j * column
    return positions, row, column


def _sample_slice(image, position, row, column, tilt_degrees, slice_positions_mm, k) -> np.ndarray:
    nx, ny, nz = image.dimensions
    volume = np.asarray(image.active_scalars).reshape(nz, ny, nx)
    if tilt_degrees == 0 and slice_positions_mm is None:
        return volume[k].astype(np.float64)
    spacing = np.asarray(image.spacing, dtype=float)
    jj, ii = np.mgrid[0:ny, 0:nx]
    world = position[None, None, :] + ii[..., None] * spacing[0] * row + jj[..., None] * spacing[1] * column
    index = (world - np.asarray(image.origin)) @ np.asarray(image.direction_matrix) / spacing
    coordinates = np.stack([index[..., 2], index[..., 1], index[..., 0]])
    return ndimage.map_coordinates(
        volume.astype(np.float32), coordinates, order=1, mode="constant", cval=-1024.0
    )


def _encode(hu: np.ndarray, storage, slope, intercept, padding_value) -> np.ndarray:
    stored = np.rint((hu - intercept) / slope)
    if storage == "uint12":
        stored = np.clip(stored, 0, 4095).astype(np.uint16)
    else:
        stored = np.clip(stored, -32768, 32767).astype(np.int16)
    if padding_value is not None:
        ny, nx = hu.shape
        jj, ii = np.ogrid[0:ny, 0:nx]
        outside = ((ii - (nx - 1) / 2) / (nx / 2)) ** 2 + ((jj - (ny - 1) / 2) / (ny / 2)) ** 2 > 1
        stored[outside] = padding_value
    return stored


class _Uids:
    def __init__(self, seed):
        self._seed, self._count = seed, 0
        self.study, self.series, self.frame_of_reference = self.next(), self.next(), self.next()

    def next(self) -> str:
        self._count += 1
        return generate_uid(entropy_srcs=["spinevtk", str(self._seed), str(self._count)])


def _base_dataset(
    image, uids, series_number, description, storage, slope, intercept, padding, row, column, tilt
):
    spacing = image.spacing
    ny, nx = image.dimensions[1], image.dimensions[0]
    ds = Dataset()
    ds.SpecificCharacterSet = "ISO_IR 100"
    ds.ImageType = ["ORIGINAL", "PRIMARY", "AXIAL"]
    ds.SOPClassUID = CTImageStorage
    ds.StudyDate, ds.StudyTime = "20260101", "120000"
    ds.Modality = "CT"
    ds.Manufacturer = "spinevtk"
    ds.PatientName, ds.PatientID = "Phantom^Spine", "SPINEVTK-PHANTOM"
    ds.BodyPartExamined = "LSPINE"
    ds.KVP = 120
    ds.SliceThickness = float(spacing[2])
    ds.GantryDetectorTilt = float(tilt)
    ds.StudyInstanceUID, ds.SeriesInstanceUID = uids.study, uids.series
    ds.FrameOfReferenceUID = uids.frame_of_reference
    ds.StudyID, ds.SeriesNumber, ds.AcquisitionNumber = "1", series_number, 1
    ds.SeriesDescription = description
    ds.ImageOrientationPatient = [float(v) for v in (*row, *column)]
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.Rows, ds.Columns = ny, nx
    ds.PixelSpacing = [float(spacing[1]), float(spacing[0])]  # row spacing first
    ds.BitsAllocated = 16
    ds.BitsStored, ds.HighBit = (12, 11) if storage == "uint12" else (16, 15)
    ds.PixelRepresentation = 0 if storage == "uint12" else 1
    if padding is not None:
        ds.PixelPaddingValue = int(padding)
        ds["PixelPaddingValue"].VR = "US" if storage == "uint12" else "SS"
    ds.WindowCenter, ds.WindowWidth = 400, 1800
    ds.RescaleIntercept, ds.RescaleSlope, ds.RescaleType = intercept, slope, "HU"
    return ds


def _copy(ds: Dataset) -> Dataset:
    """An independent copy: Dataset.update would share the data elements, and pydicom changes an
    existing element in place, so an attribute set on the copy would change ``ds`` too."""
    return copy.deepcopy(ds)


def _enhanced(base, uids, positions, stored) -> Dataset:
    ds = _copy(base)
    ds.SOPClassUID = EnhancedCTImageStorage
    ds.SOPInstanceUID = uids.next()
    ds.InstanceNumber = 1
    ds.NumberOfFrames = len(stored)
    for keyword in (
        "ImageOrientationPatient",
        "PixelSpacing",
        "SliceThickness",
        "RescaleIntercept",
        "RescaleSlope",
        "RescaleType",
        "WindowCenter",
        "WindowWidth",
    ):
        delattr(ds, keyword)
    shared = Dataset()
    shared.PlaneOrientationSequence = Sequence([_item(ImageOrientationPatient=base.ImageOrientationPatient)])
    shared.PixelMeasuresSequence = Sequence(
        [_item(PixelSpacing=base.PixelSpacing, SliceThickness=base.SliceThickness)]
    )
    shared.PixelValueTransformationSequence = Sequence(
        [_item(RescaleIntercept=base.RescaleIntercept, RescaleSlope=base.RescaleSlope, RescaleType="HU")]
    )
    shared.FrameVOILUTSequence = Sequence(
        [_item(WindowCenter=base.WindowCenter, WindowWidth=base.WindowWidth)]
    )
    ds.SharedFunctionalGroupsSequence = Sequence([shared])
    frames = []
    for n, position in enumerate(positions):
        frame = Dataset()
        frame.PlanePositionSequence = Sequence([_item(ImagePositionPatient=[float(v) for v in position])])
        frame.FrameContentSequence = Sequence([_item(InStackPositionNumber=n + 1)])
        frames.append(frame)
    ds.PerFrameFunctionalGroupsSequence = Sequence(frames)
    ds.PixelData = np.stack(stored).tobytes()
    return ds


def _item(**values) -> Dataset:
    item = Dataset()
    for keyword, value in values.items():
        setattr(item, keyword, value)
    return item


def _localizer(base, uids, image) -> Dataset:
    ds = _copy(base)
    ds.SOPInstanceUID = uids.next()
    ds.ImageType = ["ORIGINAL", "PRIMARY", "LOCALIZER"]
    ds.InstanceNumber = 1000
    nz = image.dimensions[2]
    ds.Rows, ds.Columns = max(nz, 16), base.Columns
    ds.ImageOrientationPatient = [1.0, 0.0, 0.0, 0.0, 0.0, -1.0]
    ds.ImagePositionPatient = [float(v) for v in image.origin]
    ds.PixelData = np.zeros((ds.Rows, ds.Columns), dtype=np.uint16).tobytes()
    return ds


def _secondary_capture(base, uids) -> Dataset:
    ds = Dataset()
    for keyword in (
        "SpecificCharacterSet",
        "PatientName",
        "PatientID",
        "StudyInstanceUID",
        "Modality",
        "StudyDate",
    ):
        setattr(ds, keyword, base.get(keyword))
    ds.SOPClassUID = SecondaryCaptureImageStorage
    ds.SOPInstanceUID = uids.next()
    ds.SeriesInstanceUID = uids.next()
    ds.SeriesNumber, ds.InstanceNumber = 9001, 1
    ds.ImageType = ["DERIVED", "SECONDARY"]
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.Rows, ds.Columns = 64, 96
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 8, 8, 7, 0
    ds.PixelData = (np.arange(64 * 96) % 256).astype(np.uint8).tobytes()
    return ds


def _names(count: int, shuffle: bool, rng) -> list[str]:
    if not shuffle:
        return [f"IM{n + 1:04d}.dcm" for n in range(count)]
    letters = np.array(list("abcdefghijklmnopqrstuvwxyz0123456789"))
    return ["".join(rng.choice(letters, 12)) for _ in range(count)]


def _save(ds: Dataset, path: Path, syntax, preamble: bool) -> Path:
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = ds.SOPClassUID
    meta.MediaStorageSOPInstanceUID = ds.get("SOPInstanceUID", "")
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    meta.ImplementationClassUID = PYDICOM_IMPLEMENTATION_UID
    ds.file_meta = meta
    if syntax != ExplicitVRLittleEndian:
        ds.compress(
            syntax,
            encoding_plugin="pylibjpeg" if syntax == JPEG2000Lossless else None,
            generate_instance_uid=False,
        )
    with atomic_path(path) as tmp:
        # pydicom refuses an empty (0002,0003) in a checked file meta; anonymised files have one
        checked = bool(meta.MediaStorageSOPInstanceUID)
        if not checked:
            ds.preamble = b"\0" * 128
        ds.save_as(tmp, enforce_file_format=checked)
        if not preamble:  # the file then starts with the group 0002 meta elements
            data = Path(tmp).read_bytes()
            Path(tmp).write_bytes(data[132:])
    return path
