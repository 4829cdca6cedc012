"""The fast paths give what the plain paths give: the header scanner against pydicom, the
one-pass read against read + rescale, parallel decoding against decoding here."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pydicom
import pytest
from conftest import SHARED_DICOM, hu, stored_range_hu
from pydicom.data import get_testdata_file

import spinevtk as sv
from spinevtk.data import write_dicom_series
from spinevtk.io import headers, pixels
from spinevtk.io.geometry import stack_geometry

VARIANTS = {
    "plain": dict(),
    "rle": dict(compression="rle"),
    "jpeg2000": dict(compression="jpeg2000"),
    "multiframe": dict(multiframe=True),
    "no-preamble": dict(preamble=False),
    "signed-padded": dict(storage="int16", padding_value=-2000),
    "others": dict(localizer=True, secondary_capture=True),
    "anonymised": dict(sop_uids="empty", series_uid=""),
    "no-rescale": dict(rescale=False),
    "no-geometry": dict(no_geometry=[1]),
    "rounded-tilted": dict(round_positions_mm=0.1, tilt_degrees=12.0),
}
# every one of these is a common file: the scanner must read it, not hand it to pydicom
SCANNED = {
    "plain",
    "rle",
    "jpeg2000",
    "signed-padded",
    "anonymised",
    "no-rescale",
    "no-geometry",
    "rounded-tilted",
}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    image, _ = sv.data.spine_phantom(shape=(4, 32, 32), seed=3, spacing=(1.5, 1.5, 3.0))
    root = tmp_path_factory.mktemp("variants")
    files = {name: write_dicom_series(image, root / name, **kwargs) for name, kwargs in VARIANTS.items()}
    implicit = []
    for name in ("plain", "signed-padded"):  # implicit VR little endian copies (padding: "US or SS")
        for path in files[name]:
            ds = pydicom.dcmread(path)
            ds.file_meta.TransferSyntaxUID = pydicom.uid.ImplicitVRLittleEndian
            ds.save_as(root / f"implicit_{name}_{path.name}", enforce_file_format=True)
            implicit.append(root / f"implicit_{name}_{path.name}")
    files["implicit"] = implicit
    return root, files


def _every_file(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file())


def test_the_scanner_reads_common_files_as_pydicom_does(written):
    root, files = written
    for name in SCANNED | {"implicit"}:
        for path in files[name]:
            fast = headers._read_frames_fast(str(path))
            assert fast is not None, (name, path)
            assert fast == headers._read_frames_pydicom(str(path)), (name, path)


def test_the_scanner_agrees_with_pydicom_or_hands_the_file_over(written):
    """Every file here, pydicom's corpus and the real exams: the same Frames, or None."""
    root, _ = written
    files = _every_file(root) + _every_file(Path(get_testdata_file("CT_small.dcm")).parent)
    if SHARED_DICOM.exists():
        files += _every_file(SHARED_DICOM)
    scanned = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for path in files:
            fast = headers._read_frames_fast(str(path))
            if fast is not None:
                scanned += 1
                assert fast == headers._read_frames_pydicom(str(path)), path
    assert scanned >= len(files) // 2


def test_the_scanner_hands_unusual_files_to_pydicom(written):
    _, files = written
    for name in ("multiframe", "no-preamble"):  # functional groups; no "DICM"
        assert all(headers._read_frames_fast(str(p)) is None for p in files[name])
    assert headers._read_frames_fast(get_testdata_file("MR_small_bigendian.dcm")) is None


def test_one_pass_read_equals_read_then_rescale(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    for k, path in enumerate(files):  # intercepts per slice, garbage in the unused high bits
        ds = pydicom.dcmread(path)
        ds.RescaleIntercept = -1024 + 3 * k
        ds.PixelData = (np.frombuffer(ds.PixelData, np.uint16) | np.uint16(0x5000)).tobytes()
        ds.save_as(path)
    info = sv.list_series(tmp_path, progress=False)[0]
    stack = stack_geometry(
        [f.position for f in info.frames], info.frames[0].orientation, info.frames[0].pixel_spacing
    )
    frames = [info.frames[i] for i in stack.order]
    values, details, (low, high) = pixels.read_values_in_one_pass(frames)
    reference, reference_details = pixels.to_modality_values(pixels.read_stored_values(frames), frames, "CT")
    assert values.dtype == reference.dtype == np.int16
    np.testing.assert_array_equal(values, reference)
    assert details == reference_details and (low, high) == (reference.min(), reference.max())
    expected = stored_range_hu(image) + 3 * np.arange(len(files))[:, None, None]
    np.testing.assert_array_equal(hu(sv.read_dicom(tmp_path, progress=False)), expected)


@pytest.fixture
def always_in_processes(monkeypatch):
    """Small test slices decode in well under PARALLEL_DECODE_SECONDS: send them to workers anyway."""
    monkeypatch.setattr(pixels, "PARALLEL_DECODE_SECONDS", 0.0)
    calls = []
    original = pixels._decode_in_processes
    monkeypatch.setattr(pixels, "_decode_in_processes", lambda *a: calls.append(len(a[1])) or original(*a))
    return calls


@pytest.mark.parametrize("compression", ["rle", "jpeg2000"])
def test_parallel_decoding_gives_the_same_volume(tmp_path, compression, always_in_processes):
    image, _ = sv.data.spine_phantom(shape=(12, 64, 64), seed=1, spacing=(1.5, 1.5, 3.0))
    write_dicom_series(image, tmp_path, compression=compression)
    here = sv.read_dicom(tmp_path, progress=False, workers=1)
    parallel = sv.read_dicom(tmp_path, progress=False, workers=2)
    np.testing.assert_array_equal(hu(here), hu(parallel))
    np.testing.assert_array_equal(hu(parallel), stored_range_hu(image))
    assert always_in_processes == [10]  # two slices decoded here, to time the codec; 10 by the workers


def test_a_cheap_codec_is_decoded_here(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(pixels, "_decode_in_processes", lambda *a: calls.append(a))
    image, _ = sv.data.spine_phantom(shape=(12, 64, 64), seed=1, spacing=(1.5, 1.5, 3.0))
    write_dicom_series(image, tmp_path, compression="rle")  # 64 x 64 RLE: well under 5 ms a slice
    np.testing.assert_array_equal(
        hu(sv.read_dicom(tmp_path, progress=False, workers=2)), stored_range_hu(image)
    )
    assert calls == []


def test_a_broken_compressed_slice_is_named_from_a_worker(tmp_path, always_in_processes):
    image, _ = sv.data.spine_phantom(shape=(8, 32, 32), seed=1, spacing=(1.5, 1.5, 3.0))
    files = write_dicom_series(image, tmp_path, compression="rle")
    data = files[5].read_bytes()
    files[5].write_bytes(data[:-200])  # the last RLE segment cut short
    with pytest.raises(sv.DicomError, match="IM0006.dcm"):
        sv.read_dicom(tmp_path, progress=False, workers=2)
    assert always_in_processes == [6]


def test_workers_must_be_a_positive_count(tmp_path, small_phantom):
    write_dicom_series(small_phantom[0], tmp_path)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(sv.ParameterError, match="workers"):
            sv.read_dicom(tmp_path, progress=False, workers=bad)


def test_a_damaged_length_never_makes_the_scanner_read_past_the_file(tmp_path, small_phantom, monkeypatch):
    (path,) = write_dicom_series(small_phantom[0], tmp_path, drop_slices=range(1, 12))
    ds = pydicom.dcmread(path)
    ds.add_new(0x00090010, "LO", "SPINEVTK")
    ds.add_new(0x00091001, "OB", b"ab")
    ds.save_as(path)
    data = bytearray(path.read_bytes())
    at = data.find(b"\x09\x00\x01\x10OB\x00\x00")
    data[at + 8 : at + 12] = (0xFFFFFFF0).to_bytes(4, "little")  # 4 GiB claimed in a small file
    path.write_bytes(bytes(data))
    asked = []
    real_open = open

    class Watched:
        def __init__(self, fp):
            self._fp = fp

        def read(self, n=-1):
            asked.append(n)
            return self._fp.read(n)

        def __getattr__(self, name):
            return getattr(self._fp, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self._fp.close()

    monkeypatch.setattr(
        headers, "open", lambda p, mode="r", *a, **k: Watched(real_open(p, mode, *a, **k)), raising=False
    )
    assert headers._read_frames_fast(str(path)) is None  # handed to pydicom
    assert max(asked) <= path.stat().st_size
    monkeypatch.undo()
    result = headers.read_frames(str(path))  # pydicom says what it makes of it; nothing raises
    assert isinstance(result, (list, headers.SkippedFile))
