"""method="spine" on the shared real CT and on variants of it built here (flipped, prone, oblique,
cropped, resampled, noisier, metal), scored by Dice against the reference transformed the same
way; the no-column cases give an empty mask with a warning."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import hu_image, shared_dicom
from scipy import ndimage as ndi

import spinevtk as sv
from spinevtk.data import spine_phantom
from spinevtk.errors import SpinevtkWarning
from spinevtk.segment import dice, segment_spine


@pytest.fixture(scope="module")
def real_ct(real_abdomen_ct):
    """(HU array (slices, rows, columns), reference spine mask, spacing) of the shared abdomen CT."""
    hu, labels, _, spacing = real_abdomen_ct
    return hu, labels > 0, spacing


image = hu_image


def scores(seg, truth):
    mask = seg.array.astype(bool)
    both = np.count_nonzero(mask & truth)
    return dice(mask, truth), both / max(1, np.count_nonzero(mask)), both / np.count_nonzero(truth)


def test_spine_is_the_default_and_finds_the_column_on_the_real_ct(real_ct):
    hu, truth, spacing = real_ct
    seg = segment_spine(image(hu, spacing))
    assert seg.method == "spine"
    d, precision, recall = scores(seg, truth)
    # Dice against TotalSegmentator (0.855 here); the bone method scores 0.39 (pelvis, femurs, ribs)
    assert d >= 0.85 and precision >= 0.83 and recall >= 0.83, (d, precision, recall)
    assert seg.confidence["found"] and seg.confidence["canal_length_mm"] >= 150.0
    assert seg.confidence["slices_fraction"] >= 0.7
    # nothing of the femoral heads or the pubis: the mask starts at the coccyx
    first = np.flatnonzero(seg.array.any(axis=(1, 2)))[0]
    assert first >= np.flatnonzero(truth.any(axis=(1, 2)))[0] - 2


def test_bone_method_is_kept_as_all_bone_of_the_column_component(real_ct):
    hu, truth, spacing = real_ct
    assert dice(segment_spine(image(hu, spacing), method="bone").array, truth) < 0.5


@pytest.mark.parametrize("variant", ["flipped", "prone"])
def test_flipped_and_prone_give_the_same_voxels(real_ct, variant):
    hu, truth, spacing = real_ct
    base = segment_spine(image(hu, spacing)).array
    if variant == "flipped":  # columns stored right to left, the direction matrix says so
        index, direction = np.s_[:, :, ::-1], np.diag([-1.0, 1.0, 1.0])
    else:  # prone: rows and columns reversed (a rotation of 180 degrees about the body axis)
        index, direction = np.s_[:, ::-1, ::-1], np.diag([-1.0, -1.0, 1.0])
    seg = segment_spine(image(hu[index], spacing, direction))
    np.testing.assert_array_equal(seg.array, base[index])
    assert dice(seg.array, truth[index]) >= 0.80


def rotated_about_z(values, truth, degrees):
    """Resample onto a grid turned about the body axis: an oblique direction matrix."""
    t = np.radians(degrees)
    rotation = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])
    centre = (np.array(values.shape[::-1]) - 1) / 2
    swap = np.eye(3)[::-1]
    matrix, offset = swap @ rotation @ swap, swap @ (centre - rotation @ centre)
    hu = ndi.affine_transform(values.astype(np.float32), matrix, offset=offset, order=1, cval=-1024)
    ref = ndi.affine_transform(truth.astype(np.uint8), matrix, offset=offset, order=0, cval=0) > 0
    return np.rint(hu).astype(np.int16), ref, rotation


def test_oblique_direction_matrix(real_ct):
    hu, truth, spacing = real_ct
    rotated, ref, direction = rotated_about_z(hu, truth, 20.0)
    img = image(rotated, spacing, direction)
    seg = segment_spine(img)
    assert seg.mask.dimensions == img.dimensions
    np.testing.assert_allclose(seg.mask.direction_matrix, direction)
    np.testing.assert_allclose(seg.mask.bounds, img.bounds)
    assert dice(seg.array, ref) >= 0.68


@pytest.mark.parametrize(
    "name, crop, floor",
    [
        ("lumbar and lower thoracic only", np.s_[45:], 0.85),
        ("thoracolumbar junction only", np.s_[70:], 0.85),
        ("six slices of L2", np.s_[70:76], 0.85),
        ("sacrum and pelvis only", np.s_[5:45], 0.62),  # the sacral canal shows over 33 mm only
    ],
)
def test_partial_fields_of_view(real_ct, name, crop, floor):
    hu, truth, spacing = real_ct
    seg = segment_spine(image(hu[crop], spacing))
    assert dice(seg.array, truth[crop]) >= floor, name


def test_finer_in_plane_spacing(real_ct):
    """The real CT interpolated to 1.5 mm in-plane (a clinical grid, without the sharpness)."""
    hu, truth, spacing = real_ct
    fine = np.rint(ndi.zoom(hu.astype(np.float32), (1, 2, 2), order=1)).astype(np.int16)
    ref = ndi.zoom(truth.astype(np.uint8), (1, 2, 2), order=0) > 0
    seg = segment_spine(image(fine, (1.5, 1.5, 3.0)))
    assert dice(seg.array, ref) >= 0.78


def test_thicker_and_thinner_slices(real_ct):
    """6 mm slices (pairs averaged, the reference where half a pair is spine) and 1.5 mm slices
    (interpolated): the slice spacing a scan comes with is anywhere from 0.5 to 5 mm and more."""
    hu, truth, spacing = real_ct
    n = hu.shape[0] // 2 * 2
    thick = np.rint(hu[:n].reshape(n // 2, 2, *hu.shape[1:]).mean(axis=1)).astype(np.int16)
    thick_ref = truth[:n].reshape(n // 2, 2, *truth.shape[1:]).mean(axis=1) >= 0.5
    assert dice(segment_spine(image(thick, (3.0, 3.0, 6.0))).array, thick_ref) >= 0.75
    thin = np.rint(ndi.zoom(hu.astype(np.float32), (2, 1, 1), order=1)).astype(np.int16)
    thin_ref = ndi.zoom(truth.astype(np.uint8), (2, 1, 1), order=0) > 0
    assert dice(segment_spine(image(thin, (3.0, 3.0, 1.5))).array, thin_ref) >= 0.78


def test_noise_and_metal(real_ct):
    hu, truth, spacing = real_ct
    rng = np.random.default_rng(0)
    noisy = np.clip(hu + rng.normal(0.0, 40.0, hu.shape), -1024, 3071).astype(np.int16)
    assert dice(segment_spine(image(noisy, spacing)).array, truth) >= 0.80
    metal = hu.astype(np.float32)
    z = int(np.flatnonzero(truth.any(axis=(1, 2)))[-30])
    ys, xs = np.nonzero(truth[z])
    cy, cx = int(ys.mean()), int(xs.mean())
    for side in (-1, 1):  # two pedicle screws at 3071 HU, with streaks across the slice
        for k in range(8):
            metal[z - 1 : z + 2, cy - k, cx + side * (3 + k // 2)] = 3071
    metal[z, cy - 6 : cy + 2, :] += 400 * np.sin(np.arange(hu.shape[2]) / 1.3)
    metal = np.clip(metal, -1024, 3071).astype(np.int16)
    assert dice(segment_spine(image(metal, spacing)).array, truth) >= 0.83


def with_aorta(values, truth, level_hu=280.0, radius_mm=11.0, stent=True, seed=0):
    """A contrast-filled aorta (a homogeneous bright tube, 280 HU) flush against the front of the
    vertebral bodies from L4 up, optionally with a stent graft's struts (3071 HU) in its wall."""
    out = values.astype(np.float32)
    rng = np.random.default_rng(seed)
    nz, ny, nx = values.shape
    yy, xx = np.mgrid[:ny, :nx]
    tube = np.zeros(values.shape, bool)
    front = None
    for z in range(int(np.flatnonzero(truth.any(axis=(1, 2)))[0]) + 35, nz):
        ys, xs = np.nonzero(truth[z])
        if ys.size:  # discs have no reference voxels: the tube keeps its last position there
            column = int(np.median(xs))
            front, centre_x = np.flatnonzero(truth[z, :, column]).min(), column + 2.0
        if front is None:
            continue
        r2 = ((yy - (front - radius_mm / 3.0)) ** 2 + (xx - centre_x) ** 2) * 9.0
        tube[z] = (r2 <= radius_mm**2) & ~truth[z]  # flush against the bone, never in it
        out[z][tube[z]] = level_hu + rng.normal(0.0, 20.0, int(tube[z].sum()))
        if stent:
            wall = tube[z] & (r2 > (radius_mm - 3.0) ** 2) & (rng.random(tube[z].shape) < 0.4)
            out[z][wall] = 3071.0
    return np.clip(out, -1024, 3071).astype(np.int16), tube


def test_contrast_aorta_and_stent_flush_against_the_spine_are_left_out(real_ct):
    hu, truth, spacing = real_ct
    values, tube = with_aorta(hu, truth)
    assert not (tube & truth).any() and tube.sum() > 2000
    mask = segment_spine(image(values, spacing)).array.astype(bool)
    # the bone method takes all of the tube, the spine method without its vessel step 70%;
    # with it, 11% is left (the partial-volume contact with the bodies)
    assert np.count_nonzero(mask & tube) <= 0.15 * tube.sum()
    assert dice(mask, truth) >= 0.82


def test_without_the_sacral_marrow_step_the_alae_are_missed(real_ct, real_abdomen_ct):
    """The sacrum's fatty marrow is what the sacral step adds: a third of the sacrum's voxels."""
    from spinevtk.segment._input import _Volume
    from spinevtk.segment.spine import Steps, spine_mask

    hu, truth, spacing = real_ct
    volume = _Volume(hu, spacing, (0.0, 0.0, 0.0), np.eye(3))
    sacrum = real_abdomen_ct[1] == 1
    found = {}
    for fill in (True, False):
        mask, _, _ = spine_mask(volume, steps=Steps(sacral_fill=fill))
        found[fill] = np.count_nonzero(mask & sacrum) / np.count_nonzero(sacrum)
    assert found[True] >= 0.70 and found[True] - found[False] >= 0.15, found


def test_phantom_still_above_095():
    img, truth = spine_phantom(shape=(40, 256, 256), spacing=(1.5, 1.5, 3.0), seed=1)
    assert dice(segment_spine(img), truth) >= 0.95


def test_no_column_gives_an_empty_mask_and_a_warning():
    """A body with two bone rods beside where a spine would be, and no canal."""
    yy, xx = np.mgrid[:128, :128]
    inside = ((yy - 64) / 40.0) ** 2 + ((xx - 64) / 55.0) ** 2 <= 1
    values = np.where(inside, 40.0, -1000.0)[None].repeat(30, axis=0)
    values += np.random.default_rng(0).normal(0.0, 15.0, values.shape)
    for cx in (34, 94):
        values[:, (yy - 64) ** 2 + (xx - cx) ** 2 <= 36] = 700.0
    with pytest.warns(SpinevtkWarning, match="no spinal canal"):
        seg = segment_spine(image(values.astype(np.float32)))
    assert seg.empty and not seg.confidence["found"]
    assert seg.confidence["canal_length_mm"] == 0.0


@pytest.mark.parametrize(
    "series, index", [("philips_exam/S2010", None), ("philips_exam/S2020", None), ("philips_tilt", 1)]
)
def test_head_ct_has_no_column(series, index):
    """The shared Philips head-phantom exams (5 mm, 1 mm, and tilted 18.5 degrees): no canal runs
    along them, so the mask is empty and said to be."""
    img = sv.read_dicom(shared_dicom(series), series=index)
    with pytest.warns(SpinevtkWarning, match="no spinal canal"):
        seg = segment_spine(img)
    assert seg.empty and not seg.confidence["found"]


def test_patient_rolled_on_the_table(real_ct):
    """The anatomy turned 20 degrees about the body axis inside an axial grid (the direction
    matrix says nothing of it): the canal's symmetry is looked for about turned planes too."""
    hu, truth, spacing = real_ct
    rolled, ref, _ = rotated_about_z(hu, truth, 20.0)
    seg = segment_spine(image(rolled, spacing))
    assert seg.confidence["found"] and seg.confidence["canal_length_mm"] >= 150.0
    assert dice(seg.array, ref) >= 0.72


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_plane_filling_equals_scipy_slice_by_slice(axis):
    from spinevtk.segment.spine import _fill_planes

    rng = np.random.default_rng(axis)
    for _ in range(10):
        mask = rng.random((5, 17, 23)) < rng.uniform(0.3, 0.7)
        expected = np.moveaxis(
            np.stack([ndi.binary_fill_holes(p) for p in np.moveaxis(mask, axis, 0)]), 0, axis
        )
        np.testing.assert_array_equal(_fill_planes(mask, axis), expected)
