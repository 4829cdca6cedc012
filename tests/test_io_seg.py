"""Segmentation.save: DICOM SEG (read back with highdicom) and the other formats."""

from __future__ import annotations

import highdicom as hd
import numpy as np
import pydicom
import pytest

import spinevtk as sv
from spinevtk.io.dicom_seg import write_dicom_seg


@pytest.fixture(scope="module")
def source(tmp_path_factory, small_phantom):
    image, _ = small_phantom
    folder = tmp_path_factory.mktemp("source")
    files = sv.data.write_dicom_series(image, folder, shuffle_names=True, localizer=True)
    ct = sv.read_dicom(folder)
    return folder, files, ct, sv.segment_spine(ct, method="bone")


def _source_by_sop(files):
    return {str(ds.SOPInstanceUID): ds for ds in (pydicom.dcmread(f, stop_before_pixels=True) for f in files)}


def test_dicom_seg_holds_the_mask_on_the_source_slices(tmp_path, source):
    folder, files, ct, seg = source
    path = seg.save(tmp_path / "spine.dcm", source=folder)
    dcm = hd.seg.segread(path)
    meta = sv.get_metadata(ct)
    sources = _source_by_sop(files)
    any_source = next(iter(sources.values()))
    assert dcm.ReferencedSeriesSequence[0].SeriesInstanceUID == meta["SeriesInstanceUID"]
    assert dcm.FrameOfReferenceUID == any_source.FrameOfReferenceUID
    assert dcm.StudyInstanceUID == meta["StudyInstanceUID"]
    assert [s.SegmentLabel for s in dcm.SegmentSequence] == ["Spine"]
    mask = seg.array
    direction, spacing = np.asarray(ct.direction_matrix), np.asarray(ct.spacing)
    frames = dcm.pixel_array.reshape(-1, *mask.shape[1:])
    assert len(frames) == int(
        np.count_nonzero(mask.reshape(len(mask), -1).any(axis=1))
    )  # empty frames omitted
    for index, item in enumerate(dcm.PerFrameFunctionalGroupsSequence):
        referenced = item.DerivationImageSequence[0].SourceImageSequence[0].ReferencedSOPInstanceUID
        slice_ds = sources[referenced]
        position = np.asarray(item.PlanePositionSequence[0].ImagePositionPatient, float)
        np.testing.assert_allclose(position, np.asarray(slice_ds.ImagePositionPatient, float), atol=1e-4)
        k = int(round((position - np.asarray(ct.origin)) @ direction[:, 2] / spacing[2]))
        np.testing.assert_array_equal(frames[index], mask[k])
    # the voxels, through highdicom's own reading by source instance
    order = sorted(
        sources, key=lambda uid: np.asarray(sources[uid].ImagePositionPatient, float) @ direction[:, 2]
    )
    volume = dcm.get_pixels_by_source_instance(
        order, segment_numbers=[1], assert_missing_frames_are_empty=True
    )
    np.testing.assert_array_equal(volume[..., 0], mask)
    assert int(volume.sum()) == seg.voxels > 0


def test_a_level_map_becomes_one_named_segment_per_level(tmp_path, source):
    folder, files, ct, seg = source
    levels = seg.array.astype(np.uint8).copy()
    nz = len(levels)
    levels[: nz // 3] *= 3
    levels[nz // 3 : 2 * nz // 3] *= 7
    label = ct.copy(deep=False)
    label.point_data["levels"] = levels.ravel()
    label.set_active_scalars("levels")
    path = write_dicom_seg(label, tmp_path / "levels.dcm", source=folder, names={1: "L3", 3: "L1", 7: "L2"})
    dcm = hd.seg.segread(path)
    assert [s.SegmentLabel for s in dcm.SegmentSequence] == [
        "L3",
        "L1",
        "L2",
    ]  # segments 1..3: values 1, 3, 7
    colours = {tuple(s.RecommendedDisplayCIELabValue) for s in dcm.SegmentSequence}
    assert len(colours) == 3
    sources = _source_by_sop(files)
    direction = np.asarray(ct.direction_matrix)
    order = sorted(
        sources, key=lambda uid: np.asarray(sources[uid].ImagePositionPatient, float) @ direction[:, 2]
    )
    for number, value in enumerate([1, 3, 7], start=1):
        volume = dcm.get_pixels_by_source_instance(order, segment_numbers=[number])
        np.testing.assert_array_equal(volume[..., 0], (levels == value).astype(np.uint8))


def test_other_extensions_go_to_write_image(tmp_path, source):
    _, _, ct, seg = source
    seg.save(tmp_path / "spine.nrrd")
    back = sv.read_image(tmp_path / "spine.nrrd")
    np.testing.assert_array_equal(back.active_scalars, seg.mask.active_scalars)
    np.testing.assert_allclose(back.origin, ct.origin, atol=1e-9)


def test_dicom_seg_errors_say_what_is_missing(tmp_path, source, small_phantom):
    folder, _, ct, seg = source
    with pytest.raises(sv.FormatError, match="pass source= the DICOM folder"):
        seg.save(tmp_path / "a.dcm")
    moved = ct.copy(deep=True)
    moved.origin = tuple(np.asarray(ct.origin) + [0.0, 0.0, 1.5])  # half a slice off the source grid
    moved.point_data["mask"] = seg.mask.active_scalars
    moved.set_active_scalars("mask")
    with pytest.raises(sv.FormatError, match="no source slice at the mask's slice 0") as caught:
        write_dicom_seg(moved, tmp_path / "b.dcm", source=folder)
    assert "\n" not in str(caught.value)
    empty = seg.mask.copy(deep=True)
    empty.point_data["mask"] = np.zeros(empty.n_points, np.uint8)
    with pytest.raises(sv.FormatError, match="the mask is empty"):
        write_dicom_seg(empty, tmp_path / "c.dcm", source=folder)
    assert not list(tmp_path.iterdir())
