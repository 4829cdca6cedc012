"""The tuned ranges and tolerances of segment/ at their edges (issue 29).

Each range is tried just inside it, where it must work, and where the range is a promise (disc
tilts to 40 degrees, scoliosis, an oblique matrix) at the promise itself, on small synthetic
volumes built here so that the tests stay fast: a constant in a range can no longer change
without a test noticing.
"""

from __future__ import annotations

import numpy as np
import pytest

from spinevtk.segment.levels.anchors import SUCCESSION
from spinevtk.segment.levels.discs import body_axis, disc_scores
from spinevtk.segment.levels.naming import ORDER, doubtful_levels, name_levels
from spinevtk.segment.spine.canal import _column_run, _track
from spinevtk.segment.spine.column import _sacral_marrow
from spinevtk.segment.spine.frame import _working_frame

# discs ------------------------------------------------------------------------------------------

STEP_MM = 1.5  # the levels' working grid


def _tilted_disc_column(sagittal_deg, coronal_deg, spacing=(STEP_MM,) * 3):
    """A straight column (a cylinder of 13 mm radius, axes superior, posterior, left; all of it
    in the mask) crossed by one 3 mm disc, darker than the bone, whose plane is tilted by the
    given angles: (hu, mask, the disc's unit normal). The mask stays a cylinder so that the
    axis is straight and only the plane search decides the tilt (the valley cue, as at a
    cervical disc)."""
    nz, ny, nx = 80, 32, 32
    z, y, x = np.meshgrid(*(np.arange(n) * s for n, s in zip((nz, ny, nx), spacing)), indexing="ij")
    centre = np.array([nz / 2, ny / 2, nx / 2]) * np.array(spacing)
    a, c = np.radians(sagittal_deg), np.radians(coronal_deg)
    normal = np.array([np.cos(a) * np.cos(c), np.sin(a) * np.cos(c), np.sin(c)])  # (z, y, x), superior
    inside = (y - centre[1]) ** 2 + (x - centre[2]) ** 2 <= 13.0**2
    across = (z - centre[0]) * normal[0] + (y - centre[1]) * normal[1] + (x - centre[2]) * normal[2]
    disc = inside & (np.abs(across) <= 1.5)
    hu = np.where(disc, 80.0, np.where(inside, 350.0, -100.0)).astype(np.float32)
    return hu, inside, normal


def _best_plane(sagittal_deg, coronal_deg):
    """(score, angle in degrees between the found and the true normal) at the disc's slice."""
    spacing = (STEP_MM,) * 3
    hu, mask, normal = _tilted_disc_column(sagittal_deg, coronal_deg, spacing)
    axis, radius = body_axis(mask, spacing)
    score, normals = disc_scores(hu, mask, axis, radius, spacing)
    centre = hu.shape[0] // 2
    best = centre - 2 + int(np.nanargmax(score[centre - 2 : centre + 3]))
    # within a vertebral body, away from the disc, no plane looks like a disc
    assert np.nanmax(score[centre - 25 : centre - 15]) < 0.1
    return float(score[best]), _angle_deg(normals[best], normal)


def _angle_deg(u, v) -> float:
    return float(
        np.degrees(np.arccos(np.clip(abs(np.dot(u, v)) / np.linalg.norm(u) / np.linalg.norm(v), 0, 1)))
    )


@pytest.mark.parametrize(
    "sagittal, coronal, within_deg",
    [
        (0.0, 0.0, 1.0),
        (35.0, 0.0, 1.0),
        (40.0, 0.0, 1.0),
        (-40.0, 0.0, 1.0),
        (0.0, 15.0, 1.0),
        (0.0, -15.0, 1.0),
    ]
    + [(38.0, 12.0, 5.0)],  # between the searched tilts: the nearest is 3.6 degrees away
)
def test_a_disc_tilted_to_the_promised_40_degrees_is_found_with_its_tilt(sagittal, coronal, within_deg):
    """Lordosis puts L5-S1 30-40 degrees off the axial plane: the disc's plane is searched over
    sagittal tilts to +-40 degrees (5-degree steps) and coronal ones to +-15; a disc at the
    limits is found, at its slice, with its own tilt."""
    score, error_deg = _best_plane(sagittal, coronal)
    assert score >= 1.5  # (350 - 80) / VALLEY_SCALE_HU = 1.8 in the disc's own plane
    assert error_deg <= within_deg


def test_a_disc_tilted_beyond_the_search_range_is_found_at_the_limit():
    """At 60 degrees the nearest searched plane is the 40-degree one: 20 degrees off, and a
    much weaker valley than a disc within the range gives (the range is a real limit)."""
    score_60, error_60 = _best_plane(60.0, 0.0)
    score_40, _ = _best_plane(40.0, 0.0)
    assert 15.0 <= error_60 <= 25.0
    assert score_60 < score_40 - 0.5


# naming -----------------------------------------------------------------------------------------

ANATOMY = (
    ["sacrum", "L5", "L4", "L3", "L2", "L1"]
    + [f"T{n}" for n in range(12, 0, -1)]
    + [f"C{n}" for n in range(7, 0, -1)]
)


def test_the_naming_succession_holds_every_level_once_in_anatomical_order():
    assert ORDER == ANATOMY
    assert SUCCESSION == ANATOMY[1:]


def test_four_anchors_name_all_25_levels_and_agree_with_each_other():
    """The sacrum, T12, T1 and C1 at their true ordinals: every level between is named by
    counting, without a transitional-anatomy warning (a level missing from the succession, or
    one too many, would shift the names between two anchors and make them disagree)."""
    present = list(range(1, 26))
    anchors = [("sacrum", 1), ("T12", 7), ("T1", 18), ("C1", 25)]
    names, naming, warnings = name_levels(present, anchors, doubtful=set())
    assert [names[k] for k in present] == ANATOMY
    assert warnings == []
    assert naming[4] == {"anchor": "sacrum", "levels_away": 3, "confidence": round(0.95 * 0.93**3, 3)}
    assert naming[12]["anchor"] in ("T12", "T1") and naming[12]["levels_away"] == 5  # T7, mid-way


@pytest.mark.parametrize("missing", ["L3", "T6", "C4"])
def test_a_vertebra_the_scan_lacks_between_two_anchors_is_warned_about(missing):
    """Anatomy with one level fewer than the succession (24 levels from the sacrum to C1):
    the anchors disagree by one and the warning says so."""
    present = list(range(1, 25))
    i = ANATOMY.index(missing)
    truth = ANATOMY[:i] + ANATOMY[i + 1 :]
    anchors = [(name, truth.index(name) + 1) for name in ("sacrum", "T12", "T1", "C1")]
    _, _, warnings = name_levels(present, anchors, doubtful=set())
    assert len(warnings) == 1 and "1 fewer" in warnings[0]


# the working frame ------------------------------------------------------------------------------


def _rotated_about_superior(degrees):
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize(
    "degrees, aligned", [(0.0, True), (9.5, True), (-9.5, True), (10.5, False), (20.0, False)]
)
def test_a_direction_within_10_degrees_of_the_axes_is_taken_as_aligned(degrees, aligned):
    """A matrix closer than 10 degrees to the axes is block-averaged as it is (no resampling: its
    factors are kept); beyond it the image is resampled onto an LPS grid (no factors)."""
    values = np.zeros((20, 24, 28), np.float32)
    frame = _working_frame(values, (1.0, 1.0, 1.0), _rotated_about_superior(degrees))
    assert (frame.factors is not None) == aligned
    if aligned:
        assert frame.factors == (3, 3, 3) and frame.values.shape == (7, 8, 10)


def test_an_oblique_matrix_resamples_onto_an_lps_grid_that_keeps_a_point_in_place():
    """The promise for an oblique matrix: a bright voxel lands on the working grid where it is in
    the patient, to within one working voxel."""
    direction = _rotated_about_superior(30.0)
    values = np.full((15, 40, 40), -1000.0, np.float32)
    values[5:10, 18:23, 28:33] = 3000.0  # a bright cube centred on the (z, y, x) index (7, 20, 30)
    frame = _working_frame(values, (1.0, 1.0, 1.0), direction, work_mm=2.0)
    world = direction @ np.array([30.0, 20.0, 7.0])  # LPS offset of the voxel from the origin
    corners = np.array(list(np.ndindex(2, 2, 2)), float) * (np.array([40, 40, 15]) - 1)
    low = (corners @ direction.T).min(axis=0)
    expected = (world - low)[::-1] / 2.0  # working (S, P, L) index
    found = np.argwhere(frame.values > 1000.0).mean(axis=0)
    assert frame.factors is None and frame.spacing == (2.0, 2.0, 2.0)
    assert np.linalg.norm(found - expected) <= 0.5


# the canal tracker ------------------------------------------------------------------------------


def _presence(along, window=27):
    """The canal's presence as its docstring defines it: the 27-slice (27 mm at 1 mm) moving mean
    of the score above 0.08, computed here with numpy's convolution."""
    return np.convolve(along, np.ones(window) / window, mode="same") > 0.08


@pytest.mark.parametrize("missing_mm, bridged", [(15, True), (20, True), (21, False), (30, False)])
def test_the_canal_is_one_column_across_a_gap_of_up_to_20_mm(missing_mm, bridged):
    """The canal's presence lost for up to 20 mm (a disc, a fracture) leaves one column; a longer
    loss splits it and the longer part is kept. The score is 1 in two stretches of 40 and 50
    slices of 1 mm, 0 between, with as many zeros as make the presence stop for ``missing_mm``."""
    zeros = next(
        n
        for n in range(1, 200)
        if np.count_nonzero(~_presence(np.r_[np.ones(40), np.zeros(n), np.ones(50)])[40 : 40 + n])
        == missing_mm
    )
    along = np.concatenate([np.zeros(10), np.ones(40), np.zeros(zeros), np.ones(50), np.zeros(10)])
    run = _column_run(along, np.where(along > 0, 1.0, 0.0), 1.0)
    second = 10 + 40 + zeros  # the longer stretch's first slice
    assert run is not None and run[1] >= second + 49
    if bridged:
        assert run[0] <= 10
    else:
        assert second - 15 <= run[0] <= second


@pytest.mark.parametrize("ones, found", [(6, False), (7, False), (8, True), (12, True)])
def test_a_canal_present_over_less_than_30_mm_is_no_column(ones, found):
    """Below 30 mm of presence (the scan being longer than 50 mm) a canal-like stretch is not a
    column; from 30 mm on it is."""
    along = np.concatenate([np.zeros(60), np.ones(ones), np.zeros(60)])
    assert (np.count_nonzero(_presence(along)) >= 30) == found  # the case is what it says
    assert (_column_run(along, along.copy(), 1.0) is not None) == found


@pytest.mark.parametrize("spacing", [(3.0, 3.0, 3.0), (5.0, 3.0, 3.0)])
@pytest.mark.parametrize("slope_deg, axis", [(30.0, "x"), (45.0, "y")])
def test_the_canal_track_follows_scoliosis_to_30_degrees_and_the_sacrum_to_45(slope_deg, axis, spacing):
    """The tracked path may move, per slice, as far as scoliosis (about 30 degrees from the
    superior axis, left-right) and the sacrum's curve (45 degrees, front-back) need, on the
    3 mm working grid and with 5 mm slices left as they are."""
    nz, ny, nx = 24, 48, 48
    score = np.zeros((nz, ny, nx), np.float32)
    drift = np.tan(np.radians(slope_deg)) * np.arange(nz) * spacing[0] / spacing[1]
    truth = np.rint(4 + drift).astype(int)
    for z in range(nz):
        if axis == "x":
            score[z, 24, truth[z]] = 1.0
        else:
            score[z, truth[z], 24] = 1.0
    path = _track(score, spacing)
    followed = path[:, 1] if axis == "x" else path[:, 0]
    np.testing.assert_array_equal(followed, truth)


# the sacroiliac joints -----------------------------------------------------------------------------


@pytest.mark.parametrize("ilium_mm2, joined", [(300, True), (299, False)])
def test_a_sacroiliac_joint_needs_bone_of_300_mm2_beside_the_column(ilium_mm2, joined):
    """One slice at 1 mm: a column (a ring of bone around fatty marrow) touched on each side by a
    piece of other bone. From 300 mm2 a piece is an iliac bone: the slice is a sacral one and
    the ring's hole is marrow; at 299 mm2 (a rib's cross-section is smaller) it is not."""
    ny, nx = 80, 120
    yy, xx = np.mgrid[:ny, :nx]
    distance = np.hypot(yy - 40, xx - 60)
    column = ((distance <= 14) & (distance >= 9))[None]
    other = np.zeros((1, ny, nx), bool)
    for start in (60 - 14 - 4 - 15, 60 + 14 + 4):  # 4 mm clear of the ring, well within the 9 mm reach
        piece = np.zeros((ny, nx), bool)
        piece[30:50, start : start + 15] = True  # 20 x 15 = 300 mm2
        if ilium_mm2 == 299:
            piece[30, start] = False
        other[0] |= piece
    marrow = _sacral_marrow(column, other, np.array([True]), {0: (40, 60)}, (3.0, 1.0, 1.0))
    hole = (distance < 9)[None]
    if joined:
        assert np.array_equal(marrow, hole)
    else:
        assert not marrow.any()


def test_names_counted_from_one_anchor_stop_where_the_confidence_falls_below_0_6():
    """From the sacrum alone (0.95, times 0.93 a level): 0.95 x 0.93^6 = 0.61 still names T12,
    0.95 x 0.93^7 = 0.57 leaves T11 unnamed; from T12 alone (0.9) five levels each way."""
    names, naming, _ = name_levels(list(range(1, 13)), [("sacrum", 1)], doubtful=set())
    assert [names[k] for k in range(1, 13)] == ANATOMY[:7] + [None] * 5
    assert naming[7]["confidence"] == round(0.95 * 0.93**6, 3)
    names, _, _ = name_levels(list(range(1, 14)), [("T12", 7)], doubtful=set())
    assert [names[k] for k in range(1, 14)] == [None] + ANATOMY[1:12] + [None]  # L5 to T7


@pytest.mark.parametrize("ratio, doubtful", [(1.44, False), (1.46, True), (0.61, False), (0.59, True)])
def test_a_level_is_doubtful_beyond_1_45_or_below_0_6_times_its_neighbours(ratio, doubtful):
    """Five measured levels of 25 mm and the middle one ``ratio`` times that: taller than 1.45
    times its neighbours it holds two vertebrae, shorter than 0.6 times it is part of one."""
    heights = {1: None, 2: 25.0, 3: 25.0, 4: 25.0 * ratio, 5: 25.0, 6: 25.0, 7: None}
    assert (4 in doubtful_levels(heights)) == doubtful
    assert doubtful_levels(heights) <= {4}


def test_no_level_is_taller_than_48_mm_whatever_its_neighbours():
    heights = {1: None, 2: 47.5, 3: 47.5, 4: 47.9, 5: None}
    assert doubtful_levels(heights) == set()
    heights[4] = 48.1
    assert doubtful_levels(heights) == {4}
