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

from spinevtk.segment import bone as bone_module
from spinevtk.segment import segment_spine
from spinevtk.segment.levels import anchors, discs, naming
from spinevtk.segment.levels.anchors import _longest_run, ribbed_levels, sacroiliac_contact
from spinevtk.segment.levels.discs import _bodies_beside, _disk_offsets, body_axis, disc_chain, disc_scores
from spinevtk.segment.levels.naming import consistent_anchors, name_levels
from spinevtk.segment.spine import canal, column
from spinevtk.segment.spine import frame as frame_module
from spinevtk.segment.spine.canal import (
    _body_prior,
    _canal_score,
    _column_run,
    _unpaired,
    canal_contrast,
    skull_above,
)
from spinevtk.segment.spine.column import _sacral_marrow, _vessels
from spinevtk.segment.spine.frame import _refine, _working_frame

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


@pytest.mark.parametrize(
    "gap, strength, chained",
    [(11, 1.0, True), (10, 1.0, False), (55, 1.0, True), (56, 1.0, True), (110, 1.0, True), (111, 1.0, False)]
    + [(55, 0.7, True), (56, 0.7, False)],
)
def test_two_discs_are_one_chain_with_a_pitch_within_11_to_55_mm_or_one_missed_between(
    gap, strength, chained
):
    """PITCH_MM = (11, 55) mm, both ends included: two discs that far apart are neighbours. Up to
    twice 55 mm they are linked over a disc missed between them, at MISSED_DISC_COST (0.25): two
    discs of 1.0 (each worth 0.5 beyond DISC_COST) are worth that, two of 0.7 are not (0.2 + 0.2 -
    0.25 is less than one of them alone); one slice nearer than 11 mm or farther than 110 mm, only
    one is taken (a lone disc is a chain of one)."""
    assert discs.PITCH_MM == (11.0, 55.0) and discs.MISSED_DISC_COST == 0.25
    found = _chain({50: strength, 50 + gap: strength})
    assert found == ([50, 50 + gap] if chained else [50])


@pytest.mark.parametrize("sz", [1.5, 3.0])
def test_the_pitch_range_is_in_mm_whatever_the_slice_spacing(sz):
    """At 1.5 and 3 mm slices the same 11-110 mm holds (a pitch in slices would shrink or grow)."""
    inside, outside = int(np.floor(110.0 / sz)), int(np.floor(110.0 / sz)) + 1
    assert _chain({20: 1.0, 20 + inside: 1.0}, n=120, sz=sz) == [20, 20 + inside]
    assert len(_chain({20: 1.0, 20 + outside: 1.0}, n=120, sz=sz)) == 1


@pytest.mark.parametrize("weak, taken", [(0.3, True), (0.29, False)])
def test_a_weak_disc_the_rhythm_asks_for_is_taken_from_disc_score_min_on(weak, taken):
    """Two strong discs 60 mm apart (beyond PITCH_MM: they cannot be neighbours) and a weak one
    half-way: at DISC_SCORE_MIN (0.3) it is a candidate and joins them (0.5 - 0.2 + 0.5 beats
    0.5 + 0.5 - 0.25 over a missed disc), below it the chain passes over it as a missed disc."""
    assert discs.DISC_SCORE_MIN == 0.3
    found = _chain({40: 1.0, 70: weak, 100: 1.0})
    assert found == ([40, 70, 100] if taken else [40, 100])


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


# the canal --------------------------------------------------------------------------------------


def _ring_slice(inner_mm, ring_hu=400.0, content_hu=20.0, n=72):
    """One 1 mm slice: a bone ring (``inner_mm`` to ``inner_mm`` + 3 mm from the centre) round
    soft ``content_hu``, and a vertebral body's block of bone 14-36 mm in front of the centre."""
    yy, xx = np.mgrid[:n, :n]
    c = n // 2
    distance = np.hypot(yy - c, xx - c)
    work = np.where((distance >= inner_mm) & (distance <= inner_mm + 3), ring_hu, content_hu)
    work = np.where(distance < inner_mm, content_hu, work)
    work[c - 36 : c - 14, c - 12 : c + 13] = np.maximum(work[c - 36 : c - 14, c - 12 : c + 13], 400.0)
    return work[None].astype(np.float32), c


@pytest.mark.parametrize("content, soft", [(109.0, True), (110.0, False), (-199.0, True), (-200.0, False)])
def test_the_canal_holds_soft_tissue_between_minus_200_and_110_hu(content, soft):
    """SOFT_HU = (-200, 110), both ends left out: a ring-enclosed centre of that HU (body in
    front, symmetric) scores 1 inside the range and 0 at its ends."""
    assert canal.SOFT_HU == (-200.0, 110.0)
    work, c = _ring_slice(8.0, content_hu=content)
    score, enclosed = _canal_score(work, 1.0)
    assert enclosed[0, c, c] == 1.0
    assert score[0, c, c] == pytest.approx(1.0 if soft else 0.0, abs=1e-6)


@pytest.mark.parametrize("ring_hu, closed", [(200.0, True), (199.0, False)])
def test_rays_stop_at_cortical_bone_from_200_hu(ring_hu, closed):
    """RAY_BONE_HU = 200: a ring of 200 HU stops every ray; at 199 HU only the rays towards the
    body's block (400 HU) meet bone."""
    work, c = _ring_slice(8.0, ring_hu=ring_hu)
    _, enclosed = _canal_score(work, 1.0)
    if closed:
        assert enclosed[0, c, c] == 1.0
    else:
        assert 0.1 <= enclosed[0, c, c] <= 0.5


@pytest.mark.parametrize("inner_mm, closed", [(24.5, True), (25.5, False)])
def test_a_ray_looks_for_bone_up_to_25_mm(inner_mm, closed):
    """_RAY_MM = 25 (a canal is 12-25 mm wide): a ring 24.5 mm away is met by all 16 rays, one
    25.5 mm away by none (the body's block was moved out of reach by the ring's size)."""
    n = 90
    yy, xx = np.mgrid[:n, :n]
    distance = np.hypot(yy - n // 2, xx - n // 2)
    work = np.where((distance >= inner_mm) & (distance <= inner_mm + 3), 400.0, 20.0)[None]
    _, enclosed = _canal_score(work.astype(np.float32), 1.0, symmetry=False)
    assert enclosed[0, n // 2, n // 2] == (1.0 if closed else 0.0)


def _run_of(along, enclosed=None):
    return _column_run(np.asarray(along, float), np.ones(len(along)) if enclosed is None else enclosed, 1.0)


@pytest.mark.parametrize("level, found", [(0.151, True), (0.149, False)])
def test_a_canal_whose_mean_score_is_below_0_15_is_no_column(level, found):
    """_MIN_MEAN_SCORE = 0.15: a 100 mm scan whose canal score is ``level`` throughout (present:
    above 0.08, closed all round)."""
    assert (_run_of(np.full(100, level)) == (0, 99)) == found
    assert (_run_of(np.full(100, level)) is None) != found


def test_a_column_needs_a_tenth_of_its_slices_closed_all_round_at_85_percent():
    """_CLOSED_RING = 0.85 and the tenth: of a run of n slices, ceil(n / 10) at 85% of the rays
    make a column, one fewer or all at 84% do not (a point beside one round bone)."""
    along = np.r_[np.zeros(20), np.ones(60), np.zeros(20)]
    z0, z1 = _run_of(along)
    n = z1 - z0 + 1
    need = int(np.ceil(0.1 * n))
    for closed, value, found in ((need, 0.85, True), (need - 1, 0.85, False), (need, 0.84, False)):
        enclosed = np.full(100, 0.5)
        enclosed[z0 : z0 + closed] = value
        assert (_run_of(along, enclosed) is not None) == found, (closed, value)


def _myelogram(slices, hu=250.0, nz=100, offset_mm=0.0, radius_mm=4.0):
    """A 1 mm grid with a straight canal at (20, 20) and a tube of ``hu`` (radius 4 mm, centred
    ``offset_mm`` to the left of the canal) over ``slices`` slices of ``nz`` from the 10th (clear
    of the run's ends, where the opening reflects): the contrast canal_contrast returns, or None."""
    work = np.zeros((nz, 40, 40), np.float32)
    yy, xx = np.mgrid[:40, :40]
    tube = (yy - 20) ** 2 + (xx - 20 - offset_mm) ** 2 <= radius_mm**2
    work[10 : 10 + slices, tube] = hu
    path = np.full((nz, 2), 20, np.intp)
    return canal_contrast(work, path, (0, nz - 1), (1.0, 1.0, 1.0)), tube


@pytest.mark.parametrize("hu, found", [(250.0, True), (249.0, False)])
def test_myelogram_contrast_starts_at_250_hu(hu, found):
    """CONTRAST_HU = 250 (brighter than the canal's bone): a tube of 60 mm at 250 HU is the
    sac's contrast, voxel for voxel; at 249 HU there is none."""
    assert canal.CONTRAST_HU == 250.0
    sac, tube = _myelogram(60, hu)
    if found:
        expected = np.zeros(sac.shape, bool)
        expected[10:70, tube] = True
        assert np.array_equal(sac, expected)
    else:
        assert sac is None


@pytest.mark.parametrize("slices, found", [(31, True), (30, False)])
def test_contrast_must_go_on_along_the_canal_for_30_mm(slices, found):
    """_CONTRAST_RUN_MM = 30 (bone beside the canal is broken by discs and gaps): an opening of
    31 slices at 1 mm (the odd length that holds 30 mm) keeps a tube of 31 slices, not 30."""
    sac, _ = _myelogram(slices, nz=60)
    assert (sac is not None) == found


@pytest.mark.parametrize("slices, found", [(40, True), (39, False)])
def test_the_scan_is_a_myelogram_with_contrast_in_40_percent_of_the_canal(slices, found):
    """_CONTRAST_SHARE = 0.4: contrast in 40 of the canal's 100 slices makes a myelogram, in 39
    it is something else (a vessel beside the canal)."""
    sac, _ = _myelogram(slices, nz=100)
    assert (sac is not None) == found


@pytest.mark.parametrize("offset_mm, found", [(7.0, True), (9.0, False)])
def test_only_contrast_within_6_mm_of_the_canals_centre_counts(offset_mm, found):
    """A 2 mm tube 5 mm from the centre at its nearest is the sac's; 7 mm from it, not."""
    sac, _ = _myelogram(60, offset_mm=offset_mm, radius_mm=2.0)
    assert (sac is not None) == found


@pytest.mark.parametrize("thickness, found", [(1, False), (3, True)])
def test_a_wall_along_the_canal_is_no_myelogram(thickness, found):
    """The sac fills the canal, a wall lines it: a plate of bone 300 HU bright, steady along all
    100 slices and 4 mm behind the canal's centre, is the sac's contrast only where some voxel of
    it has it on all four sides in its slice (3 voxels thick), not one voxel thick (the thoracic
    laminae, shingled one over the next, on the 3 mm working grid)."""
    work = np.zeros((100, 40, 40), np.float32)
    work[:, 24 : 24 + thickness, 14:27] = 300.0
    path = np.full((100, 2), 20, np.intp)
    sac = canal_contrast(work, path, (0, 99), (1.0, 1.0, 1.0))
    assert (sac is not None) == found


def _skull_work(voxels, hu=200.0, extra_mm=None, step=3.0):
    """A grid of ``step`` mm in-plane (3 mm slices, 30 x 50 x 50 at 3 mm), the canal's top at
    slice 5 and the centre: ``voxels`` bone voxels of ``hu`` 33-57 mm from the canal's axis,
    slice by slice from slice 6 on, and one more ``extra_mm`` to the left of the axis in slice 6
    where given."""
    n = 2 * int(round(75.0 / step))
    work = np.zeros((30, n, n), np.float32)
    yy, xx = np.mgrid[:n, :n]
    distance = np.hypot(yy - n // 2, xx - n // 2) * step
    band = np.argwhere((distance > 33.0) & (distance < 57.0))
    z, filled = 6, 0
    while filled < voxels:
        take = band[: voxels - filled]
        work[z, take[:, 0], take[:, 1]] = hu
        filled += len(take)
        z += 1
    if extra_mm is not None:
        work[6, n // 2, n // 2 + int(round(extra_mm / step))] = hu
    return work


def _skull(work, step=3.0):
    return skull_above(work, (work.shape[1] // 2,) * 2, 5, (3.0, step, step))


def test_a_skull_is_25_ml_of_bone_30_to_60_mm_from_the_canal():
    """SKULL_ML = 25: 926 voxels of 27 mm3 (25.0 mL) make a skull, 925 (24.98 mL) do not; bone
    at BONE_HU (130) counts, at 129 not."""
    assert canal.SKULL_ML == 25.0
    assert _skull(_skull_work(926)) and not _skull(_skull_work(925))
    assert _skull(_skull_work(926, hu=130.0)) and not _skull(_skull_work(926, hu=129.0))
    # with 3 x 1.825 x 1.825 mm voxels (10 mm3), 2500 hold exactly 25 mL: the edge itself counts
    step = np.sqrt(10.0 / 3.0)
    assert _skull(_skull_work(2500, step=step), step) and not _skull(_skull_work(2499, step=step), step)


@pytest.mark.parametrize("at_mm, counted", [(30.0, True), (60.0, True), (27.0, False), (63.0, False)])
def test_only_bone_in_the_30_to_60_mm_band_counts_for_the_skull(at_mm, counted):
    """925 voxels inside the band and one more ``at_mm`` from the canal's axis: it tips the
    volume over 25 mL only within 30-60 mm (the band's ends included)."""
    assert _skull(_skull_work(925, extra_mm=at_mm)) == counted


@pytest.mark.parametrize("first, counted", [(15, True), (16, False)])
def test_the_skull_is_looked_for_in_the_45_mm_above_the_canal(first, counted):
    """At 3 mm the 15 slices above the canal's top hold the 45 mm: bone from slice
    z_top + 15 on counts, from z_top + 16 on (48 mm up) not."""
    work = np.zeros((40, 50, 50), np.float32)
    yy, xx = np.mgrid[:50, :50]
    distance = np.hypot(yy - 25, xx - 25) * 3.0
    work[5 + first, (distance >= 30) & (distance <= 60)] = 200.0  # one slice: 33 mL
    assert skull_above(work, (25, 25), 5, (3.0, 3.0, 3.0)) == counted
    assert not skull_above(work, (25, 25), 39, (3.0, 3.0, 3.0))  # nothing above the last slice


# the column: vessels and the sacrum -----------------------------------------------------------


def _tube(slices, hu=300.0, sz=1.5, strut_hu=None):
    """A homogeneous bright tube (radius 9 mm) in 40 HU tissue on a (sz, 3, 3) mm grid of 60
    slices, over ``slices`` slices from the 10th; a stent's strut of ``strut_hu`` on its wall
    where given. (the array, the tube's voxels, the strut's index)"""
    work = np.full((60, 24, 24), 40.0, np.float32)
    yy, xx = np.mgrid[:24, :24]
    tube = np.zeros(work.shape, bool)
    tube[10 : 10 + slices, (yy - 12) ** 2 + (xx - 12) ** 2 <= 3**2] = True
    work[tube] = hu
    strut = (30, 12, 15)
    if strut_hu is not None:
        work[strut] = strut_hu
    return work, tube, strut


@pytest.mark.parametrize("slices, vessel", [(24, True), (23, False)])
def test_a_bright_tube_is_a_vessel_from_36_mm_along_the_body(slices, vessel):
    """VESSEL_LENGTH_MM = 36 (a vertebral body is 15-30 mm tall): at 1.5 mm, 24 slices of
    contrast-filled blood are a vessel, 23 (34.5 mm) are left to the bone."""
    assert column.VESSEL_LENGTH_MM == 36.0
    work, tube, _ = _tube(slices)
    found = _vessels(work, (1.5, 3.0, 3.0))
    if vessel:
        # the tube but the four corners of its 3 mm disk; grown by at most 3 slices at its ends
        # (two 6 mm growth steps of one slice each, its ring)
        assert found[tube].mean() >= 0.85 and not found[:7].any() and not found[13 + slices :].any()
    else:
        assert not found.any()


@pytest.mark.parametrize("hu, vessel", [(150.0, True), (145.0, False), (600.0, True), (610.0, False)])
def test_a_vessel_is_blood_of_150_to_600_hu(hu, vessel):
    """VESSEL_HU = (150, 600): a long homogeneous tube inside the range is a vessel, one just
    outside it (cancellous bone's dimmest, a cortex) is not."""
    assert column.VESSEL_HU == (150.0, 600.0)
    work, tube, _ = _tube(40, hu)
    assert _vessels(work, (1.5, 3.0, 3.0))[tube].any() == vessel


@pytest.mark.parametrize("strut_hu, inside", [(1200.0, True), (1150.0, False)])
def test_metal_on_a_vessels_wall_belongs_to_the_vessel_from_1200_hu(strut_hu, inside):
    """METAL_HU = 1200: a stent's strut on the wall is grown into the vessel; a voxel of 1150 HU
    (bone's cortex) is not."""
    assert column.METAL_HU == 1200.0
    work, tube, strut = _tube(40, strut_hu=strut_hu)
    found = _vessels(work, (1.5, 3.0, 3.0))
    assert found[tube].mean() >= 0.85
    assert found[strut] == inside


@pytest.mark.parametrize("below_mm, filled", [(90.0, True), (93.0, False)])
def test_the_sacrum_goes_on_at_most_90_mm_below_its_joints(below_mm, filled):
    """SACRUM_BELOW_JOINTS_MM = 90: a column (a ring round fatty marrow) that ends 90 mm below the
    lowest slice touching both iliac bones is a sacrum down to its end, and its marrow is filled
    there too; one that goes on 93 mm below (C1 under the occipital condyles) is filled only at
    the joints."""
    assert column.SACRUM_BELOW_JOINTS_MM == 90.0
    sz = 3.0
    below = int(round(below_mm / sz))
    nz, ny, nx = below + 3, 80, 120
    yy, xx = np.mgrid[:ny, :nx]
    distance = np.hypot(yy - 40, xx - 60)
    col = np.zeros((nz, ny, nx), bool)
    col[:] = (distance <= 14) & (distance >= 9)
    other = np.zeros((nz, ny, nx), bool)
    for start in (60 - 14 - 4 - 15, 60 + 14 + 4):
        other[below:, 30:50, start : start + 15] = True  # 300 mm2 each, the joints' slices
    centres = {z: (40, 60) for z in range(nz)}
    marrow = _sacral_marrow(col, other, np.ones(nz, bool), centres, (sz, 1.0, 1.0))
    hole = distance < 9
    assert all(np.array_equal(marrow[z], hole) for z in range(below, nz))
    assert all(np.array_equal(marrow[z], hole) == filled for z in range(below))


# the anchors: the sacroiliac joints, ribs, and their agreement -----------------------------------


def _stretch(first, last, nz=60):
    contact = np.zeros((nz, 4, 4), bool)
    contact[first : last + 1, 1:3, 1:3] = True
    return contact


@pytest.mark.parametrize(
    "first, last, kept",
    [(5, 13, True), (5, 12, False), (0, 24, True), (0, 23, False), (1, 9, True), (1, 8, False)],
)
def test_the_joints_span_9_mm_or_25_mm_where_the_scans_first_slice_cuts_them(first, last, kept):
    """JOINT_SPAN_MM = 9 and JOINT_CUT_SPAN_MM = 25 (1 mm slices): a stretch of contact from
    slice 5 is the joints from 9 slices on; one from the scan's first slice needs 25 (the iliac
    crests touch L5's transverse processes over 10-15 mm); from slice 1 the 9 mm hold again."""
    assert (anchors.JOINT_SPAN_MM, anchors.JOINT_CUT_SPAN_MM) == (9.0, 25.0)
    contact = _stretch(first, last)
    out = _longest_run(contact, 1.0)
    assert np.array_equal(out, contact if kept else np.zeros_like(contact))


def test_the_longest_stretch_of_joint_contact_is_kept_across_one_missing_slice():
    """Gaps of one slice are bridged (slices 5-15 with 10 missing beat 30-39), gaps of two are
    not (5-9 and 12-15 lose to 30-39); the missing slice stays without contact."""
    bridged = _stretch(5, 9) | _stretch(11, 15)
    assert np.array_equal(_longest_run(bridged | _stretch(30, 39), 1.0), bridged)
    split = _stretch(5, 9) | _stretch(12, 15)
    assert np.array_equal(_longest_run(split | _stretch(30, 39), 1.0), _stretch(30, 39))


@pytest.mark.parametrize("piece_top, joined", [(2, True), (1, False)])
def test_a_sacroiliac_contact_lies_at_most_10_mm_in_front_of_the_axis(piece_top, joined):
    """JOINT_FRONT_MM = 10: the column (rows 20-60 of 1 mm, its axis at row 40) touched on both
    sides by iliac bone (21 x 15 mm) in front of it; the piece's rows end 8 mm (the touch's
    reach across one column of voxels) before the contact's last row. Contacts from row 30 (10 mm
    in front of the axis) on count; a piece one row farther forward touches only rows a vessel
    could."""
    assert anchors.JOINT_FRONT_MM == 10.0
    nz, ny, nx = 14, 80, 120
    mask = np.zeros((nz, ny, nx), bool)
    mask[:, 20:61, 50:71] = True
    other = np.zeros_like(mask)
    other[3:, piece_top : piece_top + 21, 35:50] = True
    other[3:, piece_top : piece_top + 21, 71:86] = True
    axis = np.tile([40.0, 60.0], (nz, 1))
    contact = sacroiliac_contact(mask, other, axis, (1.0, 1.0, 1.0))
    if joined:
        rows = np.flatnonzero(contact.any(axis=(0, 2)))
        assert rows.tolist() == [30] and contact[3:].any(axis=(1, 2)).all() and not contact[:3].any()
    else:
        assert not contact.any()


@pytest.mark.parametrize(
    "seen, ribbed, unknown",
    [
        ({"left", "right"}, True, False),
        ({"left", "right cut"}, True, False),
        ({"left cut", "right"}, True, False),
        ({"left cut", "right cut"}, False, True),
        ({"left"}, False, True),
        ({"right cut"}, False, True),
        ({"cut"}, False, True),
        (set(), False, False),
    ],
)
def test_a_level_bears_ribs_with_a_whole_rib_on_one_side_and_a_rib_on_the_other(seen, ribbed, unknown):
    got_ribbed, got_unknown = ribbed_levels({3: seen})
    assert (3 in got_ribbed, 3 in got_unknown) == (ribbed, unknown)


def test_two_anchors_one_level_apart_are_both_kept_and_named_from_the_nearer():
    """TRANSITIONAL_LEVELS = 1: the sacrum at 1 and T12 at 8 (a sixth lumbar vertebra) agree
    within one level: both name levels, each its own side, and a warning says one more level."""
    assert naming.TRANSITIONAL_LEVELS == 1
    kept, warnings = consistent_anchors([("sacrum", 1), ("T12", 8)])
    assert kept == [("sacrum", 1), ("T12", 8)] and warnings == []
    names, _, warnings = name_levels(list(range(1, 12)), [("sacrum", 1), ("T12", 8)], doubtful=set())
    assert names[2] == "L5" and names[8] == "T12" and names[9] == "T11"
    assert len(warnings) == 1 and "1 more" in warnings[0]


def test_two_anchors_two_levels_apart_name_nothing():
    """Beyond TRANSITIONAL_LEVELS with no third anchor: a tie between anchors that disagree, so
    neither names anything, and each is warned about."""
    kept, warnings = consistent_anchors([("sacrum", 1), ("T12", 9)])
    assert kept == [] and len(warnings) == 2 and all("another anchor" in w for w in warnings)
    names, _, _ = name_levels(list(range(1, 12)), [("sacrum", 1), ("T12", 9)], doubtful=set())
    assert set(names.values()) == {None}


def test_the_anchor_two_levels_off_the_other_two_is_left_out():
    """Three anchors, T12 two levels off the sacrum and T1 (which agree): T12 names nothing."""
    kept, warnings = consistent_anchors([("sacrum", 1), ("T12", 9), ("T1", 18)])
    assert kept == [("sacrum", 1), ("T1", 18)]
    assert (
        len(warnings) == 1
        and "the T12 anchor (level 9)" in warnings[0]
        and "the other anchors" in warnings[0]
    )
    assert consistent_anchors([("T1", 4)]) == ([("T1", 4)], [])


def test_an_anchor_one_level_off_two_others_is_kept_with_them():
    """Within TRANSITIONAL_LEVELS each anchor supports the others: the sacrum one level off
    T12 and T1 (which agree) is kept too, without a warning."""
    assert consistent_anchors([("sacrum", 1), ("T12", 8), ("T1", 19)]) == (
        [("sacrum", 1), ("T12", 8), ("T1", 19)],
        [],
    )


# the frame's bone levels at full resolution -----------------------------------------------------


def _refined(block_hu, layer_hu=120.0):
    """A 30 mm cube at 1 mm, blocks of 3 mm on the working grid: the coarse mask is the block
    (image voxels 9-20 each way) of ``block_hu``; beside its +x face, within one working voxel of
    it (the refinement's reach), a 3 mm layer of ``layer_hu``. (refined mask, block, layer)"""
    values = np.zeros((30, 30, 30), np.float32)
    values[9:21, 9:21, 9:21] = block_hu
    values[9:21, 9:21, 21:24] = layer_hu
    work = _working_frame(values, (1.0, 1.0, 1.0), np.eye(3))
    assert work.factors == (3, 3, 3)
    mask = np.zeros(work.values.shape, bool)
    mask[3:7, 3:7, 3:7] = True
    empty = np.zeros_like(mask)
    refined = _refine(values, work, mask, empty, empty)
    block = np.zeros(values.shape, bool)
    block[9:21, 9:21, 9:21] = True
    layer = np.zeros(values.shape, bool)
    layer[9:21, 9:21, 21:24] = True
    return refined, block, layer


def test_bone_at_fine_bone_hu_is_redone_at_150_hu_and_soft_bone_beside_it_left_out():
    """FINE_BONE_HU = 150: a coarse mask whose bone reaches 150 HU at full resolution is redone
    there: exactly the block, the 120 HU layer beside it left out."""
    assert frame_module.FINE_BONE_HU == 150.0
    refined, block, _ = _refined(150.0)
    assert np.array_equal(refined, block)


def test_bone_short_of_fine_bone_hu_falls_back_to_soft_bone_hu():
    """At 149 HU the cortex does not close at FINE_BONE_HU (none of the coarse mask kept, below
    55%): SOFT_BONE_HU (100) then takes the block and the part of the 120 HU layer whose
    in-plane neighbours reach 100 HU too (its outer face is trimmed as a blurred rim)."""
    assert frame_module.SOFT_BONE_HU == 100.0
    refined, block, layer = _refined(149.0)
    assert refined[block].all() and not refined[~(block | layer)].any()
    assert 0.5 <= refined[layer].mean() < 1.0


@pytest.mark.parametrize("block_hu, whole", [(100.0, True), (99.0, False)])
def test_a_coarse_mask_below_soft_bone_hu_keeps_only_its_interior(block_hu, whole):
    """At SOFT_BONE_HU the coarse mask's boundary stays bone; below it only the interior of the
    working mask (cancellous bone enclosed on the working grid, whatever its HU) is kept."""
    refined, block, _ = _refined(block_hu, layer_hu=0.0)
    interior = np.zeros_like(block)
    interior[12:18, 12:18, 12:18] = True  # the coarse mask eroded by one working voxel
    assert np.array_equal(refined, block if whole else interior)


# method="bone": the bone floor and the body --------------------------------------------------------


def _two_blocks(bone_hu=400.0, body_hu=0.0):
    """Air, a body (a 36 mm cylinder of ``body_hu``), a large bone block in its front half and a
    smaller one in its back half, both across the midline (10 x 40 x 40 at 1 mm)."""
    values = np.full((10, 40, 40), -1000.0, np.float32)
    yy, xx = np.mgrid[:40, :40]
    values[:, (yy - 20) ** 2 + (xx - 20) ** 2 <= 18**2] = body_hu
    values[2:8, 6:15, 14:26] = bone_hu  # front: 648 voxels
    values[2:8, 25:32, 16:24] = bone_hu  # back: 336 voxels
    front = np.zeros(values.shape, bool)
    front[2:8, 6:15, 14:26] = True
    back = np.zeros(values.shape, bool)
    back[2:8, 25:32, 16:24] = True
    return values, front, back


@pytest.mark.parametrize("bone_hu, found", [(150.0, True), (149.0, False)])
def test_the_bone_method_finds_bone_from_150_hu(bone_hu, found):
    """BONE_FLOOR_HU = 150: bone at the floor is segmented (the back block, the column), bone
    1 HU below it leaves an empty mask with a warning naming the floor."""
    assert bone_module.BONE_FLOOR_HU == 150.0
    values, _, back = _two_blocks(bone_hu)
    result = segment_spine(values, method="bone")
    assert result.threshold.low_hu == 150.0
    if found:
        assert result.voxels == np.count_nonzero(back) and result.warnings == []
    else:
        assert result.empty and result.warnings == [
            "no voxel reaches the bone floor of 150 HU; the mask is empty"
        ]


@pytest.mark.parametrize("body_hu, column", [(-499.0, "back"), (-501.0, "front")])
def test_the_body_is_what_lies_above_minus_500_hu(body_hu, column):
    """AIR_HU = -500: a body of -499 HU is the patient's, whose back half holds the column (the
    smaller block behind); one of -501 is air, the body is then the largest bone itself and the
    front block is taken."""
    assert bone_module.AIR_HU == -500.0
    values, front, back = _two_blocks(body_hu=body_hu)
    result = segment_spine(values, method="bone")
    assert result.voxels == np.count_nonzero(back if column == "back" else front)


@pytest.mark.parametrize("rows", [0, 3, 6])
def test_the_canal_score_wants_a_quarter_of_bone_25_mm_in_front(rows):
    """The body cue: the share of bone in a 41 x 25 mm window centred 25 mm in front of the
    candidate, over 0.25 (a vertebral body's), clipped at 1. A ring alone (its front arc in the
    window) and a bone band of ``rows`` mm 40-45 mm in front: the score is that share / 0.25."""
    work, c = _ring_slice(8.0, n=100)
    work[0, c - 36 : c - 14] = 20.0  # no block: the body cue is only what is put here
    work[0, c - 45 : c - 45 + rows, c - 12 : c + 13] = 400.0
    window = work[0, c - 45 : c - 4, c - 12 : c + 13] >= canal.RAY_BONE_HU
    score, _ = _canal_score(work, 1.0)
    assert score[0, c, c] == pytest.approx(min(1.0, window.mean() / 0.25), abs=1e-4)
    assert score[0, c, c] < 1.0


def test_the_body_prior_is_nil_in_front_of_45_percent_of_the_depth_and_full_behind_60():
    """A body 80 mm deep (rows 10-89) and 300 mm wide: the weight rises from 0 at 45% of the
    depth to 1 at 60%, and falls off the midline as a Gaussian of sigma 12% of the width (36 mm);
    for a body 200 mm wide, the 30 mm floor."""
    for width, sigma in ((300, 36.0), (200, 30.0)):
        work = np.full((3, 100, width + 20), -1000.0, np.float32)  # (the body is opened in 3-D)
        work[:, 10:90, 10 : 10 + width] = 0.0
        weight, mid = _body_prior(work, 1.0)
        x0 = int(mid[1])
        assert mid[1] == pytest.approx(10 + (width - 1) / 2)
        lateral = np.exp(-0.5 * ((x0 - mid[1]) / sigma) ** 2)
        assert weight[1, 45, x0] == 0.0  # 44% of 79
        assert weight[1, 58, x0] == pytest.approx(lateral)  # 61%
        assert weight[1, 52, x0] == pytest.approx(lateral * (42 / 79 - 0.45) / 0.15)
        off = x0 + int(sigma)
        assert weight[1, 58, off] == pytest.approx(np.exp(-0.5 * ((off - mid[1]) / sigma) ** 2))


@pytest.mark.parametrize("away_mm, weight", [(15, 1.0), (22, 8 / 15), (30, 0.0)])
def test_a_candidate_with_a_twin_across_the_midline_is_one_of_a_pair_beyond_15_mm(away_mm, weight):
    """_unpaired: two equal candidates ``away_mm`` either side of the midline: full weight within
    15 mm, none for a perfect twin from 30 mm, linear between."""
    score = np.zeros((3, 20, 101), np.float32)
    score[:, 10, 50 - away_mm] = score[:, 10, 50 + away_mm] = 1.0
    out = _unpaired(score, np.full(3, 50.0), 1.0)
    assert out[1, 10, 50 + away_mm] == pytest.approx(weight, abs=1e-6)
    assert out[1, 10, 50 - away_mm] == pytest.approx(weight, abs=1e-6)


def test_an_asymmetric_ring_costs_a_factor_e_per_6_mm_of_mismatch():
    """The symmetry cue: exp(-mismatch / 6 mm), where the mismatch is the mean difference between
    each ray and its mirror image about the best of five near-sagittal planes. A ring 8 mm away
    on the right and 12 mm on the left is a few mm off its mirror image."""
    n = 100
    work, c = _ring_slice(8.0, n=n)
    yy, xx = np.mgrid[:n, :n]
    distance = np.hypot(yy - c, xx - c)
    left = (xx > c) & (distance <= 16)
    work[0][left] = 20.0
    work[0][left & (distance >= 12) & (distance <= 15)] = 400.0
    plain, _ = _canal_score(work, 1.0, symmetry=False)
    scored, _ = _canal_score(work, 1.0)
    rays = canal._ray_lengths(work >= canal.RAY_BONE_HU, 1.0, 25.0)[:, 0, c, c]
    mismatch = min(np.abs(rays - rays[m]).mean() for m in canal._MIRRORS)
    assert 1.5 <= mismatch <= 4.0 and plain[0, c, c] == pytest.approx(1.0)
    assert scored[0, c, c] == pytest.approx(np.exp(-mismatch / 6.0), rel=1e-5)


@pytest.mark.parametrize(
    "width, depth, slab",
    [(101.0, 14.0, True), (100.0, 14.0, False), (101.0, 101.0 / 7, False), (140.0, 19.9, True)],
)
def test_a_ct_table_is_over_half_the_body_wide_and_under_a_seventh_as_deep(width, depth, slab):
    """_slab_like: in a body 200 mm wide, a component wider than 100 mm and less deep than a
    seventh of its width is a CT table (left out of the column), both bounds strict."""
    from types import SimpleNamespace

    xr, yr = np.array([[0.0, width]]), np.array([[0.0, depth]])
    assert bool(bone_module._slab_like(xr, yr, SimpleNamespace(width=200.0))[0]) == slab


@pytest.mark.parametrize(
    "array_spacing, coarsest_mm, factors",
    [
        ((2.0, 1.9934, 2.0), 3.75, (1, 1, 1)),  # the rows had gone to 4 mm, the columns stayed 2 mm
        ((2.0, 1.9934, 2.0), None, (1, 2, 2)),  # one factor in-plane, from the mean spacing
        ((3.0, 0.75, 0.75), 3.75, (1, 4, 4)),
        ((1.5, 1.5, 1.5), 3.75, (2, 2, 2)),
        ((1.0, 0.977, 0.977), 3.75, (3, 3, 3)),
        ((3.0, 0.7, 1.4), 3.75, (1, 4, 2)),  # unequal pixels keep a factor each
    ],
)
def test_block_factors_keep_the_working_grid_square_in_plane(array_spacing, coarsest_mm, factors):
    from spinevtk.segment.spine.frame import _block_factors

    assert _block_factors(array_spacing, 3.0, (1, 2), coarsest_mm) == factors


@pytest.mark.parametrize("jump, lowest", [(8, 0), (10, 10), (-4, 10)])
def test_below_the_canal_the_bone_is_followed_three_reaches_behind(jump, lowest):
    """BELOW_RUN_REACH = 3: under the canal's run (from slice 20 down, 3 mm grid, reach 3 voxels)
    a midline bone that moves 8 voxels (24 mm) behind at slice 9 is followed down to slice 0 (the
    sacrum curving back, its blurred cortex below BONE_HU in between); 10 voxels behind, or 4 in
    front, it is lost and the centres end at slice 10."""
    from spinevtk.segment.spine.canal import _follow_midline_bone

    work = np.zeros((30, 50, 40), np.float32)
    work[10:20, 20, 18:23] = 300.0
    work[0:10, 20 + jump, 18:23] = 300.0
    path = np.full((30, 2), 20, np.intp)
    centres = _follow_midline_bone(work, path, 20, 29, (3.0, 3.0, 3.0))
    assert min(centres) == lowest, sorted(centres)
