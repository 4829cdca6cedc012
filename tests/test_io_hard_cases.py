"""Issue 13: anonymised exports, spacing that changes mid-series, rounded oblique positions,
frames without geometry and CT without rescale, each written with the test writer."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pydicom
import pytest
from conftest import hu, stored_range_hu

import spinevtk as sv
from spinevtk.data import write_dicom_series

sitk = pytest.importorskip("SimpleITK")


def _read(path, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        image = sv.read_dicom(path, progress=False, **kwargs)
    return image, [str(w.message) for w in caught]


def _sitk_read(folder):
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(sitk.ImageSeriesReader.GetGDCMSeriesFileNames(str(folder)))
    image = reader.Execute()
    return image, sitk.GetArrayFromImage(image)


# --- anonymised exports -------------------------------------------------------------------------

@pytest.mark.parametrize(
    "uids",
    [dict(series_uid="", sop_uids="empty", compression="jpeg2000"), dict(series_uid="missing", sop_uids="missing"),
     dict(sop_uids="repeated"), dict(series_uid="", sop_uids="repeated", shuffle_names=True)],
    ids=["empty-jpeg2000", "missing", "repeated", "empty-series-repeated-sop-shuffled"],
)
def test_anonymised_uids_do_not_merge_slices(tmp_path, small_phantom, uids):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, **uids)
    loaded, messages = _read(tmp_path)
    assert loaded.dimensions == image.dimensions  # 12 slices, not 1
    np.testing.assert_allclose(loaded.origin, image.origin, atol=1e-6)
    np.testing.assert_allclose(loaded.spacing, image.spacing, atol=1e-6)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))
    if uids.get("series_uid") is not None:
        assert any("no SeriesInstanceUID" in m and "SeriesNumber (2)" in m for m in messages)
    if uids["sop_uids"] in ("empty", "missing"):
        assert any("12 of 12 images have no SOPInstanceUID" in m for m in messages)
    else:
        assert any("12 images share 1 SOPInstanceUID" in m for m in messages)
    assert not any("duplicate" in m for m in messages)
    assert sv.get_metadata(loaded)["warnings"] == [m.split(": ", 1)[1] for m in messages]
    # SimpleITK reads the same files to the same volume
    reference, values = _sitk_read(tmp_path)
    np.testing.assert_array_equal(hu(loaded), values)
    np.testing.assert_allclose(loaded.origin, reference.GetOrigin(), atol=1e-6)
    np.testing.assert_allclose(loaded.spacing, reference.GetSpacing(), atol=1e-6)


def test_anonymised_copies_are_dropped_other_images_at_one_position_refused(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path, series_uid="", sop_uids="empty")
    shutil.copy(files[3], tmp_path / "copy_of_slice_4.dcm")
    loaded, messages = _read(tmp_path)
    assert loaded.dimensions == image.dimensions
    assert any("dropped 1 exact duplicate" in m and "copy_of_slice_4" in m for m in messages)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))

    # the same position and no UID, but other pixels: another image, never dropped silently
    ds = pydicom.dcmread(tmp_path / "copy_of_slice_4.dcm")
    pixels = np.frombuffer(ds.PixelData, np.uint16).copy()
    pixels[:10] += 1
    ds.PixelData = pixels.tobytes()
    ds.save_as(tmp_path / "copy_of_slice_4.dcm")
    with pytest.raises(sv.DicomError, match="share"):
        sv.read_dicom(tmp_path, progress=False)


def test_two_anonymised_series_are_kept_apart_by_series_number(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "a", series_uid="", sop_uids="empty", series_number=3)
    write_dicom_series(image, tmp_path / "b", seed=0, series_uid="", sop_uids="empty", series_number=4)
    series = sv.list_series(tmp_path, progress=False)
    assert [(s.series_number, s.n_images, s.is_volume) for s in series] == [(3, 12, True), (4, 12, True)]


def test_one_repeated_series_uid_for_two_series_splits_by_series_number(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "a", series_uid="1.2.3.4", sop_uids="repeated", series_number=3)
    write_dicom_series(image, tmp_path / "b", seed=0, series_uid="1.2.3.4", sop_uids="repeated", series_number=4)
    series = sv.list_series(tmp_path, progress=False)
    assert sorted((s.series_number, s.n_images, s.is_volume) for s in series) == [(3, 12, True), (4, 12, True)]
    assert all("split from series by series number" in " ".join(s.notes) for s in series)
    loaded, _ = _read(tmp_path, series=0)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))


# --- a frame without geometry -------------------------------------------------------------------

def test_a_slice_without_geometry_is_left_out_when_the_rest_agrees(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path, no_geometry=[5])
    assert "ImagePositionPatient" not in pydicom.dcmread(files[5])
    (series,) = sv.list_series(tmp_path, progress=False)
    assert series.is_volume and series.n_images == 11
    loaded, messages = _read(tmp_path)
    assert any("left out 1 image(s) without patient geometry" in m and "IM0006.dcm" in m for m in messages)
    assert any("1 missing slice" in m for m in messages)  # the gap it leaves is said and filled
    assert loaded.dimensions == image.dimensions
    np.testing.assert_allclose(loaded.origin, image.origin, atol=1e-6)
    np.testing.assert_allclose(loaded.spacing, image.spacing, atol=1e-6)
    keep = [k for k in range(12) if k != 5]
    np.testing.assert_array_equal(hu(loaded)[keep], stored_range_hu(image)[keep])


def test_half_the_slices_without_geometry_is_no_volume(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, no_geometry=range(6))
    (series,) = sv.list_series(tmp_path, progress=False)
    assert not series.is_volume and series.reason.startswith("no patient geometry")
