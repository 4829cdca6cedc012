"""More tuned constants of segment/ at their edges (issue 29): the disc chain's pitch, score and
cost, the canal's score, closed ring, contrast and skull, the column's vessels, the frame's bone
levels, the sacroiliac joints and the anchors' agreement.

Each constant is tried just inside its range, where the documented behaviour must hold, and just
outside it, where it must not, on arrays of a few thousand voxels passed to the module-level
functions themselves (a whole segmentation would take seconds per case).
"""

from __future__ import annotations

import numpy as np
import pytest

from spinevtk.segment.levels import discs
from spinevtk.segment.levels.discs import _bodies_beside, _disk_offsets, body_axis, disc_chain, disc_scores

# the disc chain ----------------------------------------------------------------------------------


def _chain(peaks, n=200, sz=1.0):
    """The slices of the discs ``disc_chain`` takes from a score that is 0 everywhere but the
    given ``{slice: score}`` peaks (a straight axis, axial normals)."""
    score = np.zeros(n)
    for z, s in peaks.items():
        score[z] = s
    axis = np.full((n, 2), 10.0)
    normals = np.tile([1.0, 0.0, 0.0], (n, 1))
    return [d.z for d in disc_chain(score, normals, axis, (sz, 1.0, 1.0))]


@pytest.mark.parametrize("gap, chained", [(11, True), (10, False), (55, True), (56, False)])
def test_two_discs_are_one_chain_only_with_a_pitch_within_11_to_55_mm(gap, chained):
    """PITCH_MM = (11, 55) mm, both ends included: two equal discs that far apart are both
    taken; one slice nearer or farther, only one is (a lone disc is a chain of one)."""
    assert discs.PITCH_MM == (11.0, 55.0)
    found = _chain({50: 1.0, 50 + gap: 1.0})
    assert found == ([50, 50 + gap] if chained else [50])


@pytest.mark.parametrize("sz", [1.5, 3.0])
def test_the_pitch_range_is_in_mm_whatever_the_slice_spacing(sz):
    """At 1.5 and 3 mm slices the same 11-55 mm holds (a pitch in slices would shrink or grow)."""
    inside, outside = int(np.floor(55.0 / sz)), int(np.floor(55.0 / sz)) + 1
    assert _chain({20: 1.0, 20 + inside: 1.0}, n=100, sz=sz) == [20, 20 + inside]
    assert len(_chain({20: 1.0, 20 + outside: 1.0}, n=100, sz=sz)) == 1


@pytest.mark.parametrize("weak, taken", [(0.3, True), (0.29, False)])
def test_a_weak_disc_the_rhythm_asks_for_is_taken_from_disc_score_min_on(weak, taken):
    """Two strong discs 60 mm apart (beyond PITCH_MM: they cannot be neighbours) and a weak one
    half-way: at DISC_SCORE_MIN (0.3) it is a candidate and joins them (0.5 - 0.2 + 0.5 beats a
    lone disc's 0.5), below it the chain is one disc."""
    assert discs.DISC_SCORE_MIN == 0.3
    found = _chain({40: 1.0, 70: weak, 100: 1.0})
    assert found == ([40, 70, 100] if taken else [40])


@pytest.mark.parametrize("score, count", [(0.51, 2), (0.49, 0)])
def test_discs_must_score_beyond_disc_cost_to_be_kept(score, count):
    """Each disc costs DISC_COST (0.5): two discs of 0.51 make a chain worth 0.02; two of 0.49
    (candidates, above DISC_SCORE_MIN) are worth less than none."""
    assert discs.DISC_COST == 0.5
    assert len(_chain({50: score, 80: score})) == count


@pytest.mark.parametrize("upper, count", [(40, 3), (41, 2)])
def test_a_pitch_that_doubles_is_kept_and_one_that_doubles_and_more_is_cut(upper, count):
    """Three discs of 1.0 with pitches 20 and ``upper`` mm: the third disc gains 0.5 and costs
    |log(upper / 20)| / PITCH_CHANGE * 0.25, 0.495 at a doubling (kept) and 0.513 at 41 mm
    (a chain of two is better)."""
    assert discs.PITCH_CHANGE == 0.35
    assert len(_chain({40: 1.0, 60: 1.0, 60 + upper: 1.0})) == count


def test_a_disc_within_6_mm_of_the_columns_end_is_not_taken():
    """END_CLEAR_MM: a disc has a vertebra on both sides, so not within 6 mm of the defined
    score's ends."""
    score = np.full(60, np.nan)
    score[10:50] = 0.0
    axis, normals = np.full((60, 2), 5.0), np.tile([1.0, 0.0, 0.0], (60, 1))
    for z, found in ((16, True), (15, False), (43, True), (44, False)):
        s = score.copy()
        s[z] = 1.0
        assert bool(disc_chain(s, normals, axis, (1.0, 1.0, 1.0))) == found, z


# a disc's bodies and its valley --------------------------------------------------------------------


@pytest.mark.parametrize("half_gap, bodies", [(8, 1.0), (9, 0.0)])
def test_a_gap_in_the_mask_is_a_disc_only_with_bodies_within_9_mm_of_it(half_gap, bodies):
    """BODY_OFFSETS_MM reach 9 mm: a mask missing over 17 slices (1 mm) has a full disk of
    mask 9 mm above and below its middle (a disc), one missing over 19 none (a stretch of column
    the mask lost)."""
    assert discs.BODY_OFFSETS_MM == (3.0, 6.0, 9.0)
    fraction = np.ones((60, 30, 30), np.float32)
    fraction[30 - half_gap : 30 + half_gap + 1] = 0.0
    offsets = _disk_offsets(6.0, 1.0)
    found = _bodies_beside(
        fraction, np.array([30.0, 15.0, 15.0]), np.array([1.0, 0.0, 0.0]), offsets, np.ones(3)
    )
    assert found == pytest.approx(bodies)


@pytest.mark.parametrize("dip_hu", [45.0, 90.0])
def test_a_valley_counts_in_units_of_valley_scale_hu(dip_hu):
    """Within a full mask (no gap cue) a disc darker than its endplates by ``dip_hu`` scores
    dip_hu / VALLEY_SCALE_HU (150): 0.3 and 0.6."""
    assert discs.VALLEY_SCALE_HU == 150.0
    spacing = (1.5, 1.5, 1.5)
    mask = np.zeros((40, 24, 24), bool)
    yy, xx = np.mgrid[:24, :24]
    mask[:, (yy - 12) ** 2 + (xx - 12) ** 2 <= 8**2] = True
    hu = np.where(mask, 350.0, -100.0).astype(np.float32)
    hu[20][mask[20]] = 350.0 - dip_hu
    axis, radius = body_axis(mask, spacing)
    score, normals = disc_scores(hu, mask, axis, radius, spacing)
    assert score[20] == pytest.approx(dip_hu / 150.0, abs=0.01)
    assert abs(normals[20][0]) == pytest.approx(1.0, abs=1e-6)  # the axial plane
    assert np.nanmax(np.r_[score[8:15], score[26:32]]) < 0.05
