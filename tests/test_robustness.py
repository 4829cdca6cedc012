"""Bad and hostile input: every case loads or raises a spinevtk error naming the file; nothing hangs.

The number of bad inputs tried per category is printed at the end of the test run.
"""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

import numpy as np
import pydicom
import pytest
from conftest import SHARED_DICOM, hu, stored_range_hu
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydicom.data import get_testdata_file
from pydicom.dataset import Dataset
from pydicom.uid import ExplicitVRLittleEndian

import spinevtk as sv
from spinevtk._files import atomic_path
from spinevtk.cli import main
from spinevtk.data import write_dicom_series

CORPUS_FOLDER = Path(get_testdata_file("CT_small.dcm")).parent


def _outcome(path, **kwargs) -> str:
    """'loaded' or 'refused'; anything but a SpinevtkError naming ``path`` fails the test."""
    started = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sv.read_dicom(path, progress=False, **kwargs)
        outcome = "loaded"
    except sv.SpinevtkError as exc:
        assert str(path) in str(exc) or os.path.basename(str(path)) in str(exc), exc
        outcome = "refused"
    assert time.perf_counter() - started < 10, f"{path} took too long"
    return outcome


def test_every_file_of_pydicoms_corpus(robustness):
    files = sorted(p for p in CORPUS_FOLDER.rglob("*") if p.is_file())
    outcomes = {p.name: _outcome(p) for p in files}
    robustness["pydicom corpus files"] += len(files)
    assert outcomes["CT_small.dcm"] == "loaded" and outcomes["rtplan.dcm"] == "refused"
    assert sum(o == "loaded" for o in outcomes.values()) >= 20


def _prefix_lengths(data: bytes) -> tuple[list[int], int]:
    """Every length through the header and the pixel element's start, then every 4099th byte;
    and where the pixel element ends (a prefix that long holds the whole image)."""
    pixel = data.rfind(b"\xe0\x7f\x10\x00")
    header_end = pixel + 16
    length = int.from_bytes(data[pixel + 8 : pixel + 12], "little")
    pixel_end = len(data) if length == 0xFFFFFFFF else pixel + 12 + length
    lengths = sorted(set(range(0, header_end)) | set(range(header_end, len(data), 4099)))
    return lengths, pixel_end


def _truncation_sources(tmp_path, small_phantom) -> list[Path]:
    sources = [Path(get_testdata_file("CT_small.dcm"))]
    sources.append(write_dicom_series(small_phantom[0], tmp_path / "phantom", compression="rle")[0])
    real = SHARED_DICOM / "philips_exam" / "S2010" / "I10"
    if real.exists():
        sources.append(real)
    return sources


def test_every_truncated_prefix(tmp_path, small_phantom, robustness):
    target = tmp_path / "cut.dcm"
    for source in _truncation_sources(tmp_path, small_phantom):
        data = source.read_bytes()
        lengths, pixel_end = _prefix_lengths(data)
        for length in lengths:
            target.write_bytes(data[:length])
            outcome = _outcome(target)
            assert outcome == "refused" or length >= pixel_end, (source, length)
        robustness["truncated prefixes"] += len(lengths)


@settings(max_examples=2500, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(st.tuples(st.integers(0, 39_999), st.integers(0, 255)), min_size=1, max_size=12))
def test_random_byte_corruption(tmp_path_factory, robustness, changes):
    data = bytearray(Path(get_testdata_file("CT_small.dcm")).read_bytes())
    for position, value in changes:
        data[position % len(data)] = value
    target = tmp_path_factory.getbasetemp() / "corrupt.dcm"
    target.write_bytes(bytes(data))
    _outcome(target)
    robustness["randomly corrupted files"] += 1


def _enormous_header(path: Path, rows, columns, frames=1, z=0.0) -> Path:
    ds = pydicom.dcmread(get_testdata_file("CT_small.dcm"))
    ds.Rows, ds.Columns = rows, columns
    ds.SOPInstanceUID = pydicom.uid.generate_uid()
    ds.ImagePositionPatient = [0.0, 0.0, z]
    if frames > 1:
        ds.NumberOfFrames = frames
    ds.PixelData = b"\0" * (1 << 20)
    ds.save_as(path)
    return path


def _high_water_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return 0.0


def test_absurd_image_sizes_are_refused_before_allocation(tmp_path, robustness):
    before = _high_water_mb()
    single = _enormous_header(tmp_path / "one.dcm", 65535, 65535)  # 8 GiB claimed in a 1 MiB file
    with pytest.raises(sv.DicomError, match="one.dcm: the volume needs up to 24 GiB.*memory budget of 2 GiB"):
        sv.read_dicom(single, progress=False, max_memory=2 << 30)
    stack = tmp_path / "stack"
    stack.mkdir()
    for k in range(3):
        _enormous_header(stack / f"s{k}.dcm", 65535, 65535, z=2.0 * k)
    with pytest.raises(sv.DicomError, match="memory budget"):
        sv.read_dicom(stack, progress=False)  # the default budget: half the machine
    frames = _enormous_header(tmp_path / "frames.dcm", 65535, 65535, frames=10000)
    assert _outcome(frames) == "refused"  # 10000 frames without positions: not a volume
    bogus = _enormous_header(tmp_path / "bogus.dcm", 512, 512, frames=10**9)  # more frames than bytes
    (info,) = sv.list_series(bogus, progress=False).skipped
    assert "NumberOfFrames 1000000000 is impossible" in info.reason
    assert _high_water_mb() - before < 200  # nothing of the claimed size was allocated
    robustness["absurd headers"] += 4


def test_memory_budget_is_configurable(tmp_path, small_phantom, robustness):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path)
    needed = np.prod(image.dimensions) * 6  # 16-bit stored values and a float32 copy, at worst
    assert sv.read_dicom(tmp_path, progress=False, max_memory=int(needed)).dimensions == image.dimensions
    with pytest.raises(sv.DicomError, match="memory budget"):
        sv.read_dicom(tmp_path, progress=False, max_memory=int(needed) - 1)
    with pytest.raises(sv.ParameterError, match="max_memory"):
        sv.read_dicom(tmp_path, max_memory=-5)
    robustness["absurd headers"] += 1


def test_folders_fifo_symlink_loops_and_thousands_of_other_files(tmp_path, small_phantom, robustness):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "ct")
    os.mkfifo(tmp_path / "pipe")  # opening it would block forever
    os.symlink(tmp_path, tmp_path / "ct" / "loop")
    os.symlink(tmp_path / "gone", tmp_path / "dangling")
    junk = tmp_path / "junk"
    junk.mkdir()
    for n in range(3000):
        (junk / f"file{n}.txt").write_bytes(b"x" * (n % 300))
    started = time.perf_counter()
    loaded = sv.read_dicom(tmp_path, progress=False)
    assert time.perf_counter() - started < 20
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))
    assert _outcome(tmp_path / "junk") == "refused"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _outcome(empty) == "refused"
    robustness["hostile folders"] += 5


def test_patients_are_never_mixed(tmp_path, small_phantom, robustness):
    image, _ = small_phantom
    first = write_dicom_series(image, tmp_path)
    for path in first[::2]:  # half the slices claim another patient, same series UID
        ds = pydicom.dcmread(path)
        ds.PatientID = "SOMEONE-ELSE"
        ds.save_as(path)
    series = sv.list_series(tmp_path, progress=False)
    assert sorted(s.patient_id for s in series) == ["SOMEONE-ELSE", "SPINEVTK-PHANTOM"]
    assert series.table().startswith("patient")
    with pytest.warns(sv.SpinevtkWarning, match="2 patients"):
        loaded = sv.read_dicom(tmp_path, progress=False)
    assert loaded.dimensions[2] == len(first) // 2
    robustness["hostile folders"] += 1


def _float_pixel_file(path: Path, values: np.ndarray) -> Path:
    ds = pydicom.dcmread(get_testdata_file("CT_small.dcm"), stop_before_pixels=True)
    ds.Rows, ds.Columns = values.shape
    ds.BitsAllocated, ds.SamplesPerPixel = 32, 1
    for keyword in ("BitsStored", "HighBit", "PixelRepresentation", "RescaleSlope", "RescaleIntercept"):
        if keyword in ds:
            delattr(ds, keyword)
    ds.FloatPixelData = values.astype(np.float32).tobytes()
    ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds.save_as(path, enforce_file_format=True)
    return path


def test_nan_inf_and_constant_values_are_handled_and_said(tmp_path, robustness):
    values = np.full((16, 16), 40.0, dtype=np.float32)
    values[0, :3] = [np.nan, np.inf, -np.inf]
    values[5, 5] = 1000.5
    path = _float_pixel_file(tmp_path / "float.dcm", values)
    with pytest.warns(sv.SpinevtkWarning, match="3 NaN or infinite"):
        image = sv.read_dicom(path, progress=False)
    got = np.asarray(image.active_scalars).reshape(16, 16)
    assert got.dtype == np.float32 and np.all(np.isfinite(got))
    np.testing.assert_array_equal(got[0, :3], -1024)
    assert got[5, 5] == 1000.5 and got[8, 8] == 40.0
    assert sv.get_metadata(image)["non_finite"]["voxels"] == 3

    constant = _float_pixel_file(tmp_path / "constant.dcm", np.full((8, 8), 7.0))
    with pytest.warns(sv.SpinevtkWarning, match="every voxel has the value 7"):
        sv.read_dicom(constant, progress=False)
    robustness["bad values"] += 2


def test_input_folder_is_left_exactly_as_it_was(tmp_path, small_phantom, robustness):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, localizer=True, compression="jpeg2000")
    for path in tmp_path.iterdir():
        path.chmod(0o444)
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    sv.read_dicom(tmp_path, progress=False)
    sv.list_series(tmp_path, progress=False)
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    assert before == after
    robustness["read-only inputs"] += 1


def test_interrupted_writes_leave_nothing_behind(tmp_path, small_phantom, monkeypatch, robustness):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            Path(tmp).write_bytes(b"half")
            raise RuntimeError("interrupted")
    assert target.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["out.bin"]

    calls = {"n": 0}
    original = Dataset.save_as

    def failing_save(self, filename, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            Path(filename).write_bytes(b"DICM half")
            raise KeyboardInterrupt
        return original(self, filename, *args, **kwargs)

    monkeypatch.setattr(Dataset, "save_as", failing_save)
    with pytest.raises(KeyboardInterrupt):
        write_dicom_series(small_phantom[0], tmp_path / "series")
    assert sorted(os.listdir(tmp_path / "series")) == ["IM0001.dcm", "IM0002.dcm", "IM0003.dcm"]
    robustness["interrupted writes"] += 2


def test_cli_bad_input_is_one_line(tmp_path, capsys, robustness):
    (tmp_path / "notes.txt").write_text("hello")
    for argv in (["info", str(tmp_path)], ["info", str(tmp_path / "nothing")], ["demo", "--size", "0x1x1"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("spinevtk: error: ")
    robustness["command-line errors"] += 3


def test_one_slice_with_unreadable_position_makes_the_series_no_volume(tmp_path, small_phantom, robustness):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    ds = pydicom.dcmread(files[0])
    ds[0x00200032] = pydicom.DataElement(0x00200032, "LO", "a\\b\\c")  # not numbers: never guessed
    ds.save_as(files[0])
    (series,) = sv.list_series(tmp_path, progress=False)
    assert not series.is_volume and series.reason.startswith("no patient geometry")
    assert _outcome(tmp_path) == "refused"
    robustness["bad values"] += 1


def test_unreadable_files_are_listed_with_the_reason(tmp_path, small_phantom, monkeypatch, robustness):
    """Permissions cannot be taken from root, who runs CI here: the OS error is simulated."""
    from spinevtk.io import headers

    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    real_open = open

    def guarded_open(path, *args, **kwargs):
        if str(path) == str(files[2]):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(headers, "open", guarded_open, raising=False)
    series = sv.list_series(tmp_path, progress=False)
    (skipped,) = series.skipped
    assert skipped.path == str(files[2]) and skipped.reason == "unreadable: Permission denied"
    assert "missing slice" in series[0].spacing_problem  # and the gap it leaves is said
    robustness["hostile folders"] += 1


def test_written_files_get_the_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "out.txt") as tmp:
            Path(tmp).write_text("x")
    finally:
        os.umask(old)
    assert (tmp_path / "out.txt").stat().st_mode & 0o777 == 0o644
