"""label_vertebrae on the shared real CT (Dice per level against TotalSegmentator's levels) and on
variants of it built here (flipped, prone, cropped, resampled), on the levels phantom (every level
and name, the transitional kinds warned about), and without any anchor (names None, a warning)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import hu_image
from scipy import ndimage as ndi

import spinevtk as sv
from spinevtk.data import spine_levels_phantom
from spinevtk.errors import ParameterError, SpinevtkWarning
from spinevtk.segment import dice

LUMBAR = ["L1", "L2", "L3", "L4", "L5"]


@pytest.fixture(scope="module")
def real_ct(real_abdomen_ct):
    """(HU (slices, rows, columns), reference labels, names by reference value) of the shared CT."""
    hu, labels, names, _ = real_abdomen_ct
    return hu, labels, names


image = hu_image


def level_dice(levels, reference, names):
    """Dice of each named level against the reference level of the same name."""
    out = {}
    for value, name in names.items():
        truth = reference == value
        if name in levels.voxels:
            out[name] = dice(levels.mask(name), truth)
        else:
            out[name] = 0.0
    return out


def test_levels_and_names_on_the_real_ct(real_ct):
    hu, reference, names = real_ct
    levels = sv.label_vertebrae(image(hu))
    scores = level_dice(levels, reference, names)
    # against TotalSegmentator: L1 0.84, L2-L5 0.85-0.87, T12 0.80, sacrum 0.77 here
    for name in LUMBAR:
        assert scores[name] >= 0.80, (name, scores)
    assert scores["T12"] >= 0.75 and scores["sacrum"] >= 0.70, scores
    assert agreement(levels, reference, names) >= 0.95
    assert levels.label_names() == ["T12", "L1", "L2", "L3", "L4", "L5", "sacrum"]
    # the reference's T11 is 76 voxels (2 mL) of its inferior processes in the top 3 slices, no body
    assert (reference == 8).sum() < 100
    assert levels.anchors == {"sacrum": True, "lowest_ribs": "T12"} and not levels.warnings
    # values follow the VerSe convention; centroids in patient mm go up the column
    assert {levels.value(n) for n in LUMBAR} == {20, 21, 22, 23, 24} and levels.value("sacrum") == 26
    z = [levels.centroids[n][2] for n in ["sacrum", "L5", "L4", "L3", "L2", "L1", "T12"]]
    assert np.all(np.diff(z) > 20.0), z
    assert 25.0 <= levels.volumes_ml["L3"] <= 100.0


def test_levels_with_a_given_mask_are_the_same(real_ct):
    hu, reference, names = real_ct
    img = image(hu)
    seg = sv.segment_spine(img)
    np.testing.assert_array_equal(sv.label_vertebrae(img, seg).array, sv.label_vertebrae(img).array)
    # the reference mask itself gives the reference's levels
    levels = sv.label_vertebrae(img, reference > 0)
    scores = level_dice(levels, reference, names)
    assert min(scores[n] for n in LUMBAR) >= 0.85, scores


@pytest.mark.parametrize("variant", ["flipped", "prone"])
def test_flipped_and_prone_give_the_same_levels(real_ct, variant):
    hu, reference, names = real_ct
    base = sv.label_vertebrae(image(hu)).array
    if variant == "flipped":
        index, direction = np.s_[:, :, ::-1], np.diag([-1.0, 1.0, 1.0])
    else:
        index, direction = np.s_[:, ::-1, ::-1], np.diag([-1.0, -1.0, 1.0])
    levels = sv.label_vertebrae(image(hu[index], direction=direction))
    np.testing.assert_array_equal(levels.array, base[index])


def test_cropped_to_the_thoracolumbar_junction_names_from_the_ribs(real_ct):
    """No sacrum in view: T12 (the lowest rib-bearing vertebra, L1 below it without ribs) names them."""
    hu, reference, names = real_ct
    crop = np.s_[60:]
    levels = sv.label_vertebrae(image(hu[crop]))
    assert levels.anchors.get("lowest_ribs") == "T12" and "sacrum" not in levels.anchors
    scores = level_dice(levels, reference[crop], names)
    for name in ["L1", "L2", "L3"]:
        assert scores[name] >= 0.80, scores
    assert "T12" in levels.voxels and scores["T12"] >= 0.70, scores


def test_cropped_without_an_anchor_numbers_the_levels_and_warns(real_ct):
    """L4 to L1 only: neither the sacrum nor a rib-bearing vertebra in view."""
    hu, reference, names = real_ct
    crop = np.s_[58:100]
    with pytest.warns(SpinevtkWarning, match="no anchor"):
        levels = sv.label_vertebrae(image(hu[crop]))
    assert set(levels.names.values()) == {None}
    assert levels.label_names()[0] == "1"  # numbered from the top
    # the unnamed levels are still the right vertebrae: each matches one reference level
    for value in levels.names:
        mask = levels.array == value
        overlap = np.bincount(reference[crop][mask], minlength=9)[1:]
        best = int(np.argmax(overlap)) + 1
        assert dice(mask, reference[crop] == best) >= 0.75, (value, names[best])


def test_resampled_finer_keeps_levels_and_names(real_ct):
    """1.5 mm in-plane and 1.5 mm slices (interpolated): a clinical grid."""
    hu, reference, names = real_ct
    fine = np.rint(ndi.zoom(hu.astype(np.float32), (2, 2, 2), order=1)).astype(np.int16)
    ref = ndi.zoom(reference, (2, 2, 2), order=0)
    levels = sv.label_vertebrae(image(fine, (1.5, 1.5, 1.5)))
    assert levels.label_names() == ["T12", "L1", "L2", "L3", "L4", "L5", "sacrum"]
    scores = level_dice(levels, ref, names)
    # the spine mask itself scores 0.75 on this blurred input (0.86 on the original): the levels
    # cannot be better than it, but where mask and reference agree the level must be the same
    assert min(scores[n] for n in LUMBAR) >= 0.70, scores
    assert agreement(levels, ref, names) >= 0.93


def agreement(levels, reference, names):
    """The fraction of the voxels in both our mask and the reference that get the same level name."""
    ours = levels.array
    both = (ours > 0) & (reference > 0)
    lookup = {name: value for value, name in levels.names.items()}
    same = np.zeros(both.shape, bool)
    for value, name in names.items():
        if name in lookup:
            same |= (reference == value) & (ours == lookup[name])
    return np.count_nonzero(same & both) / np.count_nonzero(both)


@pytest.mark.parametrize(
    "lumbar, warned", [(5, None), (6, "6 vertebrae without ribs"), (4, "4 vertebrae without ribs")]
)
def test_phantom_levels_names_and_transitional_anatomy(lumbar, warned):
    img, truth = spine_levels_phantom(lumbar=lumbar)
    with pytest.warns(SpinevtkWarning) if warned else _no_warning():
        levels = sv.label_vertebrae(img)
    if warned:
        assert any(warned in w for w in levels.warnings), levels.warnings
    nx, ny, nz = truth.dimensions
    true = np.asarray(truth["level"]).reshape(nz, ny, nx)
    true_values = sorted(set(np.unique(true).tolist()) - {0})
    assert len(levels.names) == len(true_values)
    # levels in the order of the truth's, bottom to top; with 5 lumbar the names are the truth's
    ours = sorted(levels.names, key=lambda v: levels.centroids[levels._key(v)][2])
    theirs = sorted(true_values, key=lambda v: np.nonzero(true == v)[0].mean())
    for mine, true_value in zip(ours, theirs):
        assert dice(levels.array == mine, true == true_value) >= 0.85, (levels.names[mine], true_value)
        if lumbar == 5:
            assert mine == true_value
    assert levels.names[ours[0]] == "sacrum"


class _no_warning:
    def __enter__(self):
        import warnings

        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        warnings.simplefilter("error", SpinevtkWarning)

    def __exit__(self, *exc):
        self._catch.__exit__(*exc)


def test_empty_mask_and_wrong_grid():
    img, truth = spine_levels_phantom(spacing=(4.0, 4.0, 4.0))
    nx, ny, nz = img.dimensions
    with pytest.warns(SpinevtkWarning, match="empty"):
        levels = sv.label_vertebrae(img, np.zeros((nz, ny, nx), bool))
    assert levels.names == {} and not levels.array.any()
    with pytest.raises(ParameterError, match="seg has shape"):
        sv.label_vertebrae(img, np.zeros((nz, ny, nx + 1), bool))


def _rotation_z(degrees):
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def test_each_levels_marrow_enclosed_in_its_sagittal_planes_joins_it_and_the_disc_between_stays_out():
    """fill_marrow: two bodies, each a cortex shell (front and back walls, two endplates) around
    marrow the mask left out, with a disc between them: each body's marrow takes its own label, the
    disc (enclosed by neither alone) stays 0; on a grid turned 30 degrees about the head-foot axis
    (no axis within 10 degrees of left-right) nothing changes."""
    from spinevtk.segment.levels.split import fill_marrow

    labels = np.zeros((40, 30, 20), np.int16)  # (z, y, x)
    for value, (z0, z1) in ((1, (22, 36)), (2, (4, 18))):
        labels[z0:z1, 5:25, 4:16] = value
        labels[z0 + 2 : z1 - 2, 7:23, 6:14] = 0  # the marrow the mask missed
    marrow_1 = np.zeros(labels.shape, bool)
    marrow_1[24:34, 7:23, 6:14] = True
    disc = np.zeros(labels.shape, bool)
    disc[18:22, 5:25, 4:16] = True
    filled = fill_marrow(labels.copy(), np.eye(3))
    assert np.all(filled[marrow_1] == 1) and np.all(filled[4 + 2 : 18 - 2, 7:23, 6:14] == 2)
    assert not filled[disc].any()
    assert np.array_equal(filled[labels > 0], labels[labels > 0])  # no level loses a voxel
    turned = fill_marrow(labels.copy(), _rotation_z(30.0))
    assert np.array_equal(turned, labels)


def test_the_levels_take_in_their_bodies_marrow_on_the_real_ct(real_ct):
    """On the shared abdomen the levels' bodies are filled in their sagittal planes: each lumbar
    level's Dice against TotalSegmentator at least what it is without the fill, and L1 0.85 or more."""
    import spinevtk.segment.levels as levels_module

    hu, reference, names = real_ct
    img = image(hu)
    with_fill = level_dice(sv.label_vertebrae(img), reference, names)
    plain = levels_module.fill_marrow
    try:
        levels_module.fill_marrow = lambda labels, direction: labels
        without = level_dice(sv.label_vertebrae(img), reference, names)
    finally:
        levels_module.fill_marrow = plain
    assert all(with_fill[n] >= without[n] - 1e-6 for n in LUMBAR), (with_fill, without)
    assert with_fill["L1"] >= 0.85 and with_fill["L1"] > without["L1"], (with_fill, without)


def test_a_thin_disc_on_thick_slices_is_a_ridge_and_a_tall_one_a_valley():
    """On 5 mm slices a slice near a thin disc samples both endplates: brighter than the marrow
    5-10 mm above and below (a ridge, not a valley); a slice inside a tall disc is darker (a
    valley, not a ridge); the marrow itself is neither, and ``either`` takes the larger."""
    from spinevtk.segment.levels.discs import either, ridge, valley

    spacing = (5.0, 1.5, 1.5)
    hu = np.full((20, 40, 40), 150.0, np.float32)  # cancellous bone
    hu[8] = 450.0  # a thin disc: its endplates' cortex in one slice
    hu[14] = 80.0  # a tall disc: the slice inside it
    normal = np.array([1.0, 0.0, 0.0])

    def at(z, cue):
        return cue(hu, np.array([z, 20.0, 20.0]), normal, 8.0, spacing)

    assert at(8, ridge) >= 250.0 and at(8, valley) < 0.0
    assert at(14, valley) >= 60.0 and at(14, ridge) < 0.0
    assert abs(at(4, ridge)) < 1.0 and abs(at(4, valley)) < 1.0
    assert at(8, either) == pytest.approx(at(8, ridge)) and at(14, either) == pytest.approx(at(14, valley))
