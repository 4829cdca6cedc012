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
    unknown = sv.segment_spine(
        ct.translate((0.0, 0.0, 0.25), inplace=False), method="bone"
    )  # a grid never read
    with pytest.raises(sv.FormatError, match="pass source= the DICOM folder") as caught:
        unknown.save(tmp_path / "a.dcm")
    assert "sv.read_dicom" in str(caught.value) and "no volume read by read_dicom" in str(caught.value)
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


def _referenced(path) -> tuple[str, list[str]]:
    dcm = hd.seg.segread(path)
    sops = [
        item.DerivationImageSequence[0].SourceImageSequence[0].ReferencedSOPInstanceUID
        for item in dcm.PerFrameFunctionalGroupsSequence
    ]
    return dcm.ReferencedSeriesSequence[0].SeriesInstanceUID, sops


def test_save_without_source_uses_the_files_read_dicom_recorded(tmp_path):
    from spinevtk.segment.levels.result import VertebraLevels

    image, _ = sv.data.spine_phantom(shape=(9, 40, 44), seed=11)  # a grid no other test reads
    folder = tmp_path / "exam"
    files = sv.data.write_dicom_series(image, folder, localizer=True)
    ct = sv.read_dicom(folder, progress=False)
    recorded = sv.get_metadata(ct)["source_paths"]
    assert sorted(recorded) == sorted(str(f.resolve()) for f in files) and len(recorded) == 9
    seg = sv.segment_spine(ct, method="bone")
    assert not seg.mask.field_data.keys()  # the mask itself carries nothing: found by its grid
    assert _referenced(seg.save(tmp_path / "found.dcm")) == _referenced(
        seg.save(tmp_path / "given.dcm", source=folder)
    )
    series_uid, sops = _referenced(tmp_path / "found.dcm")
    assert series_uid == sv.get_metadata(ct)["SeriesInstanceUID"] and len(sops) > 0

    labels = np.zeros(seg.array.shape, np.uint8)
    labels[3:5] = 1
    labels[5:7] = 2
    label_image = seg.mask.copy(deep=True)
    label_image.point_data["levels"] = labels.ravel()
    label_image.set_active_scalars("levels")
    levels = VertebraLevels(image=label_image, names={1: "L2", 2: "L1"})
    path = levels.save(tmp_path / "levels.dcm")
    dcm = hd.seg.segread(path)
    assert [s.SegmentLabel for s in dcm.SegmentSequence] == ["L2", "L1"]
    assert _referenced(path)[0] == series_uid and len(_referenced(path)[1]) == 4

    # a second series on the same grid, read too: never guessed between, both ways named
    other = tmp_path / "again"
    sv.data.write_dicom_series(image, other, seed=12)
    sv.read_dicom(other, progress=False)
    with pytest.raises(
        sv.FormatError, match="2 series read in this process lie on the image's grid"
    ) as caught:
        seg.save(tmp_path / "ambiguous.dcm")
    assert "pass source=" in str(caught.value) and "sv.get_metadata(img)['source_paths']" in str(caught.value)
    assert not (tmp_path / "ambiguous.dcm").exists()
    assert _referenced(seg.save(tmp_path / "given2.dcm", source=folder))[0] == series_uid
