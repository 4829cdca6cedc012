"""Interchange on the real CT in ../shared (skipped when absent): NIfTI of real series against
SimpleITK, a DICOM SEG of the real abdomen CT's reference levels, and a tilted Philips series kept
on its sheared grid."""

from __future__ import annotations

import warnings
from pathlib import Path

import highdicom as hd
import nibabel as nib
import numpy as np
import pytest
import SimpleITK as sitk
from conftest import shared_dicom

import spinevtk as sv
from spinevtk.io.dicom_seg import write_dicom_seg

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real" / "ts_abdomen"


def _world(image, ijk):
    return (
        np.asarray(image.origin)
        + (np.asarray(ijk, float) * image.spacing) @ np.asarray(image.direction_matrix).T
    )


def _corners(image):
    nx, ny, nz = image.dimensions
    return np.array([[i, j, k] for i in (0, nx - 1) for j in (0, ny - 1) for k in (0, nz - 1)], float)


def _quiet(call, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return call(*args, **kwargs)


def test_a_real_series_as_nifti_agrees_with_simpleitk_both_ways(tmp_path):
    folder = shared_dicom("philips_exam/S2010")
    image = _quiet(sv.read_dicom, folder, progress=False)
    sv.write_image(image, tmp_path / "ours.nii.gz")
    theirs = sitk.ReadImage(str(tmp_path / "ours.nii.gz"))
    corners = _corners(image)
    itk = np.array([theirs.TransformContinuousIndexToPhysicalPoint(list(p)) for p in corners])
    np.testing.assert_allclose(itk, _world(image, corners), atol=1e-4)
    nx, ny, nz = image.dimensions
    np.testing.assert_array_equal(
        sitk.GetArrayFromImage(theirs), np.asarray(image.active_scalars).reshape(nz, ny, nx)
    )
    # SimpleITK's own conversion of the series reads back onto read_dicom's grid and values
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(sitk.ImageSeriesReader.GetGDCMSeriesFileNames(str(folder)))
    sitk.WriteImage(reader.Execute(), str(tmp_path / "itk.nii.gz"))
    back = sv.read_image(tmp_path / "itk.nii.gz")
    np.testing.assert_allclose(_world(back, corners), _world(image, corners), atol=1e-4)
    np.testing.assert_array_equal(back.active_scalars, image.active_scalars)


def test_the_real_abdomen_levels_as_dicom_seg(tmp_path):
    if not REAL.exists():
        pytest.skip(f"{REAL} is absent (the real CT with its reference lives in ../shared)")
    ct = _quiet(sv.read_dicom, REAL / "dicom", progress=False)
    reference = np.load(REAL / "reference_spine.npz", allow_pickle=True)
    labels = reference["labels"]
    names = (
        reference["names"].item() if reference["names"].shape == () else dict(enumerate(reference["names"]))
    )
    levels = ct.copy(deep=False)
    levels.point_data["levels"] = labels.ravel()
    levels.set_active_scalars("levels")
    path = write_dicom_seg(
        levels,
        tmp_path / "levels.dcm",
        source=REAL / "dicom",
        names={int(k): str(v) for k, v in names.items()},
    )
    dcm = hd.seg.segread(path)
    present = [int(v) for v in np.unique(labels) if v > 0]
    assert [s.SegmentLabel for s in dcm.SegmentSequence] == [str(names[v]) for v in present]
    assert dcm.ReferencedSeriesSequence[0].SeriesInstanceUID == sv.get_metadata(ct)["SeriesInstanceUID"]
    uids = {}
    for item in dcm.PerFrameFunctionalGroupsSequence:
        uid = item.DerivationImageSequence[0].SourceImageSequence[0].ReferencedSOPInstanceUID
        uids[uid] = np.asarray(item.PlanePositionSequence[0].ImagePositionPatient, float)
    normal = np.asarray(ct.direction_matrix)[:, 2]
    order = sorted(uids, key=lambda uid: uids[uid] @ normal)
    first = int(round((uids[order[0]] - np.asarray(ct.origin)) @ normal / ct.spacing[2]))
    for number, value in enumerate(present, start=1):
        volume = dcm.get_pixels_by_source_instance(order, segment_numbers=[number])[..., 0]
        np.testing.assert_array_equal(
            volume, labels[first : first + len(order)] == value, err_msg=str(names[value])
        )


def test_the_spinevtk_segment_command_on_the_real_ct(tmp_path, capsys):
    if not REAL.exists():
        pytest.skip(f"{REAL} is absent")
    import pyvista as pv

    from spinevtk.cli import main

    assert (
        main(
            [
                "segment",
                str(REAL / "dicom"),
                "-o",
                str(tmp_path / "spine.nii.gz"),
                "--mesh",
                str(tmp_path / "spine.stl"),
            ]
        )
        == 0
    )
    mask = sv.read_image(tmp_path / "spine.nii.gz")
    truth = np.load(REAL / "reference_spine.npz")["labels"] > 0
    assert sv.dice(mask, truth.ravel()) > 0.8
    # nibabel puts the mask's centre where spinevtk has it, in RAS
    loaded = nib.load(tmp_path / "spine.nii.gz")
    ras = nib.affines.apply_affine(loaded.affine, np.argwhere(np.asanyarray(loaded.dataobj) > 0).mean(axis=0))
    nx, ny, nz = mask.dimensions
    k, j, i = np.nonzero(np.asarray(mask.active_scalars).reshape(nz, ny, nx))
    lps = _world(mask, [[i.mean(), j.mean(), k.mean()]])[0]
    np.testing.assert_allclose(ras, lps * [-1, -1, 1], atol=1e-3)
    surface = pv.read(tmp_path / "spine.stl")
    bounds = np.asarray(surface.bounds).reshape(3, 2)
    low, high = _world(mask, _corners(mask)).min(axis=0) - 1.5, _world(mask, _corners(mask)).max(axis=0) + 1.5
    assert np.all(bounds[:, 0] >= low) and np.all(bounds[:, 1] <= high)


@pytest.mark.filterwarnings("ignore:The string:UserWarning")  # highdicom on the phantom's PatientName "HEAD"
def test_a_tilted_series_on_its_sheared_grid(tmp_path):
    folder = shared_dicom("philips_tilt")
    series = sv.list_series(folder, progress=False)
    index = next(i for i, s in enumerate(series) if s.is_volume and s.n_images > 1)
    sheared = _quiet(sv.read_dicom, folder, series=index, tilt="shear", progress=False)
    for extension in (".nii.gz", ".nrrd", ".mha"):
        sv.write_image(sheared, tmp_path / f"tilt{extension}")
        back = sv.read_image(tmp_path / f"tilt{extension}")
        corners = _corners(sheared)
        np.testing.assert_allclose(
            _world(back, corners), _world(sheared, corners), atol=1e-4, err_msg=extension
        )
        np.testing.assert_array_equal(back.active_scalars, sheared.active_scalars)
    # the sheared grid is the source slices' grid: a DICOM SEG can reference every slice
    bone = sheared.copy(deep=False)
    bone.point_data["mask"] = (np.asarray(sheared.active_scalars) > 300).astype(np.uint8)
    bone.set_active_scalars("mask")
    dcm = hd.seg.segread(write_dicom_seg(bone, tmp_path / "bone.dcm", source=folder))
    assert len(dcm.PerFrameFunctionalGroupsSequence) == sheared.dimensions[2]
    # the default read resamples the tilt away: no source slice lies on that grid, and it says so
    resampled = _quiet(sv.read_dicom, folder, series=index, progress=False)
    bone_r = resampled.copy(deep=False)
    bone_r.point_data["mask"] = (np.asarray(resampled.active_scalars) > 300).astype(np.uint8)
    bone_r.set_active_scalars("mask")
    with pytest.raises(sv.FormatError, match="lies on the mask's grid"):
        write_dicom_seg(bone_r, tmp_path / "r.dcm", source=folder)
