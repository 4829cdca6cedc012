"""Issue 13: anonymised exports, spacing that changes mid-series, rounded oblique positions,
frames without geometry and CT without rescale, each written with the test writer."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pydicom
import pytest
from conftest import hu, linear_field, stored_range_hu
from scipy import ndimage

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


def _field_error_mm(image, gradient, offset, min_covered=0.5):
    """Largest |HU - field(position)| over voxels away from air, as mm along the gradient."""
    values = np.asarray(image.active_scalars, dtype=float)
    expected = image.points @ gradient - offset
    nx, ny, nz = image.dimensions
    covered = ndimage.minimum_filter(values.reshape(nz, ny, nx), size=3, mode="nearest").ravel() > -1024
    assert covered.mean() > min_covered
    return np.abs(values - expected)[covered].max() / np.linalg.norm(gradient)


# --- anonymised exports -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "uids",
    [
        dict(series_uid="", sop_uids="empty", compression="jpeg2000"),
        dict(series_uid="missing", sop_uids="missing"),
        dict(sop_uids="repeated"),
        dict(series_uid="", sop_uids="repeated", shuffle_names=True),
    ],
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
    write_dicom_series(
        image, tmp_path / "b", seed=0, series_uid="1.2.3.4", sop_uids="repeated", series_number=4
    )
    series = sv.list_series(tmp_path, progress=False)
    assert sorted((s.series_number, s.n_images, s.is_volume) for s in series) == [
        (3, 12, True),
        (4, 12, True),
    ]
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


# --- the table speed changes part-way -----------------------------------------------------------

# The GE exam of issue 13: 18.5 degrees of tilt, 14 slices 4.2 mm apart on the table, 1.1 mm to
# the next part, 14 slices 7.4 mm apart; along the slice normal 3.983, 1.043 and 7.018 mm.
GE_TABLE_MM = [4.2 * k for k in range(14)] + [4.2 * 13 + 1.1 + 7.4 * k for k in range(14)]


def test_spacing_change_mid_series_is_resampled_at_the_smaller_spacing(tmp_path):
    # the source reaches 20 mm beyond the slices, so that no tilted slice samples outside it
    image, gradient, offset = linear_field(dimensions=(48, 56, 200), origin=(-20.0, -30.0, 80.0))
    write_dicom_series(image, tmp_path, tilt_degrees=18.5, slice_positions_mm=np.add(GE_TABLE_MM, 20.0))
    loaded, messages = _read(tmp_path)
    change = next(m for m in messages if "slice spacing changes" in m)
    assert (
        "3.983 mm (14 slices), then 7.018 mm (14 slices)" in change and "1.043 mm where they meet" in change
    )
    assert "resampled linearly to 38 slices 3.893 mm apart (the smallest regular spacing)" in change
    extent = GE_TABLE_MM[-1] * np.cos(np.radians(18.5))
    assert extent == pytest.approx(144.05, abs=0.01)
    assert loaded.dimensions[2] == 38 and loaded.spacing[2] == pytest.approx(extent / 37)
    assert sv.get_metadata(loaded)["tilt_handling"] == "resampled"
    # every voxel at its patient position: the HU of the linear field there (1 HU = 0.076 mm)
    assert _field_error_mm(loaded, gradient, offset, min_covered=0.35) < 0.1  # the tilted stack is wide
    sheared, _ = _read(tmp_path, tilt="shear")
    assert sheared.dimensions == (48, 56, 38)
    assert _field_error_mm(sheared, gradient, offset) < 0.1
    with pytest.raises(sv.DicomError, match="slice spacing changes.*spacing='error'"):
        sv.read_dicom(tmp_path, spacing="error", progress=False)


def test_spacing_change_untilted_matches_the_slices_it_keeps(tmp_path):
    image, gradient, offset = linear_field(dimensions=(16, 16, 60))
    table = [2.0 * k for k in range(8)] + [14.5 + 5.0 * k for k in range(8)]
    write_dicom_series(image, tmp_path, slice_positions_mm=table)
    loaded, messages = _read(tmp_path)
    assert any("2 mm (8 slices), then 5 mm (8 slices); 0.5 mm where they meet" in m for m in messages)
    assert loaded.dimensions[2] == 26 and loaded.spacing[2] == pytest.approx(49.5 / 25)
    np.testing.assert_allclose(loaded.origin, image.origin, atol=1e-6)
    assert _field_error_mm(loaded, gradient, offset) < 0.1  # writer and reader round: 1 HU = 0.076 mm


def test_holes_are_still_refused_in_regular_and_changing_series(tmp_path):
    image, _, _ = linear_field(dimensions=(16, 16, 140))
    # a regular series with 5 slices missing in a row
    write_dicom_series(
        image, tmp_path / "regular", slice_positions_mm=[3.0 * k for k in range(30) if not 10 <= k < 15]
    )
    with pytest.raises(sv.DicomError, match="a gap of 18 mm .* 6 times the usual 3 mm"):
        sv.read_dicom(tmp_path / "regular", progress=False)
    # two parts of different spacing with 40 mm between them
    table = [2.0 * k for k in range(8)] + [14.0 + 40.0 + 5.0 * k for k in range(8)]
    write_dicom_series(image, tmp_path / "parts", slice_positions_mm=table)
    with pytest.raises(sv.DicomError, match="a gap of 40 mm .* 8 times the 5 mm spacing beside it"):
        sv.read_dicom(tmp_path / "parts", progress=False)
    loaded, _ = _read(tmp_path / "parts", spacing=2.0)  # asked for: resampled across the gap
    assert loaded.dimensions[2] == 45


# --- positions rounded to 0.1 mm in an oblique stack ---------------------------------------------


@pytest.mark.parametrize("degrees", [17.0, 45.0])
def test_oblique_positions_rounded_to_a_tenth_of_a_mm_are_read(tmp_path, degrees):
    angle = np.radians(degrees)
    rotation = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    image, gradient, offset = linear_field(origin=(-20.03, -30.07, 100.02), direction=rotation)
    files = write_dicom_series(image, tmp_path, round_positions_mm=0.1)
    written = np.array([pydicom.dcmread(f).ImagePositionPatient for f in files], dtype=float)
    assert np.allclose(
        written * 10, np.round(written * 10), atol=1e-6
    )  # (was refused: 0.063..0.079 mm off a line)
    loaded, messages = _read(tmp_path)
    assert messages == []  # no tilt, no irregular spacing made up from the rounding
    assert loaded.dimensions == image.dimensions
    np.testing.assert_allclose(loaded.direction_matrix, rotation, atol=1e-3)
    np.testing.assert_allclose(loaded.origin, written[0], atol=1e-9)
    assert loaded.spacing[2] == pytest.approx(1.0, abs=0.005)
    assert _field_error_mm(loaded, gradient, offset) < 0.15  # rounding moves slices by <= 0.087 mm
    reference, values = _sitk_read(tmp_path)
    np.testing.assert_array_equal(hu(loaded), values)
    np.testing.assert_allclose(loaded.origin, reference.GetOrigin(), atol=1e-6)


# --- a CT without RescaleSlope/Intercept ---------------------------------------------------------


def test_ct_without_rescale_is_said_when_its_values_do_not_look_like_hu(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path / "raw", rescale=False)  # stored = HU + 1024
    assert "RescaleIntercept" not in pydicom.dcmread(files[0])
    loaded, messages = _read(tmp_path / "raw")
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image) + 1024)  # taken as they are
    (warning,) = messages
    top = int(stored_range_hu(image).max()) + 1024
    assert (
        "no RescaleSlope/RescaleIntercept in a CT" in warning
        and f"span 0..{top} with nothing below 0" in warning
    )
    assert "look like raw stored values" in warning
    assert sv.get_metadata(loaded)["rescale"] == {"slope": 1.0, "intercept": 0.0, "missing": True}
    _, values = _sitk_read(tmp_path / "raw")  # SimpleITK takes the same values, silently
    np.testing.assert_array_equal(hu(loaded), values)

    # stored values that are HU already (signed, air at -1024): nothing to say
    write_dicom_series(image, tmp_path / "hu", rescale=False, storage="int16", rescale_intercept=0.0)
    loaded, messages = _read(tmp_path / "hu")
    assert messages == []
    np.testing.assert_array_equal(hu(loaded), np.clip(hu(image), -32768, 32767))
