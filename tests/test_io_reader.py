"""read_dicom on phantom series written with every hard variant: geometry in mm, values in HU."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pydicom
import pytest
import pyvista as pv
from conftest import hu, linear_field, stored_range_hu
from pydicom.pixels import apply_modality_lut
from scipy import ndimage

import spinevtk as sv
from spinevtk.data import write_dicom_series


def _read(path, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        image = sv.read_dicom(path, progress=False, **kwargs)
    return image, [str(w.message) for w in caught]


def _field_error_mm(image, gradient, offset):
    """Largest |HU - field(position)| over voxels that hold data, as mm along the gradient.

    Voxels next to air (-1024: outside what the slices covered) blend field and air, and are left out.
    """
    values = np.asarray(image.active_scalars, dtype=float)
    expected = image.points @ gradient - offset
    nx, ny, nz = image.dimensions
    covered = ndimage.minimum_filter(values.reshape(nz, ny, nx), size=3, mode="nearest").ravel() > -1024
    assert covered.mean() > 0.5
    return np.abs(values - expected)[covered].max() / np.linalg.norm(gradient)


def test_roundtrip_is_exact_in_mm_and_hu(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path)
    loaded, messages = _read(tmp_path)
    assert loaded.dimensions == image.dimensions
    np.testing.assert_allclose(loaded.origin, image.origin, atol=1e-6)
    np.testing.assert_allclose(loaded.spacing, image.spacing, atol=1e-6)
    np.testing.assert_allclose(loaded.direction_matrix, np.eye(3), atol=1e-9)
    assert loaded.active_scalars_name == "HU"
    assert loaded.active_scalars.dtype == np.int16
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))
    assert messages == []


def test_shuffled_names_localizer_and_capture_do_not_enter_the_volume(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, shuffle_names=True, localizer=True, secondary_capture=True)
    series = sv.list_series(tmp_path, progress=False)
    reasons = sorted(s.reason or "volume" for s in series)
    assert reasons == ["localizer (scout)", "secondary capture", "volume"]
    localizer = next(s for s in series if s.reason == "localizer (scout)")
    volume = next(s for s in series if s.is_volume)
    assert localizer.series_uid == volume.series_uid  # same series, still kept apart
    loaded, _ = _read(tmp_path)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))


def test_oblique_direction_matrix_is_kept(tmp_path):
    angle = np.radians(30)
    rotation = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    image, gradient, offset = linear_field(direction=rotation)
    write_dicom_series(image, tmp_path)
    loaded, _ = _read(tmp_path)
    np.testing.assert_allclose(loaded.direction_matrix, rotation, atol=1e-6)
    np.testing.assert_allclose(loaded.origin, image.origin, atol=1e-4)
    # positions of every voxel: the values are a function of position
    assert _field_error_mm(loaded, gradient, offset) < 0.06


@pytest.mark.parametrize("tilt_degrees", [-20.0, 12.5])
def test_tilt_resampled_voxels_sit_at_their_true_positions(tmp_path, tilt_degrees):
    image, gradient, offset = linear_field()
    write_dicom_series(image, tmp_path, tilt_degrees=tilt_degrees, slice_positions_mm=np.arange(5, 35, 2.5))
    loaded, messages = _read(tmp_path)
    meta = sv.get_metadata(loaded)
    assert meta["tilt_degrees"] == pytest.approx(tilt_degrees, abs=0.01)
    assert meta["tilt_handling"] == "resampled"
    assert any("gantry tilt" in m for m in messages)
    direction = loaded.direction_matrix
    np.testing.assert_allclose(direction.T @ direction, np.eye(3), atol=1e-9)  # orthogonal grid
    assert loaded.spacing[2] == pytest.approx(2.5 * np.cos(np.radians(tilt_degrees)), abs=1e-6)
    # each HU unit is 0.076 mm of the 13 HU/mm field; rounding in writer and reader costs < 1 HU
    assert _field_error_mm(loaded, gradient, offset) < 0.1


def test_tilt_shear_keeps_raw_grid_and_error_refuses(tmp_path):
    image, gradient, offset = linear_field()
    write_dicom_series(image, tmp_path, tilt_degrees=15.0, slice_positions_mm=np.arange(5, 35, 2.5))
    sheared, _ = _read(tmp_path, tilt="shear")
    assert sheared.dimensions == (48, 56, 12)
    assert sheared.spacing[2] == pytest.approx(2.5)
    np.testing.assert_allclose(sheared.direction_matrix[:, 2], [0, 0, 1], atol=1e-9)  # the table direction
    assert sheared.direction_matrix[1, 1] == pytest.approx(np.cos(np.radians(15)))
    assert _field_error_mm(sheared, gradient, offset) < 0.06
    with pytest.raises(sv.DicomError, match="gantry tilt"):
        sv.read_dicom(tmp_path, tilt="error", progress=False)


def test_irregular_spacing_is_resampled_and_said(tmp_path):
    image, gradient, offset = linear_field()
    positions = [0.0, 2.0, 4.0, 6.0, 9.0, 12.0, 15.0, 16.0, 18.0]
    write_dicom_series(image, tmp_path, slice_positions_mm=positions)
    loaded, messages = _read(tmp_path)
    assert any("slice gaps vary" in m for m in messages)
    assert loaded.spacing[2] == pytest.approx(1.0)  # the smallest gap
    assert loaded.dimensions[2] == 19
    assert _field_error_mm(loaded, gradient, offset) < 0.06
    coarse, _ = _read(tmp_path, spacing=3.0)
    assert coarse.dimensions[2] == 7 and coarse.spacing[2] == pytest.approx(3.0)
    with pytest.raises(sv.DicomError, match="spacing='error'"):
        sv.read_dicom(tmp_path, spacing="error", progress=False)


def test_missing_slice_is_detected_and_filled(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, drop_slices=[5])
    series = sv.list_series(tmp_path, progress=False)
    assert "1 missing slice" in series[0].spacing_problem
    loaded, messages = _read(tmp_path)
    assert any("missing slice" in m for m in messages)
    assert loaded.dimensions == image.dimensions
    expected = stored_range_hu(image)
    got = hu(loaded)
    keep = [k for k in range(image.dimensions[2]) if k != 5]
    np.testing.assert_array_equal(got[keep], expected[keep])
    midway = np.rint((expected[4] + expected[6]) / 2 + 1e-9)
    assert np.abs(got[5] - midway).max() <= 1


def test_exact_duplicates_are_dropped_others_refused_or_split(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path / "a")
    shutil.copy(files[3], tmp_path / "a" / "copy_of_slice_4.dcm")
    loaded, messages = _read(tmp_path / "a")
    assert any("exact duplicate" in m for m in messages)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))

    # same position, another SOPInstanceUID: never kept silently
    ds = pydicom.dcmread(files[3])
    ds.SOPInstanceUID = pydicom.uid.generate_uid()
    ds.save_as(tmp_path / "a" / "other_at_slice_4.dcm")
    with pytest.raises(sv.DicomError, match="share"):
        sv.read_dicom(tmp_path / "a", progress=False)

    # a second acquisition at the same positions: split into two volumes
    second = write_dicom_series(image, tmp_path / "b", seed=1)  # other SOPInstanceUIDs
    first = pydicom.dcmread(files[0])
    for path in second:
        ds = pydicom.dcmread(path)
        ds.StudyInstanceUID, ds.SeriesInstanceUID = first.StudyInstanceUID, first.SeriesInstanceUID
        ds.AcquisitionNumber = 2
        ds.save_as(path)
        shutil.move(path, tmp_path / "a" / f"acq2_{path.name}")
    (tmp_path / "a" / "other_at_slice_4.dcm").unlink()
    series = sv.list_series(tmp_path / "a", progress=False)
    volumes = [s for s in series if s.is_volume]
    assert len(volumes) == 2 and all(s.n_images == image.dimensions[2] for s in volumes)


@pytest.mark.parametrize(
    "variant",
    [
        dict(compression="rle"),
        dict(compression="jpeg2000"),
        dict(multiframe=True),
        dict(multiframe=True, compression="rle"),
        dict(preamble=False),
        dict(storage="int16"),
    ],
    ids=["rle", "jpeg2000", "multiframe", "multiframe-rle", "no-preamble", "signed"],
)
def test_encodings_give_the_same_volume(tmp_path, small_phantom, variant):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, **variant)
    loaded, _ = _read(tmp_path)
    np.testing.assert_allclose(loaded.origin, image.origin, atol=1e-6)
    np.testing.assert_allclose(loaded.spacing, image.spacing, atol=1e-6)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))


def test_multiframe_file_path_and_file_list(tmp_path, small_phantom):
    image, _ = small_phantom
    (single,) = write_dicom_series(image, tmp_path / "mf", multiframe=True)
    from_file, _ = _read(single)
    files = write_dicom_series(image, tmp_path / "classic")
    from_list, _ = _read(list(reversed(files)))
    np.testing.assert_array_equal(hu(from_file), hu(from_list))
    np.testing.assert_allclose(from_file.origin, from_list.origin)


def test_padding_becomes_air_and_is_recorded(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, storage="int16", padding_value=-2000)
    loaded, _ = _read(tmp_path)
    nx, ny, nz = image.dimensions
    jj, ii = np.ogrid[0:ny, 0:nx]
    outside = ((ii - (nx - 1) / 2) / (nx / 2)) ** 2 + ((jj - (ny - 1) / 2) / (ny / 2)) ** 2 > 1
    got, expected = hu(loaded), stored_range_hu(image)
    assert np.all(got[:, outside] == -1024)
    np.testing.assert_array_equal(got[:, ~outside], expected[:, ~outside])
    padding = sv.get_metadata(loaded)["padding"]
    assert padding["voxels"] == outside.sum() * nz and padding["replaced_by"] == -1024


def test_rescale_per_slice_is_exact(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    expected = stored_range_hu(image).astype(np.float64)
    for k, path in enumerate(files):  # intercepts differ slice by slice: still integers
        ds = pydicom.dcmread(path)
        ds.RescaleIntercept = -1024 + k
        ds.save_as(path)
        expected[k] += k
    loaded, _ = _read(tmp_path)
    assert loaded.active_scalars.dtype == np.int16
    np.testing.assert_array_equal(hu(loaded), expected)
    ds = pydicom.dcmread(files[2])
    ds.RescaleSlope = 0.5  # one fractional slope: float32 for the whole volume
    ds.save_as(files[2])
    expected[2] = (expected[2] - (-1024 + 2)) * 0.5 + (-1024 + 2)
    loaded, _ = _read(tmp_path)
    assert loaded.active_scalars.dtype == np.float32
    np.testing.assert_array_equal(np.asarray(loaded.active_scalars).reshape(expected.shape), expected)


def test_rescale_beyond_int16_switches_to_float(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path, storage="int16", rescale_intercept=0.0)
    for path in files:
        ds = pydicom.dcmread(path)
        ds.RescaleIntercept = 32000  # bone reaches 33000: does not fit int16
        ds.save_as(path)
    loaded, messages = _read(tmp_path)
    assert loaded.active_scalars.dtype == np.float32
    np.testing.assert_array_equal(hu(loaded), np.clip(hu(image), -32768, 32767) + 32000)
    assert any("beyond int16" in m for m in messages)


def _small_ct(seed=0, dimensions=(20, 16, 6)):
    """A few slices of random HU: small, and every stored value different from its neighbours."""
    image = pv.ImageData(dimensions=dimensions, spacing=(0.8, 0.8, 2.0), origin=(-8.0, -6.0, 40.0))
    image.point_data["HU"] = (
        np.random.default_rng(seed).integers(-1000, 1600, image.n_points).astype(np.int16)
    )
    return image


# whole-number slopes other than 1 take the integer path, where (stored + intercept) * slope
# would differ from stored * slope + intercept by intercept * (slope - 1)
WHOLE_SLOPES = [(2, -1024), (3, -1000), (1, -1024), (2, 37), (3, -2048), (1, 0)]


@pytest.mark.parametrize("variant", ["uint12", "int16", "uint16"])
def test_whole_number_slopes_give_stored_times_slope_plus_intercept(tmp_path, variant):
    """Slopes 2 and 3 (and 1) with intercepts that change slice by slice, stored unsigned in an
    int16 container (converted in place), signed, and unsigned 16-bit (a new int16 array)."""
    image = _small_ct()
    storage, write_intercept = ("int16", 0.0) if variant == "int16" else ("uint12", -1024.0)
    files = write_dicom_series(
        image, tmp_path, storage=storage, rescale_slope=2.0, rescale_intercept=write_intercept
    )
    expected = []
    for path, (slope, intercept) in zip(files, WHOLE_SLOPES):
        ds = pydicom.dcmread(path)
        ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
        if variant == "uint16":
            ds.BitsStored, ds.HighBit = 16, 15
        ds.save_as(path)
        expected.append(ds.pixel_array.astype(np.int64) * slope + intercept)
        np.testing.assert_array_equal(apply_modality_lut(ds.pixel_array, ds), expected[-1])
    assert variant != "int16" or min(e.min() for e in expected) < -3000  # negative stored values too
    loaded, _ = _read(tmp_path)
    assert loaded.active_scalars.dtype == np.int16
    np.testing.assert_array_equal(hu(loaded), np.stack(expected))
    assert sv.get_metadata(loaded)["rescale"] == "per frame"


def test_per_frame_slopes_of_an_enhanced_file(tmp_path):
    image = _small_ct(seed=1)
    (path,) = write_dicom_series(image, tmp_path, multiframe=True, rescale_slope=2.0)
    ds = pydicom.dcmread(path)
    del ds.SharedFunctionalGroupsSequence[0].PixelValueTransformationSequence
    for frame, (slope, intercept) in zip(ds.PerFrameFunctionalGroupsSequence, WHOLE_SLOPES):
        item = pydicom.Dataset()
        item.RescaleSlope, item.RescaleIntercept, item.RescaleType = slope, intercept, "HU"
        frame.PixelValueTransformationSequence = pydicom.Sequence([item])
    ds.save_as(path)
    stored = ds.pixel_array.astype(np.int64)
    expected = np.stack([stored[k] * slope + intercept for k, (slope, intercept) in enumerate(WHOLE_SLOPES)])
    loaded, _ = _read(path)
    assert loaded.active_scalars.dtype == np.int16
    np.testing.assert_array_equal(hu(loaded), expected)


def test_unsigned_16_bit_values_above_32767_keep_their_value(tmp_path):
    """All 16 bits stored, unsigned, values past int16 (an intercept near -32768, as some
    scanners write): the container must not be int16."""
    image = _small_ct(seed=2)
    files = write_dicom_series(image, tmp_path)
    for path in files:
        ds = pydicom.dcmread(path)
        ds.PixelData = (np.frombuffer(ds.PixelData, dtype=np.uint16) + np.uint16(31000)).tobytes()
        ds.BitsStored, ds.HighBit, ds.RescaleIntercept = 16, 15, -1024 - 31000
        ds.save_as(path)
    assert pydicom.dcmread(files[0]).pixel_array.max() > 32767
    loaded, _ = _read(tmp_path)
    np.testing.assert_array_equal(hu(loaded), hu(image))


def test_signed_padding_written_as_unsigned_is_read_as_its_signed_value(tmp_path):
    """(0028,0120) takes the pixels' VR, but files with signed pixels often carry it as US:
    65536 - 2000 then means -2000."""
    image = _small_ct(seed=3)
    files = write_dicom_series(image, tmp_path, storage="int16", padding_value=-2000)
    for path in files:
        ds = pydicom.dcmread(path)
        del ds.PixelPaddingValue
        ds.add_new(0x00280120, "US", 65536 - 2000)
        ds.save_as(path)
    loaded, _ = _read(tmp_path)
    nx, ny, nz = image.dimensions
    jj, ii = np.ogrid[0:ny, 0:nx]
    outside = ((ii - (nx - 1) / 2) / (nx / 2)) ** 2 + ((jj - (ny - 1) / 2) / (ny / 2)) ** 2 > 1
    got = hu(loaded)
    assert np.all(got[:, outside] == -1024)
    np.testing.assert_array_equal(got[:, ~outside], hu(image)[:, ~outside])
    assert sv.get_metadata(loaded)["padding"]["value"] == [-2000, -2000]


def test_high_bits_are_masked_and_signed_values_extended(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path / "u12")
    for path in files:  # garbage in the 4 unused bits (old overlay planes)
        ds = pydicom.dcmread(path)
        stored = np.frombuffer(ds.PixelData, dtype=np.uint16) | np.uint16(0xA000)
        ds.PixelData = stored.tobytes()
        ds.save_as(path)
    loaded, _ = _read(tmp_path / "u12")
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))

    files = write_dicom_series(image, tmp_path / "s12", storage="int16", rescale_intercept=0.0)
    for path in files:  # signed 12-bit values, high nibble arbitrary
        ds = pydicom.dcmread(path)
        stored = np.clip(np.frombuffer(ds.PixelData, dtype=np.int16), -2048, 2047).view(np.uint16)
        ds.PixelData = ((stored & 0x0FFF) | 0x5000).astype(np.uint16).tobytes()
        ds.BitsStored, ds.HighBit = 12, 11
        ds.save_as(path)
    loaded, _ = _read(tmp_path / "s12")
    reference = np.stack([pydicom.dcmread(p).pixel_array for p in files]).astype(np.int64)
    np.testing.assert_array_equal(hu(loaded), reference)
    np.testing.assert_array_equal(hu(loaded), np.clip(hu(image), -2048, 2047))


def test_single_slice_volume(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    loaded, messages = _read(files[4])
    assert loaded.dimensions == (image.dimensions[0], image.dimensions[1], 1)
    assert loaded.spacing[2] == pytest.approx(image.spacing[2])  # from SliceThickness
    assert any("single slice" in m for m in messages)
    np.testing.assert_array_equal(hu(loaded)[0], stored_range_hu(image)[4])


def test_input_files_are_not_modified(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path, compression="rle", localizer=True)
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    _read(tmp_path)
    after = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    assert before == after and len(files) == image.dimensions[2]


def test_bad_arguments_are_named(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path)
    with pytest.raises(sv.ParameterError, match="tilt"):
        sv.read_dicom(tmp_path, tilt="rotate")
    with pytest.raises(sv.ParameterError, match="spacing"):
        sv.read_dicom(tmp_path, spacing=-1)
    with pytest.raises(sv.ParameterError, match="series index 7"):
        sv.read_dicom(tmp_path, series=7)
    with pytest.raises(sv.ParameterError, match="SeriesInstanceUID"):
        sv.read_dicom(tmp_path, series="1.2.3")


def test_one_series_uid_with_two_orientations_or_sizes_is_split(tmp_path, small_phantom):
    image, _ = small_phantom
    files = write_dicom_series(image, tmp_path)
    for path in files[:3]:  # same SeriesInstanceUID, coronal slices
        ds = pydicom.dcmread(path)
        ds.ImageOrientationPatient = [1, 0, 0, 0, 0, -1]
        ds.save_as(path)
    ds = pydicom.dcmread(files[5])  # and one smaller image
    ds.Rows, ds.Columns = 48, 48
    ds.PixelData = np.zeros((48, 48), np.uint16).tobytes()
    ds.save_as(files[5])
    series = sv.list_series(tmp_path, progress=False)
    assert sorted((s.orientation, s.rows, s.n_images) for s in series) == [
        ("axial", 48, 1),
        ("axial", 96, image.dimensions[2] - 4),
        ("coronal", 96, 3),
    ]
    assert len({s.series_uid for s in series}) == 1


def test_progress_bar_only_when_asked(tmp_path, small_phantom, capsys):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path)
    sv.read_dicom(tmp_path, progress=False)
    assert capsys.readouterr().err == ""
    sv.read_dicom(tmp_path, progress=True)
    err = capsys.readouterr().err
    assert "reading headers" in err and "reading pixels" in err
    sv.read_dicom(tmp_path)  # None: stderr is not a terminal under pytest
    assert capsys.readouterr().err == ""


def test_rounded_positions_give_the_least_squares_spacing(tmp_path):
    """Scanners round ImagePositionPatient (0.625 mm slices written to 0.01 mm): the spacing must
    come from all slices, not the first gap, or the last slice drifts by a millimetre."""
    image = pv.ImageData(dimensions=(8, 8, 300), spacing=(1.0, 1.0, 0.625))
    image.point_data["HU"] = np.arange(8 * 8 * 300, dtype=np.int16) % 2000
    files = write_dicom_series(image, tmp_path)
    for k, path in enumerate(files):
        ds = pydicom.dcmread(path)
        ds.ImagePositionPatient = [0.0, 0.0, round(0.625 * k, 2)]
        ds.save_as(path)
    loaded, messages = _read(tmp_path)
    assert messages == [] and loaded.dimensions[2] == 300
    last = loaded.origin[2] + 299 * loaded.spacing[2]
    assert abs(last - round(0.625 * 299, 2)) < 0.01


def test_orientation_jitter_does_not_split_a_series(tmp_path):
    angle = np.radians(20)
    oblique = np.array([[1, 0, 0], [0, np.cos(angle), np.sin(angle)], [0, -np.sin(angle), np.cos(angle)]])
    image, gradient, offset = linear_field(dimensions=(16, 16, 20), direction=oblique)
    files = write_dicom_series(image, tmp_path)
    for k, path in enumerate(files):  # +-1e-9 around a rounding edge, alternating
        ds = pydicom.dcmread(path)
        cosines = [float(v) for v in ds.ImageOrientationPatient]
        cosines[4] = 0.9395 + (1e-9 if k % 2 else -1e-9)
        ds.ImageOrientationPatient = cosines
        ds.save_as(path)
    (series,) = sv.list_series(tmp_path, progress=False)
    assert series.n_images == 20


def test_spacing_beyond_the_extent_is_refused(tmp_path):
    image, _, _ = linear_field()
    write_dicom_series(image, tmp_path, slice_positions_mm=[0.0, 1.0, 3.0, 4.0])
    with pytest.raises(sv.DicomError, match="exceeds the stack's extent"):
        sv.read_dicom(tmp_path, spacing=10.0, progress=False)


def test_deflated_transfer_syntax_reads_the_same_volume(tmp_path, small_phantom):
    from pydicom.uid import DeflatedExplicitVRLittleEndian

    image, _ = small_phantom
    for path in write_dicom_series(image, tmp_path):
        ds = pydicom.dcmread(path)
        ds.file_meta.TransferSyntaxUID = DeflatedExplicitVRLittleEndian
        ds.save_as(path, enforce_file_format=True)
    assert pydicom.dcmread(path).file_meta.TransferSyntaxUID == DeflatedExplicitVRLittleEndian
    loaded, _ = _read(tmp_path)
    np.testing.assert_array_equal(hu(loaded), stored_range_hu(image))
    np.testing.assert_allclose(loaded.origin, image.origin, atol=1e-6)


def _restack(paths, orientation, step_mm, axis, **attributes):
    """Rewrite slices as a stack along ``axis`` (0, 1 or 2 of LPS) with another orientation."""
    for k, path in enumerate(paths):
        ds = pydicom.dcmread(path)
        ds.ImageOrientationPatient = list(orientation)
        ds.ImagePositionPatient = [float(step_mm * k) if a == axis else 0.0 for a in range(3)]
        for keyword, value in attributes.items():
            setattr(ds, keyword, value)
        ds.save_as(path)


def test_a_series_info_reads_its_own_group_even_beside_a_lookalike(tmp_path, small_phantom):
    """One SeriesInstanceUID holding an axial and a coronal stack of the same size."""
    image, _ = small_phantom
    files = sorted(write_dicom_series(image, tmp_path))
    _restack(files[:6], (1, 0, 0, 0, 1, 0), 3.0, 2)
    _restack(files[6:], (1, 0, 0, 0, 0, -1), 3.0, 1)
    series = sv.list_series(tmp_path, progress=False)
    assert sorted((s.orientation, s.n_images) for s in series) == [("axial", 6), ("coronal", 6)]
    for info in series:
        loaded = sv.read_dicom(tmp_path, series=info, progress=False)
        normal = np.asarray(loaded.direction_matrix)[:, 2]
        assert abs(normal[2 if info.orientation == "axial" else 1]) == pytest.approx(1.0), info.orientation
    with pytest.warns(sv.SpinevtkWarning, match="holds 2 volumes"):
        sv.read_dicom(tmp_path, series=series[0].series_uid, progress=False)


def test_a_stack_is_chosen_before_a_lone_axial_slice(tmp_path, small_phantom):
    """A sagittal series beside a single axial image (a bolus-tracking monitor): the stack."""
    image, _ = small_phantom
    _restack(sorted(write_dicom_series(image, tmp_path / "sagittal")), (0, 1, 0, 0, 0, -1), 2.0, 0)
    one = pv.ImageData(dimensions=(96, 96, 1), spacing=(1.5, 1.5, 3.0))
    one.point_data["HU"] = np.zeros(96 * 96, np.int16)
    write_dicom_series(one, tmp_path / "monitor")
    loaded, messages = _read(tmp_path)
    assert loaded.dimensions[2] == image.dimensions[2]
    assert any("the largest volume" in m for m in messages)


def test_two_fields_of_view_under_one_uid_are_two_volumes(tmp_path, small_phantom):
    image, _ = small_phantom
    first = write_dicom_series(image, tmp_path / "a")
    second = write_dicom_series(image, tmp_path / "b")
    uid = pydicom.dcmread(first[0]).SeriesInstanceUID
    for path in second:
        ds = pydicom.dcmread(path)
        ds.SeriesInstanceUID = uid
        ds.PixelSpacing = [1.8, 1.8]
        ds.save_as(path)
    series = sv.list_series(tmp_path, progress=False)
    assert sorted((s.pixel_spacing, s.n_images, s.is_volume) for s in series) == [
        ((1.5, 1.5), 12, True),
        ((1.8, 1.8), 12, True),
    ]
    for info in series:
        loaded = sv.read_dicom(tmp_path, series=info, progress=False)
        assert loaded.spacing[0] == pytest.approx(info.pixel_spacing[1])


def test_a_wide_gap_is_not_filled_with_made_up_slices(tmp_path):
    image, gradient, offset = linear_field(dimensions=(16, 16, 13))
    positions = [3.0 * k for k in range(12)] + [33.0 + 100.0]
    write_dicom_series(image, tmp_path, slice_positions_mm=positions)
    with pytest.raises(sv.DicomError, match=r"a gap of 100 mm .* 33 times the usual 3 mm"):
        sv.read_dicom(tmp_path, progress=False)
    loaded, _ = _read(tmp_path, spacing=3.0)  # asked for explicitly: resampled across the gap
    assert loaded.dimensions[2] == 45


def test_the_test_writer_keeps_the_localizer_apart_from_an_enhanced_volume(tmp_path, small_phantom):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, multiframe=True, localizer=True)
    classes = {}
    for path in tmp_path.iterdir():
        ds = pydicom.dcmread(path)
        classes["LOCALIZER" in ds.ImageType] = (ds.SOPClassUID.name, "NumberOfFrames" in ds)
    assert classes[True] == ("CT Image Storage", False)
    assert classes[False] == ("Enhanced CT Image Storage", True)
