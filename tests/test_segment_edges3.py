"""The last tuned constants of segment/levels at their edges (issue 29): the unnamed levels' label
values, the atlas (its joints' plane, the dens, the size checks), the disc rhythm's close and tall
levels, and the ribs (touch, thickness, edge, head, volume, section, reach and the cut sides).

Each constant is tried just inside its range, where the documented behaviour must hold, and just
outside it, where it must not, on small synthetic arrays passed to the module-level functions
themselves.
"""

from __future__ import annotations

import numpy as np
import pytest

import spinevtk.segment.levels as levels_module
from spinevtk.segment import spine as spine_module
from spinevtk.segment._input import _Volume
from spinevtk.segment.levels import _label_values, _leave_ribs_out, _regular, _sacral_levels, anchors, atlas
from spinevtk.segment.levels.anchors import rib_sides
from spinevtk.segment.levels.atlas import atlas_anchor, atlas_plane, sized_like_atlas, split_atlas
from spinevtk.segment.levels.discs import Disc
from spinevtk.segment.spine.frame import _working_frame

# label values ------------------------------------------------------------------------------------


def test_unnamed_levels_beside_named_ones_are_numbered_from_101_down_the_column():
    """UNNAMED_BASE = 100: beside a named L5 (24), the two unnamed levels above it are 101 (the
    top) and 102; with no name at all they are 1, 2, 3 from the top."""
    assert levels_module.UNNAMED_BASE == 100
    assert _label_values({1: "L5", 2: None, 3: None}) == {1: 24, 3: 101, 2: 102}
    assert _label_values({1: None, 2: None, 3: None}) == {3: 1, 2: 2, 1: 3}


# the atlas -------------------------------------------------------------------------------------


def _atlas_hu(plane, dark=40.0, centre_mm=16.0, shape=(60, 30, 60), half=5):
    """Bone of 400 HU with, in slice ``plane``, two patches ``dark`` HU darker (11 x 11 voxels)
    centred ``centre_mm`` to each side of the axis (row 15, column 30; 1 mm voxels)."""
    hu = np.full(shape, 400.0)
    for side in (-1, 1):
        c = 30 + side * int(round(centre_mm))
        hu[plane, 15 - half : 15 + half + 1, c - half : c + half + 1] = 400.0 - dark
    axis = np.tile([15.0, 30.0], (shape[0], 1))
    return hu, axis


@pytest.mark.parametrize("below_mm, found", [(8, True), (7, False), (28, True), (29, False)])
def test_the_atlanto_axial_joints_are_looked_for_8_to_28_mm_below_the_columns_top(below_mm, found):
    """ATLAS_MM = (8, 28), both ends included: joints that far below the column's top (slice 50)
    are found at their slice; a millimetre nearer or farther, none is."""
    assert atlas.ATLAS_MM == (8.0, 28.0)
    hu, axis = _atlas_hu(50 - below_mm)
    plane = atlas_plane(hu, axis, 50, (1.0, 1.0, 1.0))
    assert plane == (50 - below_mm if found else None)


@pytest.mark.parametrize("dark, found", [(40.0, True), (39.0, False)])
def test_each_atlanto_axial_joint_is_40_hu_darker_than_the_bone_beside_it(dark, found):
    """ATLAS_VALLEY_HU = 40: joints 40 HU darker than the bone above and below are found, 39 HU
    darker are not."""
    assert atlas.ATLAS_VALLEY_HU == 40.0
    hu, axis = _atlas_hu(35, dark=dark)
    assert atlas_plane(hu, axis, 50, (1.0, 1.0, 1.0)) == (35 if found else None)


@pytest.mark.parametrize("centre_mm, found", [(16.0, True), (17.0, False), (15.0, False)])
def test_the_lateral_masses_are_looked_for_16_mm_to_each_side_of_the_axis(centre_mm, found):
    """LATERAL_MASS_MM = 16: a 5 mm disk 16 mm to each side lies wholly on joints centred there
    (40 HU dark: found); joints centred a millimetre off leave part of the disk on bone."""
    assert atlas.LATERAL_MASS_MM == 16.0
    hu, axis = _atlas_hu(35, centre_mm=centre_mm)
    assert atlas_plane(hu, axis, 50, (1.0, 1.0, 1.0)) == (35 if found else None)


def test_the_dens_is_6_mm_around_the_axis_up_to_16_mm_above_the_joints():
    """DENS_RADIUS_MM = 6, DENS_HEIGHT_MM = 16, both ends included: above the plane (slice 10)
    a voxel 6 mm from the axis stays with C2 (1), one sqrt(37) mm away goes to C1 (2); on the
    axis, slice 26 (16 mm above) is the dens' and slice 27 is C1's; the plane itself stays C2."""
    assert atlas.DENS_RADIUS_MM == 6.0
    assert atlas.DENS_HEIGHT_MM == 16.0
    labels = np.ones((40, 21, 21), np.int16)
    axis = np.tile([10.0, 10.0], (40, 1))
    out, count, c1 = split_atlas(labels, 1, 1, 10, axis, (1.0, 1.0, 1.0))
    assert (count, c1) == (2, 2)
    assert out[15, 10, 16] == 1  # 6 mm to the side
    assert out[15, 11, 16] == 2  # sqrt(37) mm
    assert out[26, 10, 10] == 1
    assert out[27, 10, 10] == 2
    assert out[10, 0, 0] == 1


def _sized(c1, c2, below=(10, 10, 10, 10)):
    """A label map holding levels 1.. below with the given voxel counts, then C2 and C1 on top."""
    sizes = [*below, c2, c1]
    labels = np.concatenate([np.full(n, k, np.int16) for k, n in enumerate(sizes, start=1)])
    return labels, list(range(1, len(sizes) + 1))


@pytest.mark.parametrize("c1, c2, sized", [(17, 19, True), (18, 19, False), (17, 20, False)])
def test_c1_and_c2_hold_at_most_1_7_and_1_9_times_the_levels_below(c1, c2, sized):
    """C1_VOLUME = 1.7, C2_VOLUME = 1.9 (of the median of the four levels below, 10 voxels):
    C1 of 17 and C2 of 19 voxels are the atlas and axis; a voxel more in either, not."""
    assert (atlas.C1_VOLUME, atlas.C2_VOLUME) == (1.7, 1.9)
    labels, present = _sized(c1, c2)
    top, c1_level = present[-2], present[-1]
    assert sized_like_atlas(labels, present, (c1_level, top), (atlas.C1_VOLUME, atlas.C2_VOLUME)) is sized


@pytest.mark.parametrize("merged, sized", [(30, True), (31, False)])
def test_c1_and_c2_as_one_level_hold_at_most_3_times_the_levels_below(merged, sized):
    """C1_C2_VOLUME = 3: one level of 30 voxels over four of 10 is C1 with C2; of 31, not."""
    assert atlas.C1_C2_VOLUME == 3.0
    sizes = [10, 12, 8, 10, merged]  # median of the four below: 10
    labels = np.concatenate([np.full(n, k, np.int16) for k, n in enumerate(sizes, start=1)])
    assert sized_like_atlas(labels, [1, 2, 3, 4, 5], (5,), (atlas.C1_C2_VOLUME,)) is sized


def test_the_atlas_size_needs_two_levels_below_it():
    """With one level below, nothing is sized like the atlas (no median to compare with)."""
    labels = np.array([1] * 10 + [2] * 10, np.int16)
    assert sized_like_atlas(labels, [1, 2], (2,), (3.0,)) is False
    labels = np.array([1] * 10 + [2] * 10 + [3] * 10, np.int16)
    assert sized_like_atlas(labels, [1, 2, 3], (3,), (3.0,)) is True


@pytest.mark.parametrize("sz, anchor", [(2.0, "C1"), (2.1, "C2")])
def test_c1_is_split_from_c2_only_on_slices_of_2_mm_or_thinner(sz, anchor):
    """ATLAS_SLICE_MM = 2: on 2 mm slices the joints (12 slices, 24 mm, below the top) split C1
    off the top level (a new level 5, the anchor "C1"); on 2.1 mm slices (the joints still in
    ATLAS_MM) the two stay one level, which anchors "C2"."""
    assert atlas.ATLAS_SLICE_MM == 2.0
    hu, axis = _atlas_hu(38)
    labels = np.zeros(hu.shape, np.int16)
    for k, (start, stop) in enumerate([(0, 9), (9, 18), (18, 27), (30, 51)], start=1):
        labels[start:stop, 10:21, 25:36] = k  # levels 1-3 below, 4 (C1 and C2) up to the top
    spacing = (sz, 1.0, 1.0)
    out, count, found = atlas_anchor(hu, labels, 4, [1, 2, 3, 4], axis, 50, spacing)
    if anchor == "C1":
        assert (count, found) == (5, ("C1", 5))
        assert np.count_nonzero(out == 5) > 0
    else:
        assert (count, found) == (4, ("C2", 4))
        assert np.count_nonzero(out == 5) == 0


# the disc rhythm -------------------------------------------------------------------------------


def _disc(z):
    return Disc(point=np.array([float(z), 10.0, 10.0]), normal=np.array([1.0, 0.0, 0.0]), depth=0.0, z=z)


@pytest.mark.parametrize("apart, kept", [(13, True), (12, False)])
def test_of_two_discs_nearer_than_0_65_times_the_median_gap_the_weaker_goes(apart, kept):
    """TOO_CLOSE = 0.65: discs 20 slices apart (median gap 20) and one more ``apart`` above the
    last: 13 slices (0.65 x 20) is a level, 12 is a hole in a body and the weaker disc goes."""
    assert levels_module.TOO_CLOSE == 0.65
    zs = [20, 40, 60, 80, 80 + apart]
    strength = {z: 1.0 for z in zs}
    strength[80 + apart] = 0.5
    mask = np.zeros((100, 21, 21), bool)
    mask[:, 8:13, 8:13] = True
    hu = np.full(mask.shape, 400.0)
    axis = np.tile([10.0, 10.0], (100, 1))
    found = _regular([_disc(z) for z in zs], strength, hu, mask, axis, 3.0, (1.0, 1.0, 1.0))
    assert [d.z for d in found] == (zs if kept else zs[:-1])


@pytest.mark.parametrize("top, added", [(90, False), (91, True)])
def test_a_level_over_1_5_times_the_median_gap_gets_its_darkest_plane_as_a_disc(top, added):
    """TOO_TALL = 1.5: discs at 20, 40, 60 (median gap 20) and the column's top at 90 (a level 30
    slices tall, 1.5 times) add nothing; with the top at 91 the dark plane at 75 is added."""
    assert levels_module.TOO_TALL == 1.5
    zs = [20, 40, 60]
    mask = np.zeros((100, 21, 21), bool)
    mask[: top + 1, 8:13, 8:13] = True
    hu = np.full(mask.shape, 400.0)
    hu[75] = 300.0
    axis = np.tile([10.0, 10.0], (100, 1))
    strength = {z: 1.0 for z in zs}
    found = _regular([_disc(z) for z in zs], strength, hu, mask, axis, 3.0, (1.0, 1.0, 1.0))
    assert [d.z for d in found] == (zs + [75] if added else zs)


@pytest.mark.parametrize("sacrum_below, added", [(True, False), (False, True)])
def test_the_lowest_level_gets_the_rhythms_disc_where_no_sacrum_is_in_view(sacrum_below, added):
    """Discs at 40, 60, 80 (median gap 20) over a column from slice 0: the lowest level is 40
    slices tall. Where the sacroiliac joints are in view it may be the sacrum and is left; where
    they are not, the scan's bottom cuts it and the dark plane at 20 is added."""
    zs = [40, 60, 80]
    mask = np.zeros((100, 21, 21), bool)
    mask[:, 8:13, 8:13] = True
    hu = np.full(mask.shape, 400.0)
    hu[20] = 300.0
    axis = np.tile([10.0, 10.0], (100, 1))
    strength = {z: 1.0 for z in zs}
    found = _regular([_disc(z) for z in zs], strength, hu, mask, axis, 3.0, (1.0, 1.0, 1.0), sacrum_below)
    assert [d.z for d in found] == ([20] + zs if added else zs)


def test_a_level_touching_the_iliac_bones_only_below_its_lower_disc_is_not_sacral():
    """Level 2's processes hang below its lower disc (slice 20) beside the iliac crests: its
    contact there (slices 15-18) makes it no sacral level; without the discs it would be one."""
    labels = np.zeros((40, 10, 10), np.int16)
    labels[:20, :, :5] = 1
    labels[20:, :, :] = 2
    labels[15:20, :, 5:] = 2
    contact = np.zeros(labels.shape, bool)
    contact[5:19] = True
    assert _sacral_levels(labels, 2, contact) == [1, 2]
    assert _sacral_levels(labels, 2, contact, [_disc(20)]) == [1]


def test_a_thoracic_level_keeps_no_voxel_beyond_40_mm_to_the_side():
    """RIB_BEARING_HALF_WIDTH_MM = 40: a named thoracic level's voxels more than 40 mm from the
    axis (column 50, 1 mm voxels) are a rib the mask took in; an unnamed level keeps them."""
    assert levels_module.RIB_BEARING_HALF_WIDTH_MM == 40.0
    labels = np.ones((3, 2, 101), np.int16)
    axis = np.tile([1.0, 50.0], (3, 1))
    _leave_ribs_out(labels, [], axis, (1.0, 1.0, 1.0))
    assert (labels == 1).all()
    _leave_ribs_out(labels, [1], axis, (1.0, 1.0, 1.0))
    rib = labels[0, 0] == levels_module.RIB_IN_MASK
    assert np.flatnonzero(~rib).tolist() == list(range(10, 91))


# the ribs --------------------------------------------------------------------------------------


def _rib_scene(nz=20, ny=24, nx=130):
    """A level (1) over all ``nz`` slices, rows 4-8 and columns 62-66 around the axis (row 6,
    column 64), no other bone yet; 1 mm voxels unless told."""
    levels = np.zeros((nz, ny, nx), np.int16)
    levels[:, 4:9, 62:67] = 1
    return levels, np.zeros(levels.shape, bool), np.tile([6.0, 64.0], (nz, 1))


def _sides(levels, other, axis, spacing=(1.0, 1.0, 1.0)):
    return rib_sides(levels, 1, other, axis, spacing, np.zeros_like(other))[1]


@pytest.mark.parametrize("reach, sides", [(60, {"left"}), (59, set())])
def test_a_rib_reaches_60_mm_to_its_side_of_the_axis(reach, sides):
    """RIB_REACH_MM = 60: a rod from the level to 60 mm left of the axis is a rib on the left;
    one reaching 59 mm is none (its head in view, uncut: it is not a cut rib either)."""
    assert anchors.RIB_REACH_MM == 60.0
    levels, other, axis = _rib_scene()
    other[8:11, 5:8, 67 : 64 + reach + 1] = True
    assert _sides(levels, other, axis) == sides


@pytest.mark.parametrize("reach, sides", [(60, {"right"}), (59, set())])
def test_a_rib_on_the_right_reaches_60_mm_too(reach, sides):
    """The same on the right (columns below the axis')."""
    levels, other, axis = _rib_scene()
    other[8:11, 5:8, 64 - reach : 62] = True
    assert _sides(levels, other, axis) == sides


@pytest.mark.parametrize("start, sides", [(70, {"left"}), (71, set())])
def test_a_rib_touches_its_level_within_4_5_mm(start, sides):
    """RIB_TOUCH_MM = 4.5 (4 voxels of 1 mm, diagonals included): a rib starting 4 columns past
    the level's last (66) touches it, one starting 5 columns past does not."""
    assert anchors.RIB_TOUCH_MM == 4.5
    levels, other, axis = _rib_scene()
    other[8:11, 5:8, start:125] = True
    assert _sides(levels, other, axis) == sides


@pytest.mark.parametrize("side, sides", [(17, {"left"}), (19, set())])
def test_no_part_of_a_rib_lies_over_9_mm_inside_it(side, sides):
    """RIB_HALF_MM = 9: a rib ending in a cube of 17 voxels (its centre 9 mm inside) is a rib;
    ending in one of 19 (10 mm inside) it is too thick (an iliac bone, a femoral head)."""
    assert anchors.RIB_HALF_MM == 9.0
    levels, other, axis = _rib_scene(nz=30)
    other[8:11, 5:8, 67:125] = True
    other[2 : 2 + side, 2 : 2 + side, 100 : 100 + side] = True
    assert _sides(levels, other, axis) == sides


@pytest.mark.parametrize("z, sides", [(15, {"left"}), (16, set())])
def test_contacts_within_4_5_mm_of_the_scans_last_slice_do_not_count(z, sides):
    """RIB_EDGE_MM = 4.5 (4 slices of 1 mm): of 20 slices, a rib in slice 15 counts, one in slice
    16 (within 4 slices of the last, 19) rides on the level below and does not."""
    assert anchors.RIB_EDGE_MM == 4.5
    levels, other, axis = _rib_scene()
    other[z, 5:8, 67:125] = True
    assert _sides(levels, other, axis) == sides


@pytest.mark.parametrize("head, sides", [(19, {"left"}), (20, set())])
def test_a_ribs_head_lies_up_to_10_mm_above_its_vertebra(head, sides):
    """RIB_HEAD_MM = 10: a level in slices 0-9 and a rib touching it in slices 6-8 whose highest
    voxel (a strut far out) is in slice 19 (10 mm above the level's top) is its rib; with the
    head in slice 20 the rib belongs to the vertebra above."""
    assert anchors.RIB_HEAD_MM == 10.0
    levels, other, axis = _rib_scene(nz=30)
    levels[10:] = 0
    other[6:9, 5:8, 67:125] = True
    other[6 : head + 1, 5:8, 120:123] = True
    assert _sides(levels, other, axis) == sides


@pytest.mark.parametrize("extra, sides", [(22, {"left"}), (23, set())])
def test_a_rib_holds_at_most_60_ml(extra, sides):
    """RIB_ML = 60, on 3 mm voxels (27 mm3): a wall of 2,200 voxels and 22 more (59.99 mL) is a
    rib; with 23 more (60.02 mL) it is an iliac bone. (The wall is 9 mm thick inside and crosses
    a slice in 900 mm2: at both other edges, inside.)"""
    assert anchors.RIB_ML == 60.0
    levels, other, axis = _rib_wall(30, 50, (5, 27), 20, extra)
    assert np.count_nonzero(other) == 2200 + extra
    assert _sides(levels, other, axis, (3.0, 3.0, 3.0)) == sides


def _rib_wall(nz, nx, slices, length, extra):
    """A level (one column of voxels 4-8 rows deep) and a wall of other bone beside it, 5 rows
    deep and ``length`` columns long in ``slices`` (first, stop), with ``extra`` voxels of the
    same wall in the slice above."""
    levels = np.zeros((nz, 12, nx), np.int16)
    levels[:, 4:9, 24:27] = 1
    axis = np.tile([6.0, 25.0], (nz, 1))
    other = np.zeros(levels.shape, bool)
    other[slices[0] : slices[1], 2:7, 27 : 27 + length] = True
    wall = np.zeros((12, nx), bool)
    wall[2:7, 27 : 27 + length] = True
    rows, columns = np.nonzero(wall)
    other[slices[1]][rows[:extra], columns[:extra]] = True
    return levels, other, axis


@pytest.mark.parametrize("extra, sides", [(0, {"left"}), (1, set())])
def test_a_rib_crosses_an_axial_slice_in_at_most_900_mm2(extra, sides):
    """RIB_SECTION_MM2 = 900: a plate of 15 x 60 voxels in one slice is a rib; a voxel more and
    it is an iliac wing."""
    assert anchors.RIB_SECTION_MM2 == 900.0
    levels, other, axis = _rib_scene()
    other[10, 2:17, 67:127] = True
    other[10, 17, 67 : 67 + extra] = True
    assert _sides(levels, other, axis) == sides


@pytest.mark.parametrize("first, sides", [(0, {"left cut"}), (1, set())])
def test_a_short_rib_cut_by_the_scans_first_slice_with_its_head_here_is_a_left_cut(first, sides):
    """A rib reaching 30 mm in slices 0-6 (its head, slice 6, on the level; the scan's first
    slice cuts it) is a "left cut" rib; starting in slice 1 it is whole and too short: none."""
    levels, other, axis = _rib_scene()
    other[first:7, 5:8, 67:95] = True
    assert _sides(levels, other, axis) == sides


def test_a_short_rib_cut_by_the_scans_first_slice_on_the_right_is_a_right_cut():
    levels, other, axis = _rib_scene()
    other[0:7, 5:8, 34:62] = True
    assert _sides(levels, other, axis) == {"right cut"}


@pytest.mark.parametrize("last, reach, sides", [(19, 60, {"cut"}), (19, 59, set()), (18, 60, {"left"})])
def test_a_rib_cut_by_the_scans_last_slice_reaching_60_mm_is_cut(last, reach, sides):
    """A piece in slices 13-19 of 20 (cut by the top: its head not in view) reaching 60 mm is a
    "cut" rib (the level is not known to be free); reaching 59 mm it is nothing; ending in slice
    18 (its head in view) it is a whole rib on the left."""
    levels, other, axis = _rib_scene()
    other[13 : last + 1, 5:8, 67 : 64 + reach + 1] = True
    assert _sides(levels, other, axis) == sides


# the disc candidates ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "ring, dark, kept",
    [
        (0.69, 20.0, True),  # open enough, dark enough
        (0.70, 79.0, False),  # ringed by bone, not dark enough to be a disc all the same
        (0.70, 80.0, True),  # ringed, but a strong valley: uncinate processes, rib heads
        (0.95, 80.0, True),
        (0.50, 19.5, False),  # open, too shallow a valley
        (0.95, 19.5, False),
    ],
)
def test_a_disc_candidate_ringed_by_bone_needs_a_strong_valley(monkeypatch, ring, dark, kept):
    """ENCLOSED_MAX = 0.7, STRONG_VALLEY_HU = 80, VALLEY_MIN_HU = 20: a candidate meeting bone on
    under 0.7 of its rays is a disc from a 20 HU valley on; on 0.7 or more, only from 80 HU. The
    chain's one candidate (slice 30 of a 60-slice column) and its ring and valley are given,
    the rest of :func:`_levels_in_box` runs on the column."""
    assert (levels_module.ENCLOSED_MAX, levels_module.STRONG_VALLEY_HU) == (0.7, 80.0)
    assert levels_module.VALLEY_MIN_HU == 20.0
    disc = _disc(30)
    monkeypatch.setattr(levels_module, "disc_chain", lambda *args: [disc])
    monkeypatch.setattr(levels_module, "enclosed", lambda *args, **kw: ring)
    monkeypatch.setattr(levels_module, "valley", lambda *args, **kw: dark)
    mask = np.zeros((60, 21, 21), bool)
    mask[:, 7:14, 7:14] = True
    hu = np.where(mask, 400.0, 0.0)
    labels, names, info = levels_module._levels_in_box(hu, mask, (1.0, 1.0, 1.0))
    assert info["discs"] == ([disc] if kept else [])
    assert len(names) == (2 if kept else 1)


@pytest.mark.parametrize("extra, sides", [(100, {"left"}), (101, set())])
def test_a_rib_of_exactly_60_ml_is_still_a_rib(extra, sides):
    """RIB_ML = 60 is included: on voxels of 3.75 x 2 x 2 mm (15 mm3) a wall of 3,900 voxels
    and 100 more holds 60.000 mL and is a rib; a voxel more and it is not."""
    levels, other, axis = _rib_wall(32, 70, (3, 29), 30, extra)
    assert np.count_nonzero(other) == 3900 + extra
    assert _sides(levels, other, axis, (3.75, 2.0, 2.0)) == sides


def _box(monkeypatch, disc_zs, nz=60, sz=1.0, skull=False, contact_slices=None):
    """:func:`_levels_in_box` on a column of ``nz`` slices with the disc chain's candidates at
    ``disc_zs`` (open, 50 HU dark), ``skull`` above it or not, and the sacroiliac contact (both
    sides of the column) in ``contact_slices``; returns its result and the ``highest`` slice the
    contact was looked for up to (None where it was not looked for)."""
    chain = [_disc(z) for z in disc_zs]
    looked = {}

    def contact(mask, other, axis, spacing, highest=None):
        looked["highest"] = highest
        out = np.zeros(mask.shape, bool)
        if contact_slices is not None:
            out[contact_slices] = mask[contact_slices]
        return out

    monkeypatch.setattr(levels_module, "disc_chain", lambda *args: chain)
    monkeypatch.setattr(levels_module, "enclosed", lambda *args, **kw: 0.0)
    monkeypatch.setattr(levels_module, "valley", lambda *args, **kw: 50.0)
    monkeypatch.setattr(levels_module, "skull_above", lambda *args: skull)
    monkeypatch.setattr(levels_module, "sacroiliac_contact", contact)
    mask = np.zeros((nz, 21, 21), bool)
    mask[:, 7:14, 7:14] = True
    hu = np.where(mask, 400.0, 0.0)
    return levels_module._levels_in_box(hu, mask, (sz, 1.0, 1.0)), looked.get("highest")


@pytest.mark.parametrize("contact_top, counts", [(15, True), (14, False)])
def test_a_sacrum_reaching_over_15_mm_above_its_joints_names_only_itself(monkeypatch, contact_top, counts):
    """SACRUM_REACH_MM = 15, SACRUM_ALONE = 0.7: a sacrum (the level below the disc at slice 30)
    whose joints reach slice 15 (15 mm below its top) anchors the count (the level above is L5);
    with the joints' top in slice 14 (16 mm) it holds L5 too: it is named "sacrum" with
    confidence 0.7 and nothing is counted from it."""
    assert (levels_module.SACRUM_REACH_MM, levels_module.SACRUM_ALONE) == (15.0, 0.7)
    (labels, names, info), _ = _box(monkeypatch, [30], contact_slices=slice(5, contact_top + 1))
    assert info["anchors"]["sacrum"] is True
    assert names[1] == "sacrum"
    if counts:
        assert names[2] == "L5"
        assert info["naming"][1]["confidence"] > levels_module.SACRUM_ALONE
    else:
        assert names[2] is None
        assert info["naming"][1] == {"anchor": "sacrum", "levels_away": 0, "confidence": 0.7}


def test_the_sacroiliac_joints_are_looked_for_up_to_130_mm_above_the_columns_bottom(monkeypatch):
    """SACRUM_SPAN_MM = 130: on 2 mm slices the contact is looked for up to 65 slices above the
    column's lowest (slice 0)."""
    assert levels_module.SACRUM_SPAN_MM == 130.0
    _, highest = _box(monkeypatch, [50], nz=100, sz=2.0)
    assert highest == 65


@pytest.mark.parametrize("slices, looked_for", [(46, True), (45, False)])
def test_under_a_skull_only_a_whole_spine_of_450_mm_has_its_sacrum_looked_for(
    monkeypatch, slices, looked_for
):
    """WHOLE_SPINE_MM = 450: under a skull, a column of 46 slices of 10 mm (450 mm from its
    lowest slice to its highest) may show the sacrum; one of 45 (440 mm) cannot."""
    assert levels_module.WHOLE_SPINE_MM == 450.0
    _, highest = _box(monkeypatch, [20], nz=slices, sz=10.0, skull=True)
    assert (highest is not None) is looked_for


@pytest.mark.parametrize("disc_z, kept", [(24, True), (25, False)])
def test_under_a_skull_no_disc_is_taken_within_34_mm_of_the_columns_top(monkeypatch, disc_z, kept):
    """C1_C2_ZONE_MM = 34: under a skull, of a column whose top is slice 59, a disc in slice 24
    (35 mm below) is kept and one in slice 25 (34 mm) is a dip between C1 and C2."""
    assert atlas.C1_C2_ZONE_MM == 34.0
    (_, _, info), _ = _box(monkeypatch, [disc_z], skull=True)
    assert [d.z for d in info["discs"]] == ([disc_z] if kept else [])


# the canal's top under a skull -----------------------------------------------------------------


@pytest.mark.parametrize("score, last", [(0.25, 16), (0.249, 15)])
@pytest.mark.parametrize("sz", [2.0, 2.5])
def test_under_a_skull_the_column_starts_9_mm_below_the_last_strong_canal_slice(monkeypatch, score, last, sz):
    """STRONG_CANAL = 0.25, SKULL_MARGIN_MM = 9: under a skull, on 2 mm and 2.5 mm working
    slices, the column's flood starts 4 slices (round(9 / 2) = 4, 8 mm; round(9 / 2.5) = 4,
    10 mm) below the last slice whose canal score is 0.25 or more (the canal's run ends at slice
    19, scoring 0.5 to slice 15, ``score`` at 16, 0.1 above). The canal, the skull and the
    column's flood are given; :func:`spine_mask` runs the rest (two spacings: on one, banker's
    rounding makes 8 mm and 7 mm the same 4 slices)."""
    assert (spine_module.STRONG_CANAL, spine_module.SKULL_MARGIN_MM) == (0.25, 9.0)
    nz = 24
    along = np.full(nz, 0.5)
    along[16] = score
    along[17:] = 0.1
    path = np.tile([8, 8], (nz, 1))
    seeds = {}

    def column_bone(work, centres, run, spacing, steps, beside_ilia, seed_top=None):
        seeds["top"] = seed_top
        empty = np.zeros(work.shape, bool)
        empty[run[0] : run[1] + 1, 6:11, 6:11] = True
        return empty, np.zeros(work.shape, bool), np.zeros(work.shape, bool), np.zeros(work.shape, bool)

    monkeypatch.setattr(spine_module, "_find_canal", lambda *args: (path, (0, 19), along))
    monkeypatch.setattr(spine_module, "canal_contrast", lambda *args: None)
    monkeypatch.setattr(spine_module, "skull_above", lambda *args: True)
    monkeypatch.setattr(spine_module, "_column_bone", column_bone)
    vol = _Volume(np.zeros((nz, 16, 16), np.float32), (2.0, 2.0, sz), (0.0, 0.0, 0.0), np.eye(3))
    steps = spine_module.Steps(follow_bone=False, refine=False)
    mask, confidence, notes = spine_module.spine_mask(vol, steps=steps)
    assert confidence["found"] is True
    assert seeds["top"] == last - 4


# the level map on the image's grid -------------------------------------------------------------


@pytest.mark.parametrize("end, filled", [(13, True), (14, False)])
def test_a_mask_voxel_within_6_mm_of_a_level_takes_it(end, filled):
    """FILL_MM = 6: a level in columns 0-4 of a bar of mask reaching column ``end`` (1 mm voxels,
    the working grid the image's) grows 3 voxels first (to column 7); column 13 is then 6 mm
    from it and takes the level, column 14 (7 mm) stays out of the level map."""
    assert levels_module.FILL_MM == 6.0
    frame = _working_frame(np.zeros((5, 5, 20), np.float32), (1.0, 1.0, 1.0), np.eye(3), 1.5)
    assert frame.factors == (1, 1, 1)
    ordinal = np.zeros((5, 5, 20), np.int16)
    ordinal[2, 2, 0:5] = 1
    mask = np.zeros((5, 5, 20), bool)
    mask[2, 2, 0 : end + 1] = True
    out = levels_module._to_image(ordinal, 1, frame, mask, (1.0, 1.0, 1.0))
    assert out[2, 2, : end + 1].tolist() == ([1] * (end + 1) if filled else [1] * end + [0])
    assert np.count_nonzero(out[~mask]) == 0


# the crop around the mask ----------------------------------------------------------------------


def test_the_image_is_cropped_48_mm_along_the_column_and_75_mm_across_it():
    """CROP_MM[0] = 48 along the patient's z and CROP_MM[2] = 75 on both in-plane axes (1 mm
    voxels: 48 + 1 and 75 + 1 voxels) around a one-voxel mask at (55, 80, 80)."""
    assert levels_module.CROP_MM == (48.0, 15.0, 75.0)
    mask = np.zeros((110, 160, 160), bool)
    mask[55, 80, 80] = True
    vol = _Volume(np.zeros(mask.shape, np.uint8), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), np.eye(3))
    assert levels_module._region(mask, vol) == (slice(6, 105), slice(4, 157), slice(4, 157))


def test_the_working_box_is_48_mm_above_and_below_15_mm_behind_and_75_mm_beside_the_mask(monkeypatch):
    """On the working grid (1 mm here) the box around a one-voxel mask at (55, 20, 80) reaches
    48 slices, 15 rows and 75 columns each way (CROP_MM, superior, posterior, left)."""
    seen = {}

    def in_box(hu, mask, spacing):
        seen["shape"] = hu.shape
        return np.zeros(hu.shape, np.int16), {}, {"warnings": [], "anchors": {}, "discs": []}

    monkeypatch.setattr(levels_module, "_levels_in_box", in_box)
    mask = np.zeros((110, 40, 160), bool)
    mask[55, 20, 80] = True
    levels_module._levels(np.zeros(mask.shape, np.float32), mask, (1.0, 1.0, 1.0))
    assert seen["shape"] == (97, 31, 151)


def test_a_rib_counts_for_the_level_it_touches_most():
    """Rib k touches vertebra k-1 too (its head's upper facet), far less than its own: the rib
    bears only the level it touches most."""
    levels, other, axis = _rib_scene(nz=30)
    levels[15:] = np.where(levels[15:] == 1, 2, 0)  # level 2 above level 1
    other[5:16, 5:8, 67:130] = True  # a rib beside level 1's slices, one slice into level 2's
    sides = rib_sides(levels, 2, other, axis, (1.0, 1.0, 1.0), np.zeros_like(other))
    assert sides[1] == {"left"} and sides[2] == set()


@pytest.mark.parametrize("reach_mm, held", [(45, {1}), (35, set())])
def test_a_rib_held_by_the_mask_is_seen_by_the_level_reaching_past_40_mm(reach_mm, held):
    """A rib on one side only, and the level's own voxels reaching past 40 mm on the other (the
    other first rib in the spine's mask): rib-bearing. A level reaching no farther is not (a
    transverse process: a cervical rib on C7 looks like that)."""
    from spinevtk.segment.levels.anchors import held_ribs

    levels, _, axis = _rib_scene()
    levels[8:12, 5:7, 64 - reach_mm : 62] = 1  # 1 mm voxels, towards the right of the axis
    assert held_ribs(levels, {1: {"left"}}, axis, (1.0, 1.0, 1.0), 40.0) == held
    assert held_ribs(levels, {1: {"left", "right"}}, axis, (1.0, 1.0, 1.0), 40.0) == set()


def test_a_rib_the_first_flood_gave_the_column_goes_at_its_joint():
    """A body and its ring around the canal, and a rib 6 mm thick running out of its side to 90 mm
    (3 mm voxels), in the column up to 60 mm: the second flood, from the core and from the rib
    beyond, meets the column's at the joint line (a ridge of the black top-hat), so it takes the
    rib's part in the column off it and keeps the body; with no rib, nothing changes."""
    from spinevtk.segment.spine.column import _ribs_off

    spacing = (3.0, 3.0, 3.0)
    shape = (12, 30, 64)
    centres = {z: (15, 32) for z in range(shape[0])}
    column = np.zeros(shape, bool)
    column[:, 5:20, 27:38] = True  # the body and the ring, 33 mm wide
    rib = np.zeros(shape, bool)
    rib[5:7, 10:12, 38:62] = True  # from the body's side 18 mm out to 90 mm, to the left
    column |= rib & (np.arange(shape[2]) <= 52)  # the column's flood took it up to 60 mm
    other = rib & ~column
    landscape = np.zeros(shape, np.float32)
    landscape[5:7, 10:12, 38] = 50.0  # the costovertebral joint line: the top-hat's ridge
    kept = _ribs_off(column, other, landscape, centres, spacing)
    assert kept[:, 5:20, 27:38].all()  # the body stays
    assert not (kept & rib)[:, :, 39:].any()  # the rib goes, up to its joint with the body
    assert (_ribs_off(column, np.zeros(shape, bool), landscape, centres, spacing) == column).all()
