"""Finding files: non-DICOM files, index files, missing preambles, unreadable files, pydicom's corpus."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pydicom
import pytest
from conftest import hu, stored_range_hu
from pydicom.data import get_testdata_file

import spinevtk as sv
from spinevtk.data import write_dicom_series


def test_non_dicom_and_index_files_are_skipped_quietly(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "series")
    (tmp_path / "notes.txt").write_text("not an image\n")
    (tmp_path / "random.bin").write_bytes(np.random.default_rng(0).bytes(4096))
    (tmp_path / "empty").write_bytes(b"")
    dicomdir = get_testdata_file("DICOMDIR", read=False) or get_testdata_file("dicomdirtests/DICOMDIR")
    (tmp_path / "DICOMDIR").write_bytes(open(dicomdir, "rb").read())
    series = sv.list_series(tmp_path, progress=False)
    assert [s.n_images for s in series] == [image.dimensions[2]]
    reasons = {os.path.basename(f.path): (f.reason, f.is_dicom) for f in series.skipped}
    assert reasons["DICOMDIR"] == ("DICOMDIR index file", True)
    assert reasons["notes.txt"] == ("not a DICOM file", False)
    assert reasons["random.bin"][1] is False and reasons["empty"][1] is False
    assert "skipped 3 file(s) that are not DICOM" in series.table()


def test_truncated_header_is_listed_with_its_reason(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    data = files[0].read_bytes()
    (tmp_path / "truncated.dcm").write_bytes(data[:400])
    series = sv.list_series(tmp_path, progress=False)
    (skipped,) = series.skipped
    assert skipped.path.endswith("truncated.dcm") and "truncated" in skipped.reason
    assert "truncated.dcm" in series.table()


def test_truncated_pixel_data_raises_naming_the_file(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    data = files[2].read_bytes()
    files[2].write_bytes(data[: len(data) - 1000])
    with pytest.raises(sv.DicomError, match=r"IM0003\.dcm: truncated pixel data"):
        sv.read_dicom(tmp_path, progress=False)


def test_files_without_preamble_are_read(tmp_path):
    data = open(get_testdata_file("CT_small.dcm"), "rb").read()
    assert data[128:132] == b"DICM"
    (tmp_path / "ct_no_preamble").write_bytes(data[132:])  # starts with the group 0002 elements
    (tmp_path / "plan_no_meta").write_bytes(open(get_testdata_file("ExplVR_BigEndNoMeta.dcm"), "rb").read())
    series = sv.list_series(tmp_path, progress=False)
    assert [s.modality for s in series] == ["CT"]
    (plan,) = series.skipped
    assert plan.is_dicom and plan.reason == "no image (SOP class RT Ion Plan Storage)"
    image = sv.read_dicom(tmp_path / "ct_no_preamble", progress=False)
    reference = sv.read_dicom(get_testdata_file("CT_small.dcm"), progress=False)
    np.testing.assert_array_equal(hu(image), hu(reference))


def test_empty_and_missing_folders_raise(tmp_path):
    with pytest.raises(sv.DicomError, match="holds no files"):
        sv.list_series(tmp_path)
    with pytest.raises(sv.DicomError, match="no such file or folder"):
        sv.read_dicom(tmp_path / "nowhere")
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(sv.DicomError, match="no DICOM image series found"):
        sv.read_dicom(tmp_path)


def test_symlink_loop_terminates(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "series")
    os.symlink(tmp_path, tmp_path / "series" / "loop")
    loaded = sv.read_dicom(tmp_path, progress=False)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))


def test_codec_failure_names_the_transfer_syntax(tmp_path):
    ds = pydicom.dcmread(get_testdata_file("MR_small_jp2klossless.dcm"))
    ds.file_meta.TransferSyntaxUID = "1.2.840.10008.1.2.4.100"  # MPEG2: pydicom has no decoder
    ds.save_as(tmp_path / "mpeg.dcm")
    with pytest.raises(sv.DicomError, match="mpeg.dcm: cannot decode MPEG2"):
        sv.read_dicom(tmp_path / "mpeg.dcm", progress=False)


# pydicom's bundled single images that carry geometry; each must equal pydicom's own decoding
CORPUS = [
    "CT_small.dcm",
    "MR_small.dcm",
    "MR_small_RLE.dcm",
    "MR_small_bigendian.dcm",
    "MR_small_implicit.dcm",
    "MR_small_expb.dcm",
    "MR_small_jp2klossless.dcm",
    "MR_small_jpeg_ls_lossless.dcm",
    "MR_small_padded.dcm",
    "liver_1frame.dcm",
    "liver_expb_1frame.dcm",
]
# compressed secondary captures: decodable, but never a volume
NOT_VOLUMES = ["JPEG2000.dcm", "JPGExtended.dcm", "JPEG-lossy.dcm", "JPEGLSNearLossless_16.dcm"]


@pytest.mark.parametrize("name", NOT_VOLUMES)
def test_pydicom_corpus_secondary_captures_are_refused_with_reason(name):
    path = get_testdata_file(name)
    (info,) = sv.list_series(path, progress=False)
    assert not info.is_volume and info.reason == "secondary capture"
    with pytest.raises(sv.DicomError, match=f"{name}: no series is a volume .*secondary capture"):
        sv.read_dicom(path, progress=False)


@pytest.mark.parametrize("name", CORPUS)
def test_pydicom_corpus_values_match_pydicom(name):
    path = get_testdata_file(name)
    ds = pydicom.dcmread(path, force=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        image = sv.read_dicom(path, progress=False)
    reference = ds.pixel_array.astype(np.float64)
    if reference.ndim == 3:
        reference = reference[0]
    reference = reference * float(ds.get("RescaleSlope", 1)) + float(ds.get("RescaleIntercept", 0))
    padding = ds.get("PixelPaddingValue")
    assert image.dimensions[2] == 1
    values = hu(image)[0]
    if padding is not None:
        keep = ds.pixel_array != padding
        np.testing.assert_array_equal(values[keep], reference[keep])
    else:
        np.testing.assert_array_equal(values, reference)
    expected_name = "HU" if ds.Modality == "CT" else "intensity"
    assert image.active_scalars_name == expected_name
    position = (
        ds.get("ImagePositionPatient")
        or ds.PerFrameFunctionalGroupsSequence[0].PlanePositionSequence[0].ImagePositionPatient
    )
    np.testing.assert_allclose(image.origin, [float(v) for v in position], atol=1e-4)
