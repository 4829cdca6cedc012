"""The real Philips CT exams in ../shared, against SimpleITK as an independent reader."""

from __future__ import annotations

import warnings

import numpy as np
import pydicom
import pytest
from conftest import hu, shared_dicom

import spinevtk as sv

sitk = pytest.importorskip("SimpleITK")


def _sitk_read(folder, orthogonal=True):
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(sitk.ImageSeriesReader.GetGDCMSeriesFileNames(str(folder)))
    if not orthogonal:
        reader.ForceOrthogonalDirectionOff()
    image = reader.Execute()
    return image, sitk.GetArrayFromImage(image)


def _read(path, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        image = sv.read_dicom(path, progress=False, **kwargs)
    return image, [str(w.message) for w in caught]


@pytest.mark.parametrize("series", ["philips_exam/S2010", "philips_exam/S2020"])
def test_regular_series_equal_simpleitk(series):
    folder = shared_dicom(series)
    reference, values = _sitk_read(folder)
    image, messages = _read(folder)
    assert messages == []
    np.testing.assert_array_equal(hu(image), values)
    np.testing.assert_allclose(image.origin, reference.GetOrigin(), atol=1e-6)
    np.testing.assert_allclose(image.spacing, reference.GetSpacing(), atol=1e-6)
    np.testing.assert_allclose(
        image.direction_matrix, np.reshape(reference.GetDirection(), (3, 3)), atol=1e-6
    )


def test_whole_exam_picks_the_largest_axial_ct_and_says_so():
    folder = shared_dicom("philips_exam")
    series = sv.list_series(folder, progress=False)
    kinds = sorted({(s.is_volume, s.reason) for s in series}, key=str)
    assert kinds == [(False, "localizer (scout)"), (False, "secondary capture"), (True, None)]
    assert {f.reason for f in series.skipped} == {"DICOMDIR index file"}
    image, messages = _read(folder)
    assert image.dimensions == (512, 512, 140)
    assert any("2 volumes found; reading" in m and "140 x 512 x 512" in m for m in messages)
    assert sv.get_metadata(image)["SeriesDescription"] == "STD BRAIN 1MM, iDose"


def test_tilted_series_sheared_equals_simpleitk_without_forced_orthogonality():
    folder = shared_dicom("philips_tilt/S2010")
    reference, values = _sitk_read(folder, orthogonal=False)
    image, _ = _read(folder, tilt="shear")
    np.testing.assert_array_equal(hu(image), values)
    np.testing.assert_allclose(image.origin, reference.GetOrigin(), atol=1e-6)
    np.testing.assert_allclose(image.spacing, reference.GetSpacing(), atol=1e-6)
    np.testing.assert_allclose(
        image.direction_matrix, np.reshape(reference.GetDirection(), (3, 3)), atol=1e-6
    )
    assert sv.get_metadata(image)["tilt_degrees"] == pytest.approx(-18.5, abs=0.01)


def test_tilted_series_resampled_keeps_every_slice_at_its_patient_position():
    """Per input slice, the HU-weighted centroid in patient mm is the same before and after.

    Linear interpolation of a shift moves a slice's weighted centroid by exactly the shift, so
    any misplacement of slices shows up here in mm.
    """
    folder = shared_dicom("philips_tilt/S2010")
    image, messages = _read(folder)
    assert any("gantry tilt of -18.500 degrees" in m and "resampled" in m for m in messages)
    direction = image.direction_matrix
    np.testing.assert_allclose(direction.T @ direction, np.eye(3), atol=1e-9)
    resampled = hu(image) + 1024  # weights >= 0
    nx, ny, nz = image.dimensions
    datasets = sorted(
        (pydicom.dcmread(p) for p in folder.glob("I*")), key=lambda d: float(d.ImagePositionPatient[2])
    )
    assert len(datasets) == nz
    row, column = (
        np.array(datasets[0].ImageOrientationPatient[:3]),
        np.array(datasets[0].ImageOrientationPatient[3:]),
    )
    dy, dx = (float(v) for v in datasets[0].PixelSpacing)
    worst = 0.0
    for k, ds in enumerate(datasets):
        raw = ds.pixel_array.astype(np.float64) * float(ds.RescaleSlope) + float(ds.RescaleIntercept) + 1024
        jj, ii = np.indices(raw.shape)
        centre_in = np.asarray(ds.ImagePositionPatient, float) + (
            (raw * ii).sum() / raw.sum() * dx * row + (raw * jj).sum() / raw.sum() * dy * column
        )
        out = resampled[k].astype(np.float64)
        jj, ii = np.indices(out.shape)
        index = np.array([(out * ii).sum() / out.sum(), (out * jj).sum() / out.sum(), k])
        centre_out = np.asarray(image.origin) + direction @ (index * np.asarray(image.spacing))
        worst = max(worst, np.linalg.norm(centre_out - centre_in))
    assert worst < 0.1


def test_localizer_alone_is_not_a_volume():
    folder = shared_dicom("philips_exam/S1000")
    (info,) = sv.list_series(folder, progress=False)
    assert info.reason == "localizer (scout)"
    with pytest.raises(sv.DicomError, match="localizer"):
        sv.read_dicom(folder, progress=False)
