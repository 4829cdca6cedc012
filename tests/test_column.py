"""The whole column on real CT: the spine mask and its levels on the shared neck, lumbar myelogram
and abdomen scans, on the shared head-phantom exams (no spine) and on variants built from the real
scans (crops to each part of the column, prone and flipped storage, other spacings, noise, a
pedicle screw with streaks, a stented contrast aorta against the bodies), each against its
reference transformed the same way: Dice against the TotalSegmentator reference, and names.

The cases and their figures are those of ``benchmarks/bench_column.py``
(:mod:`spinevtk.bench.column`); they are computed once for the module. The thresholds are what the
method reaches today, a little below, so that a change that makes any case worse fails; the issue's
goals (Dice 0.85 everywhere, 90% of the levels named) are printed by the benchmark, not asserted.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from spinevtk.bench import column, variants
from spinevtk.segment.levels.anchors import ribbed_levels
from spinevtk.segment.levels.naming import consistent_anchors, doubtful_levels, name_levels


@pytest.fixture(scope="module")
def rows():
    if not (variants.REAL / "ts_neck").exists():
        message = f"{variants.REAL} is absent (the real CTs with their references live in ../shared)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return {r["case"]: r for r in column.measure(runs=1)}


TURNED_ROLLED = "lumbar: turned 15 degrees about front-back (rolled)"
TURNED_TILTED = "neck: turned 15 degrees about left-right (a tilted gantry)"
THIN_MYELOGRAM = "lumbar: 3 mm slices"


def test_no_wrong_name_on_any_case(rows):
    """A named level is mostly the vertebra of its name, and no name is given without an anchor;
    except on the myelogram at 3 mm, an open failure (test_other_spacings), where no more may be
    wrong than today."""
    wrong = {
        label: r["wrong"] for label, r in rows.items() if r.get("wrong_names") and label != THIN_MYELOGRAM
    }
    assert not wrong, wrong
    assert rows[THIN_MYELOGRAM]["wrong_names"] <= 1, rows[THIN_MYELOGRAM]["wrong"]


def test_oblique_scans(rows):
    """The same arrays under a direction matrix turned by 15 degrees go through the resampled
    working frame. The tilted neck's canal track ran on into the posterior fossa, where the scan's
    slanted top reaches higher, and no skull was found above it: the skull and mandible joined the
    column (Dice 0.624, precision 0.50) and nothing was named; the skull is now looked for above
    the canal's last clear slice. On the rolled myelogram the chain finds three disc planes of
    eight (one inside L1) and the rhythm's guesses fill the rest (open, issue 24); counting from
    T12 named four levels one too high while its sacroiliac joints, 26 mm apart in height, never
    touched the sacrum on both sides in one slice: each joint's own stretch now counts, the sacrum
    and T12 then disagree by more than a transitional vertebra, and nothing is named."""
    tilted = rows[TURNED_TILTED]
    assert tilted["dice"] >= 0.81 and tilted["precision"] >= 0.80, tilted
    assert {"C4", "C5", "C6", "C7", "T1", "T2"} <= named_right(tilted), tilted["level_dice"]
    rolled = rows[TURNED_ROLLED]
    assert rolled["dice"] >= 0.80 and rolled["wrong_names"] == 0, rolled
    assert rolled["level_dice"]["sacrum"] >= 0.60, rolled["level_dice"]


def test_no_name_where_no_anchor_is_in_view(rows):
    for label in [
        "neck: T2-T3 (upper thoracic)",
        "lumbar: L1-L5 (no sacrum, no ribs)",
        "lumbar: 20 slices",
        "philips S2010 (head phantom, 5 mm)",
        "philips S2020 (head phantom)",
        "philips tilt (head phantom)",
    ]:
        assert all(name.isdigit() for name in rows[label]["names"]), (label, rows[label]["names"])


def test_no_t1_warning_where_no_name_comes_from_it(rows):
    """The one-sided T1 rule's warning ("the highest rib-bearing vertebra (named T1) ...") is given
    only where a name is counted from that T1: four lumbar cases (5 and 3 mm slices, noise, rolled)
    carried it for a level that one iliac crest touched, though nothing was named from it; the
    neck's cases are named from both first ribs and carry none either."""
    warned = [label for label, r in rows.items() if any("(named T1)" in w for w in r.get("warnings", []))]
    assert not warned, warned


def test_head_phantoms_have_no_spine(rows):
    for label in [
        "philips S2010 (head phantom, 5 mm)",
        "philips S2020 (head phantom)",
        "philips tilt (head phantom)",
    ]:
        assert rows[label]["mask_ml"] == 0.0, rows[label]


def named_right(row):
    return set(row["named_right"])


def test_neck_is_the_cervical_spine_from_c1(rows):
    """Skull, mandible and hyoid out of the mask; C1 under the skull base, C2 with its dens, C3-C7."""
    neck = rows["ts_neck"]
    assert neck["dice"] >= 0.80 and neck["precision"] >= 0.74, neck
    assert {"C1", "C2", "C3", "C4", "C5", "C6", "C7"} <= named_right(neck), neck["named_right"]
    assert "sacrum" not in neck["names"]
    # below the neck T1-T3 are split (their rib heads hide the discs' gap in the mask) and named
    # from C1 and from the first ribs, which the scan's bottom cuts
    assert {"T1", "T2", "T3"} <= set(neck["names"]), neck["names"]  # and none wrong (above)
    assert {"T2", "T3"} <= named_right(neck), neck["level_dice"]
    # the first ribs the mask took in (beyond T1's 40 mm half width) are left out of T1
    assert neck["level_dice"]["T1"] >= 0.68, neck["level_dice"]
    assert np.median([neck["level_dice"][f"C{k}"] for k in range(3, 8)]) >= 0.80, neck["level_dice"]


def test_upper_cervical_crop_keeps_its_names(rows):
    """...and the mandible, one piece with the skull and the skull with C1, stays out."""
    crop = rows["neck: C1-C3 (upper cervical)"]
    assert crop["dice"] >= 0.85 and crop["precision"] >= 0.83, crop
    assert {"C1", "C2", "C3", "C4", "C5"} <= named_right(crop), crop["named_right"]


def test_lower_neck_canal_is_tracked_inside_its_ring(rows):
    """Under the shoulders the canal lies near the middle of the body's depth: a closed ring there
    is taken for it (the track had gone into the soft tissue behind the laminae, and the canal's
    lumen, the rib necks and the right first rib into the mask: neck 0.808, C5-T1 0.790, T2-T3
    0.737 before)."""
    assert rows["ts_neck"]["dice"] >= 0.82 and rows["ts_neck"]["precision"] >= 0.77, rows["ts_neck"]
    shoulders = rows["neck: C5-T1 with the shoulders"]
    assert shoulders["dice"] >= 0.815 and shoulders["precision"] >= 0.78, shoulders
    assert rows["neck: T2-T3 (upper thoracic)"]["dice"] >= 0.745, rows["neck: T2-T3 (upper thoracic)"]


def test_ribs_are_cut_off_at_their_joints(rows):
    """The ribs' heads and necks, which the column's first flood took in up to 65 mm out (and
    whole where the scan ends before they leave the corridor), go at the costovertebral joints
    (neck 0.826 / precision 0.78, C5-T1 0.824 / 0.79, T2-T3 0.749 / 0.65 before); the abdomen's
    and the myelogram's T12 still bear their ribs (their names, below)."""
    neck = rows["ts_neck"]
    assert neck["dice"] >= 0.85 and neck["precision"] >= 0.85, neck
    shoulders = rows["neck: C5-T1 with the shoulders"]
    assert shoulders["dice"] >= 0.85 and shoulders["precision"] >= 0.87, shoulders
    thoracic = rows["neck: T2-T3 (upper thoracic)"]
    assert thoracic["dice"] >= 0.82 and thoracic["precision"] >= 0.82, thoracic
    assert rows["neck: 3 mm slices"]["dice"] >= 0.85, rows["neck: 3 mm slices"]
    for label in ("ts_abdomen", "ts_lumbar", "lumbar: T10-L3 (no sacrum)", "abdomen: T12-L2 (no sacrum)"):
        assert "T12" in named_right(rows[label]), (label, rows[label]["named_right"])


def test_lower_neck_is_named_from_its_first_ribs(rows):
    """C5-T1 with the shoulders: T1 bears the first ribs (their heads here, the rest below the
    scan's last slice), C7 and the levels above none; the lowest level, cut by the scan, holds
    T1 and T2's top until its hidden disc is found (no name at all before)."""
    shoulders = rows["neck: C5-T1 with the shoulders"]
    assert {"C5", "C6", "C7", "T1"} <= named_right(shoulders), shoulders["level_dice"]
    assert len(shoulders["named_right"]) >= 5, shoulders["named_right"]


def test_sacral_alae_are_filled_out_to_the_joints(rows):
    """The alae's marrow beside the sacroiliac joints, enclosed by the column and the iliac bones
    together, is the sacrum's (abdomen 0.863, its stent variant 0.860 and its sacrum 0.79 before);
    the myelogram keeps its L5 and sacrum (the fill stays clear of the joints' top, where L5's
    transverse processes lie beside the iliac crests)."""
    abdomen = rows["ts_abdomen"]
    assert abdomen["dice"] >= 0.865 and abdomen["level_dice"]["sacrum"] >= 0.80, abdomen
    assert rows["abdomen: stented contrast aorta against the bodies"]["dice"] >= 0.862
    lumbar = rows["ts_lumbar"]
    assert {"L5", "sacrum"} <= named_right(lumbar) and lumbar["level_dice"]["sacrum"] >= 0.76, lumbar


def test_discs_are_left_out_of_the_column(rows):
    """label_vertebrae's ``spine`` is segment_spine's mask less the discs' own voxels (between each
    disc's endplates), with the marrow each level's cortex encloses in its sagittal planes: what it
    leaves out is mostly not vertebra in the reference (87% in the neck and the myelogram, 76% in
    the abdomen), what it adds mostly is (77-87%), and the column's Dice rises (the benchmark
    scores it)."""
    import spinevtk as sv

    for case in variants.shared_cases():
        seg = sv.segment_spine(case.image)
        levels = sv.label_vertebrae(case.image, seg)
        nx, ny, nz = seg.mask.dimensions
        mask = np.asarray(seg.mask.active_scalars).reshape(nz, ny, nx) > 0
        spine = np.asarray(levels.spine.active_scalars).reshape(nz, ny, nx) > 0
        truth = case.reference > 0
        added = spine & ~mask
        assert np.count_nonzero(added & truth) >= 0.7 * np.count_nonzero(added), case.label
        left_out = mask & ~spine
        assert np.count_nonzero(left_out) * np.prod(case.image.spacing) >= 2000.0, case.label  # 2 mL
        assert np.count_nonzero(left_out & ~truth) >= 0.7 * np.count_nonzero(left_out), case.label
        assert column._dice(spine, truth) > column._dice(mask, truth), case.label
    assert rows["ts_lumbar"]["dice"] >= 0.85 and rows["ts_neck"]["dice"] >= 0.85, rows["ts_lumbar"]
    assert rows["ts_abdomen"]["dice"] >= 0.88, rows["ts_abdomen"]


def test_the_same_patient_stored_otherwise_gives_the_same_result(rows):
    """Prone storage (rows and columns reversed) and reversed slices and columns: the working
    grids' blocks lie on the patient's lattice, not on the array's first voxel, so mask and
    levels are the same."""
    for original, stored in [
        ("ts_neck", "neck: prone (rows, columns reversed)"),
        ("ts_lumbar", "lumbar: flipped (slices, columns reversed)"),
    ]:
        for key in ("dice", "precision", "recall", "names", "named_right"):
            assert rows[stored][key] == pytest.approx(rows[original][key]), (stored, key)


def test_neck_with_thick_slices(rows):
    """3 mm slices: C1 and C2 are not told apart (their joints are 2-3 mm), so they stay one level
    with no name, which anchors the count from C2: C3-C6 are named (none wrongly, above)."""
    thick = rows["neck: 3 mm slices"]
    assert thick["dice"] >= 0.80 and thick["recall"] >= 0.85, thick
    assert {"C3", "C4", "C5", "C6"} <= set(thick["names"]), thick["names"]
    # the merged level (C1's voxels 48% of it) is named neither C1 nor C2 (it was "C2")
    assert "C1" not in thick["names"] and "C2" not in thick["names"], thick["names"]
    assert {"C3", "C6"} <= named_right(thick), thick["level_dice"]


def test_lumbar_with_thick_slices_is_split_and_named(rows):
    """5 mm slices over thin discs with sclerotic endplates: a slice near a disc samples both
    endplates, so the discs are ridges brighter than the marrow, and each level is the mask
    between its disc planes; the sacrum anchors the count up the lumbar spine."""
    thick = rows["lumbar: 5 mm slices"]
    assert {"T12", "L1", "L2", "L3"} <= named_right(thick), thick["level_dice"]
    assert len(named_right(thick)) >= 5, thick["level_dice"]
    assert np.median(list(thick["level_dice"].values())) >= 0.70, thick["level_dice"]


def test_lumbar_myelogram_mask(rows):
    """Contrast in the canal (brighter than bone) is the canal's content, not spine."""
    lumbar = rows["ts_lumbar"]
    assert lumbar["dice"] >= 0.83 and lumbar["precision"] >= 0.82, lumbar
    # its osteoporotic bodies (cancellous bone 0-100 HU) are bone, not vessels: T11-L5 named; the
    # sacrum's fatty marrow below its joints is filled too, so L5 holds no sacrum
    # and its ilium, a thin cortex round fatty marrow in a 178 mm field of view, is thick bone at
    # the sacroiliac joints: the sacrum is named, and counts up to L5
    assert {"T11", "T12", "L1", "L2", "L3", "L4", "L5", "sacrum"} <= named_right(lumbar), lumbar[
        "named_right"
    ]


def test_upper_thoracic_crop_is_no_myelogram():
    """The thoracic laminae, shingled one over the next, are a bony wall along the canal as steady
    as a myelogram's sac; in a crop of T2-T3 (42 mm) they were taken for one and the canal's lumen
    filled (25% of it in the mask, 4% now). The lumen: each slice's holes in the reference's
    ring, where the ring is closed (seven of the crop's 27 slices)."""
    from scipy import ndimage

    import spinevtk as sv

    if not (variants.REAL / "ts_neck").exists():
        pytest.skip(f"{variants.REAL} is absent (the real CTs with their references live in ../shared)")
    neck = next(c for c in variants.shared_cases() if c.label == "ts_neck")
    crop = variants.crop_to_levels(neck, "T3", "T2")
    nx, ny, nz = crop.image.dimensions
    mask = np.asarray(sv.segment_spine(crop.image).mask.active_scalars).reshape(nz, ny, nx) > 0
    ring = crop.reference > 0
    lumen = np.stack([ndimage.binary_fill_holes(s) for s in ring]) & ~ring
    assert lumen.sum() > 500
    assert (mask & lumen).sum() / lumen.sum() <= 0.05, (mask & lumen).sum() / lumen.sum()


def test_thoracolumbar_crop_named_from_the_ribs(rows):
    crop = rows["lumbar: T10-L3 (no sacrum)"]
    assert {"T11", "T12", "L1", "L2", "L3"} <= named_right(crop), crop["named_right"]
    assert crop["dice"] >= 0.85, crop


def test_abdomen_keeps_every_level(rows):
    abdomen = rows["ts_abdomen"]
    assert abdomen["dice"] >= 0.85, abdomen
    # a 3 mm image is its own working grid: the cortex's blur into the discs and the canal (a
    # tenth of the way to the cortex) is left out (0.866 before; the T12-L2 crop 0.894)
    assert abdomen["dice"] >= 0.869 and abdomen["precision"] >= 0.86, abdomen
    assert rows["abdomen: T12-L2 (no sacrum)"]["dice"] >= 0.898
    assert named_right(abdomen) == {"T12", "L1", "L2", "L3", "L4", "L5", "sacrum"}
    crop = rows["abdomen: T12-L2 (no sacrum)"]
    assert {"T12", "L1", "L2"} <= named_right(crop), crop["named_right"]


def test_abdomen_with_metal_and_finer_grid(rows):
    metal = rows["abdomen: pedicle screw in L3, streaks"]
    assert metal["dice"] >= 0.83, metal
    assert metal["dice"] >= 0.856, metal  # 0.854 before the coarse grid's surface rule
    assert named_right(metal) == {"T12", "L1", "L2", "L3", "L4", "L5", "sacrum"}
    fine = rows["abdomen: 0.75 mm in-plane"]
    # the half maximum looks for the cortex in the next voxel only (0.75 mm), not 3 mm away in the
    # next slice: T12 keeps its boundary and its name
    assert fine["dice"] >= 0.80, fine
    assert named_right(fine) == {"T12", "L1", "L2", "L3", "L4", "L5", "sacrum"}, fine["level_dice"]


def test_abdomen_on_2_mm_voxels(rows):
    """Resampled to 2 mm, the abdomen's rows are 1.993 mm apart: block-averaged to about 3 mm they
    had become 4 mm and the columns stayed 2 mm, the canal's rays ran on the wrong scale and no
    column was found (Dice 0). Both in-plane axes now get one factor, and none is averaged
    coarser than 3.75 mm."""
    case = rows["abdomen: 2 mm voxels"]
    assert case["dice"] >= 0.84, case
    assert named_right(case) == {"T12", "L1", "L2", "L3", "L4", "L5", "sacrum"}, case["level_dice"]


def test_other_spacings(rows):
    """The real scans resampled to spacings a clinic uses. The 1.5 mm abdomen (its 3 mm scan
    interpolated, the sacrum's thin cortex blurred below 130 HU) lost its sacrum and coccyx below
    the canal (0.782, sacrum Dice 0.56); C1 and C2 on 4 mm slices, one level, were named "C2"
    with C1's voxels the larger part of it. The lumbar CT myelogram on 3 mm slices is split into
    five levels where there are nine: its thin, degenerate discs read as bright as the
    osteoporotic marrow beside them (a known failure, not asserted beyond its mask); its sacrum,
    seen since each sacroiliac joint's own stretch counts, names its L5, a level mostly L4 (one
    wrong name, test_no_wrong_name_on_any_case)."""
    fine = rows["neck: 0.75 mm in-plane"]
    assert fine["dice"] >= 0.80, fine
    assert {"C2", "C3", "C4", "C5", "C6", "C7", "T1"} <= named_right(fine), fine["level_dice"]
    assert rows["neck: 4 mm slices"]["dice"] >= 0.83, rows["neck: 4 mm slices"]
    assert rows["lumbar: 3 mm slices"]["dice"] >= 0.80, rows["lumbar: 3 mm slices"]
    abdomen = rows["abdomen: 1.5 mm voxels"]
    assert abdomen["dice"] >= 0.81 and abdomen["level_dice"]["sacrum"] >= 0.70, abdomen
    assert named_right(abdomen) == {"T12", "L1", "L2", "L3", "L4", "L5", "sacrum"}, abdomen["level_dice"]


def test_stented_contrast_aorta_stays_out(rows):
    stent = rows["abdomen: stented contrast aorta against the bodies"]
    assert stent["aorta_in_mask"] <= 0.02, stent["aorta_in_mask"]
    assert stent["dice"] >= 0.84, stent
    assert stent["dice"] >= 0.866, stent  # 0.864 before the coarse grid's surface rule
    assert len(stent["named_right"]) == 7, stent["named_right"]


def test_noise_and_thick_slices_keep_the_mask(rows):
    noisy = rows["lumbar: noise sigma 40 HU"]
    assert noisy["dice"] >= 0.78 and len(noisy["named_right"]) >= 5, noisy
    # the sacroiliac joints are one stretch of slices: where noise breaks one side's contact in a
    # few of them, their sacral marrow is filled all the same (0.802 and sacrum 0.65 before)
    assert noisy["dice"] >= 0.83 and noisy["level_dice"]["sacrum"] >= 0.74, noisy
    # L5's processes touch the iliac crests below its lower disc: no sacral level, so L5 is split
    # from the sacrum and named
    assert {"L1", "L2", "L3", "L4", "L5"} <= named_right(noisy), noisy["level_dice"]
    # 5 mm slices: each slice averages the endplate with the disc, so the mask's top and bottom
    # slices are judged against the slice inwards, not peeled as a blurred surface (the bodies keep
    # their end slices); on the neck at 5 mm, whose processes' tips the slices graze, no worse
    thick = rows["lumbar: 5 mm slices"]
    assert thick["dice"] >= 0.78 and thick["recall"] >= 0.75, thick
    neck = rows["neck: 5 mm slices"]
    assert neck["dice"] >= 0.81 and neck["recall"] >= 0.88, neck


# --- naming, on its own ------------------------------------------------------------------------


def test_names_count_from_the_nearer_anchor_and_never_repeat():
    """Sacrum at 1, T12 at 8: seven levels where five are expected between them (a sixth lumbar
    vertebra): each level is named from the nearer anchor, one name is not given twice, a warning."""
    names, naming, warnings = name_levels(list(range(1, 11)), [("sacrum", 1), ("T12", 8)], set())
    assert names[1] == "sacrum" and names[2] == "L5" and names[8] == "T12" and names[9] == "T11"
    given = [n for n in names.values() if n is not None]
    assert len(given) == len(set(given))
    assert any("more than their names allow" in w for w in warnings), warnings
    assert naming[9] == {"anchor": "T12", "levels_away": 1, "confidence": pytest.approx(0.9 * 0.93, abs=1e-3)}


def test_anchors_far_apart_name_nothing_wrong():
    """C1 at 10 and T1 at 3 agree (C7 at 4); a T12 at 2 (a one-sided rib taken for the lowest)
    would name T3 "L1": it disagrees with both by ten levels and names nothing. Two anchors that
    disagree with no third to tell which is right both name nothing; one level apart both stay."""
    kept, warnings = consistent_anchors([("T12", 2), ("T1", 3), ("C1", 10)])
    assert kept == [("T1", 3), ("C1", 10)] and len(warnings) == 1 and "T12" in warnings[0]
    names, _, _ = name_levels(list(range(1, 11)), [("T12", 2), ("T1", 3), ("C1", 10)], set())
    assert [names[k] for k in (1, 2, 3, 4, 10)] == ["T3", "T2", "T1", "C7", "C1"]
    assert consistent_anchors([("sacrum", 1), ("T12", 3)])[0] == []
    assert consistent_anchors([("sacrum", 1), ("T12", 8)])[0] == [("sacrum", 1), ("T12", 8)]  # six lumbar


def test_rib_sides_decide_which_levels_are_free():
    """Ribs on both sides bear; a whole rib on one side and a rib's head cut by the scan's bottom on
    the other bear; one side only, or cut ribs only, is not known to be free; nothing is free."""
    sides = {
        1: {"left", "right cut"},
        2: {"left", "right"},
        3: {"left"},
        4: {"cut"},
        5: {"left cut", "right cut"},
        6: set(),
    }
    ribbed, unknown = ribbed_levels(sides)
    assert ribbed == {1, 2} and unknown == {3, 4, 5}


def test_a_count_stops_at_a_doubtful_level():
    """A level twice its neighbours' height (a missed disc) is not named and not counted through."""
    heights = {1: None, 2: 36.0, 3: 35.0, 4: 72.0, 5: 34.0, 6: 33.0, 7: None}
    doubtful = doubtful_levels(heights)
    assert doubtful == {4}
    names, _, _ = name_levels(list(range(1, 8)), [("sacrum", 1)], doubtful, heights)
    assert [names[k] for k in range(1, 8)] == ["sacrum", "L5", "L4", None, None, None, None]


def test_confidence_limits_how_far_a_count_goes():
    names, naming, _ = name_levels(list(range(1, 16)), [("sacrum", 1)], set())
    assert names[7] == "T12"  # six levels up: 0.95 * 0.93**6 = 0.61
    assert names[8] is None  # seven: 0.57, below the threshold
    assert all(v["confidence"] >= 0.6 for v in naming.values())


def test_a_plate_of_bone_is_no_rib():
    """A bar 6 mm thick touching a level and reaching 70 mm to each side is a rib; a plate 12 mm
    thick, 90 mm long in every slice and 40 mm tall (an iliac wing cut by a narrow field of view:
    no part of it thick, 43 mL) is not, by the section it cuts in a slice."""
    from spinevtk.segment.levels.anchors import RIB_HALF_MM, RIB_ML, rib_sides

    spacing = (2.0, 2.0, 2.0)
    shape = (60, 40, 100)
    levels = np.zeros(shape, np.int16)
    levels[20:40, 15:25, 45:55] = 1
    axis = np.tile([20.0, 50.0], (shape[0], 1))
    rib = np.zeros(shape, bool)
    rib[28:31, 18:21, 10:45] = True  # 3 slices x 6 mm x 70 mm on the right
    rib[28:31, 18:21, 56:91] = True  # and on the left
    assert rib_sides(levels, 1, rib, axis, spacing, np.zeros(shape, bool))[1] == {"left", "right"}
    plate = np.zeros(shape, bool)
    plate[20:40, 17:23, 0:45] = True  # 12 mm x 90 mm in each of 20 slices
    plate[20:40, 17:23, 56:100] = True
    assert 12.0 / 2 < RIB_HALF_MM and 90 * 12 * 40 / 1000 < RIB_ML  # neither thick nor large
    assert rib_sides(levels, 1, plate, axis, spacing, np.zeros(shape, bool))[1] == set()
