"""Spine segmentation: accuracy against the phantom's truth, the paper's pipeline voxel for voxel,
geometry, and the hard cases of issue 3."""

from __future__ import annotations

import warnings
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import pyvista as pv
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage as ndi
from skimage.filters import threshold_otsu

from spinevtk import normalize
from spinevtk.data import spine_phantom
from spinevtk.errors import ParameterError, SpinevtkWarning
from spinevtk.segment import METHODS, Segmentation, dice, mask_to_surface, segment_spine

SHARED = Path(__file__).parents[1] / ".." / "shared"
S2020 = SHARED / "data" / "dicom" / "philips_exam" / "S2020"
BOX = np.ones((3, 3, 3), bool)


# --------------------------------------------------------------------------------------------
# The plain pipeline the paper describes, kept here as the reference for method="paper"
# --------------------------------------------------------------------------------------------
def reference_paper(hu, structure=BOX, connectivity=1):
    """normalize (eq. 2) -> Otsu (eq. 3) -> largest component (eq. 4) -> opening, closing (eq. 5).

    Otsu's threshold t from skimage is the top of the lower class, so eq. (3)'s V >= tau is
    V > t. The closing runs on the mask padded with background as wide as the element's radius:
    unpadded, scipy's binary_closing erodes the mask where it touches the array's border.
    """
    v = normalize(hu)
    b = v > threshold_otsu(v.reshape(-1))  # flat: no "looks like RGB" guess
    labels, _ = ndi.label(b, ndi.generate_binary_structure(3, connectivity))
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    s = labels == np.argmax(sizes)
    opened = ndi.binary_opening(s, structure)
    pad = [(n // 2, n // 2) for n in structure.shape]
    closed = ndi.binary_closing(np.pad(opened, pad), structure)
    return closed[tuple(slice(p, n - p) for (p, _), n in zip(pad, closed.shape))]


def labelling(way):
    """Force the run-linking labeller ("runs") or scipy's, which it falls back to ("scipy")."""
    return mock.patch("spinevtk.segment.runs._MAX_RUN_FRACTION", {"runs": np.inf, "scipy": -1.0}[way])


def hu_of(img):
    nx, ny, nz = img.dimensions
    return np.asarray(img.active_scalars).reshape(nz, ny, nx)


def with_values(values, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), direction=np.eye(3)):
    nz, ny, nx = values.shape
    img = pv.ImageData(dimensions=(nx, ny, nz), spacing=spacing, origin=origin, direction_matrix=direction)
    img.point_data["HU"] = values.reshape(-1)
    img.set_active_scalars("HU")
    return img


def regions(shape, spacing):
    """Truth, the table and the extra bones (ribs, iliac wings) of the noiseless phantom, as bool."""
    _, truth = spine_phantom(shape, spacing=spacing, noise=False, blur=False)
    truth = hu_of(truth).astype(bool)
    full = hu_of(spine_phantom(shape, spacing=spacing, noise=False, blur=False)[0])
    no_table = hu_of(spine_phantom(shape, spacing=spacing, noise=False, blur=False, table=False)[0])
    table = full != no_table
    extra = (no_table >= 150) & ~truth  # bone-like HU that is not the vertebral column
    return truth, table, extra


@pytest.fixture(scope="module")
def realistic():
    """(40, 256, 256) at 1.5 x 1.5 x 3 mm: a 384 mm field, the phantom's real adult anatomy."""
    shape, spacing = (40, 256, 256), (1.5, 1.5, 3.0)
    img, truth = spine_phantom(shape, spacing=spacing)
    return img, truth, regions(shape, spacing)


@pytest.fixture(scope="module")
def small():
    img, truth = spine_phantom((12, 96, 96), spacing=(4.0, 4.0, 3.0))
    return img, truth


# --------------------------------------------------------------------------------------------
# Accuracy against truth
# --------------------------------------------------------------------------------------------
def test_bone_dice_on_realistic_phantom(realistic):
    img, truth, _ = realistic
    seg = segment_spine(img, "bone")
    assert seg.method == "bone"
    assert dice(seg.mask, truth) >= 0.95
    assert seg.warnings == []


def test_bone_rejects_table_and_extra_bones(realistic):
    img, _, (truth, table, extra) = realistic
    assert table.sum() > 1000 and extra.sum() > 1000  # the phantom does have them
    mask = segment_spine(img, "bone").array.astype(bool)
    assert not (mask & table).any()
    assert not (mask & extra).any()
    assert (mask & truth).sum() >= 0.97 * truth.sum()


def test_bone_at_paper_size():
    """40 x 512 x 512 at 0.75 mm, the paper's size: Dice and the rejected bones."""
    shape, spacing = (40, 512, 512), (0.75, 0.75, 3.0)
    img, truth = spine_phantom(shape, spacing=spacing)
    seg = segment_spine(img, "bone")
    _, table, extra = regions(shape, spacing)
    mask = seg.array.astype(bool)
    assert dice(mask, truth) >= 0.95
    assert not (mask & (table | extra)).any()
    assert 250 < seg.threshold.hu < 800 and seg.threshold.low_hu == 150


def test_paper_method_finds_the_body_not_the_spine(realistic):
    """Otsu on a body CT splits air from tissue: the largest component is the body (documented)."""
    img, truth, (truth_clean, table, _) = realistic
    seg = segment_spine(img, "paper")
    mask = seg.array.astype(bool)
    clean = hu_of(spine_phantom((40, 256, 256), spacing=(1.5, 1.5, 3.0), noise=False, blur=False)[0])
    labels, _ = ndi.label(clean > -500)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    body = labels == np.argmax(sizes)
    assert dice(mask, body) > 0.98
    assert (mask & truth_clean).sum() == truth_clean.sum()  # the spine is inside it
    assert not (mask & table).any()  # the table is a separate, smaller component
    assert dice(seg.mask, truth) < 0.1
    assert -900 < seg.threshold.hu < -300  # an air/tissue threshold, not a bone one


def test_bone_on_tilted_and_anisotropic_geometry():
    """Selection works in patient coordinates: a sheared (gantry-tilt) direction keeps the result."""
    img, truth = spine_phantom((24, 256, 256), spacing=(1.5, 1.5, 3.0))
    tilt = np.deg2rad(15)
    sheared = np.array([[1, 0, 0], [0, 1, np.sin(tilt)], [0, 0, np.cos(tilt)]])
    tilted = with_values(hu_of(img), spacing=(1.4, 1.6, 2.5), origin=(-180, -200, 40), direction=sheared)
    seg = segment_spine(tilted, "bone")
    assert dice(seg.mask, truth) >= 0.95


# --------------------------------------------------------------------------------------------
# method="paper" voxel for voxel against the reference
# --------------------------------------------------------------------------------------------
def test_paper_identical_to_reference(small):
    img, _ = small
    seg = segment_spine(img, "paper")
    expected = reference_paper(hu_of(img))
    assert expected.any()
    np.testing.assert_array_equal(seg.array, expected.astype(np.uint8))
    v = normalize(hu_of(img))
    assert seg.threshold.normalized == threshold_otsu(v) + 1
    assert (v[hu_of(img) >= seg.threshold.hu] >= seg.threshold.normalized).all()


def test_paper_identical_to_reference_on_realistic_phantom(realistic):
    img, _, _ = realistic
    np.testing.assert_array_equal(segment_spine(img, "paper").array.astype(bool), reference_paper(hu_of(img)))


def test_paper_keeps_border_slices_where_unpadded_closing_would_not(small):
    """The decided border rule: closing never removes voxels, unlike scipy's unpadded closing."""
    img, _ = small
    mask = segment_spine(img, "paper").array.astype(bool)
    v = normalize(hu_of(img))
    labels, _ = ndi.label(v > threshold_otsu(v))
    opened = ndi.binary_opening(labels == np.argmax(np.bincount(labels.ravel())[1:]) + 1, BOX)
    unpadded = ndi.binary_closing(opened, BOX)
    assert (mask >= opened).all()  # extensive
    assert mask[0].any() and mask[-1].any()
    assert not unpadded[0].any() and not unpadded[-1].any()  # scipy erodes the first and last slice
    np.testing.assert_array_equal(mask[1:-1, 1:-1, 1:-1], unpadded[1:-1, 1:-1, 1:-1])


LEVELS = st.sampled_from([-1000, -100, 0, 40, 250, 700, 1000])


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arrays(np.int16, st.tuples(st.integers(1, 6), st.integers(3, 9), st.integers(3, 9)), elements=LEVELS),
    st.sampled_from([1, 2, 3]),
    st.sampled_from(["box", "cross", "flat"]),
    st.sampled_from(["runs", "scipy"]),
)
def test_paper_matches_reference_on_random_volumes(values, connectivity, element, way):
    assume(values.min() != values.max())
    structure = {"box": BOX, "cross": ndi.generate_binary_structure(3, 1), "flat": np.ones((1, 3, 3), bool)}[
        element
    ]
    with warnings.catch_warnings(), labelling(way):
        warnings.simplefilter("ignore", SpinevtkWarning)
        seg = segment_spine(values, "paper", connectivity=connectivity, structure=structure)
    expected = reference_paper(values, structure, connectivity)
    np.testing.assert_array_equal(seg.array.astype(bool), expected)
    assert seg.empty == (not expected.any())


@settings(max_examples=40, deadline=None)
@given(arrays(np.int16, st.tuples(st.integers(2, 6), st.integers(3, 9), st.integers(3, 9)), elements=LEVELS))
def test_paper_fill_holes_matches_binary_fill_holes(values):
    assume(values.min() != values.max())
    with warnings.catch_warnings(), labelling("runs"):
        warnings.simplefilter("ignore", SpinevtkWarning)
        seg = segment_spine(values, "paper", structure=np.ones((1, 1, 1), bool), fill_holes=True)
    plain = reference_paper(values, np.ones((1, 1, 1), bool))
    np.testing.assert_array_equal(seg.array.astype(bool), ndi.binary_fill_holes(plain))


@settings(max_examples=150, deadline=None)
@given(
    arrays(bool, st.tuples(st.integers(1, 5), st.integers(1, 7), st.integers(1, 9)), elements=st.booleans()),
    st.sampled_from([1, 2, 3]),
    st.sampled_from(["runs", "scipy"]),
)
def test_run_labels_are_scipy_labels(mask, connectivity, way):
    """The components found on runs of voxels are scipy's, numbered the same way."""
    from spinevtk.segment import _Runs

    with labelling(way):
        runs = _Runs.of(mask).link(connectivity)
    labels = np.zeros(mask.size, int)
    for start, length, comp in zip(runs.starts, runs.length, runs.comp):
        labels[start : start + length] = comp + 1
    expected, count = ndi.label(mask, ndi.generate_binary_structure(3, connectivity))
    assert runs.count == count
    np.testing.assert_array_equal(labels.reshape(mask.shape), expected)


def test_paper_roi_is_the_cropped_volume(small):
    img, _ = small
    roi = (slice(2, 10), slice(10, 80), slice(5, 90))
    seg = segment_spine(img, "paper", roi=roi)
    expected = np.zeros(hu_of(img).shape, bool)
    expected[roi] = reference_paper(hu_of(img)[roi])
    np.testing.assert_array_equal(seg.array.astype(bool), expected)


def test_bone_roi_mask_limits_the_result(realistic):
    img, truth, _ = realistic
    roi = np.zeros(hu_of(img).shape, bool)
    roi[:, :, :128] = True  # the patient's right half
    mask = segment_spine(img, "bone", roi=roi).array.astype(bool)
    assert mask.any() and not mask[:, :, 128:].any()


# --------------------------------------------------------------------------------------------
# Result, geometry and surface
# --------------------------------------------------------------------------------------------
TILTED = np.array([[np.cos(0.3), -np.sin(0.3), 0.0], [np.sin(0.3), np.cos(0.3), 0.25], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("method", ["paper", "bone"])  # "spine": tests/test_segment_spine.py
@pytest.mark.parametrize(
    "geometry",
    [
        {"spacing": (0.6, 0.9, 2.5), "origin": (-10.0, 5.0, 300.0), "direction": np.eye(3)},
        {"spacing": (0.7, 0.7, 3.0), "origin": (1.0, 2.0, 3.0), "direction": TILTED},
    ],
)
def test_mask_has_the_image_geometry(small, method, geometry):
    img = with_values(hu_of(small[0]), **geometry)
    seg = segment_spine(img, method)
    assert isinstance(seg, Segmentation)
    assert seg.mask.dimensions == img.dimensions
    np.testing.assert_allclose(seg.mask.spacing, img.spacing)
    np.testing.assert_allclose(seg.mask.origin, img.origin)
    np.testing.assert_allclose(seg.mask.direction_matrix, img.direction_matrix)
    np.testing.assert_allclose(seg.mask.bounds, img.bounds)
    assert seg.mask.point_data["mask"].dtype == np.uint8
    assert set(np.unique(seg.array)) <= {0, 1}
    assert not seg.empty


def test_result_reports_thresholds_components_and_timings(realistic):
    img, _, _ = realistic
    seg = segment_spine(img, "bone")
    assert seg.threshold.low_hu <= seg.threshold.hu
    assert 0 < seg.threshold.normalized < 255
    assert seg.components >= seg.kept >= 1
    steps = [k for k in seg.timings if k != "total"]
    assert {"threshold", "label", "opening", "closing", "fill"} <= set(steps)
    assert all(t >= 0 for t in seg.timings.values())
    assert seg.timings["total"] == pytest.approx(sum(seg.timings[k] for k in steps))
    assert seg.parameters["structure_shape"] == (1, 3, 3)  # 3 mm slices: 1 voxel along z
    assert "bone" in repr(seg)


def test_bone_mask_is_solid(realistic):
    img, _, _ = realistic
    mask = segment_spine(img, "bone").array.astype(bool)
    np.testing.assert_array_equal(mask, ndi.binary_fill_holes(mask))


def test_mask_to_surface_is_closed_and_in_world_coordinates():
    values = np.zeros((6, 7, 8), np.uint8)
    values[1:4, 2:7, 0:3] = 1  # touches the x = 0 and y = ny - 1 faces
    img = with_values(values, spacing=(0.5, 1.0, 2.0), origin=(10.0, -5.0, 3.0), direction=TILTED)
    surface = mask_to_surface(img)
    assert surface.n_points > 0 and surface.n_open_edges == 0
    index = np.linalg.solve(TILTED, (np.asarray(surface.points) - img.origin).T).T / img.spacing
    np.testing.assert_allclose(index.min(0), [-0.5, 1.5, 0.5], atol=1e-5)
    np.testing.assert_allclose(index.max(0), [2.5, 6.5, 3.5], atol=1e-5)
    assert surface.volume == pytest.approx(
        values.sum() * 0.5 * 1.0 * 2.0 * abs(np.linalg.det(TILTED)), rel=0.35
    )


def test_mask_to_surface_of_a_segmentation_and_of_nothing(small):
    seg = segment_spine(small[0], "bone")
    surface = mask_to_surface(seg)
    assert surface.n_cells > 0
    lo, hi = np.array(surface.bounds[::2]), np.array(surface.bounds[1::2])
    assert (lo >= np.array(small[0].bounds[::2]) - 4).all() and (
        hi <= np.array(small[0].bounds[1::2]) + 4
    ).all()
    empty = with_values(np.zeros((3, 4, 5), np.uint8))
    with pytest.warns(SpinevtkWarning, match="empty"):
        assert mask_to_surface(empty).n_points == 0


# --------------------------------------------------------------------------------------------
# Hard cases: each a clear result or a clear error
# --------------------------------------------------------------------------------------------
def expect_empty(values, method, match, **options):
    with pytest.warns(SpinevtkWarning, match=match):
        seg = segment_spine(values, method, **options)
    dims = values.dimensions if isinstance(values, pv.ImageData) else values.shape[::-1]
    assert seg.empty and seg.mask.dimensions == dims
    assert any(match in w for w in seg.warnings)
    return seg


@pytest.mark.parametrize("method", ["paper", "bone"])
def test_constant_volume(method):
    seg = expect_empty(np.full((4, 10, 12), 40, np.int16), method, "constant")
    assert np.isnan(seg.threshold.hu)


@pytest.mark.parametrize("method", ["paper", "bone"])
def test_all_air(method):
    air = (-1000 + np.random.default_rng(0).normal(0, 20, (6, 32, 32))).astype(np.int16)
    expect_empty(air, method, "opening removed" if method == "paper" else "bone floor")


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_nan_and_inf_are_left_out(small, dtype):
    hu = hu_of(small[0]).astype(dtype)
    bad = hu.copy()
    bad[0, 0, 0], bad[5, 40, 40], bad[6, 50, 50] = np.nan, np.inf, -np.inf
    for method in ("paper", "bone"):
        with pytest.warns(SpinevtkWarning, match="NaN/inf"):
            seg = segment_spine(bad, method)
        clean = segment_spine(hu, method).array
        assert seg.array[0, 0, 0] == 0  # NaN in the air
        assert dice(seg.array, clean) > 0.99  # inside the body, the closing covers a one-voxel gap


def test_all_nan():
    expect_empty(np.full((3, 8, 8), np.nan), "bone", "no finite voxel")
    expect_empty(np.full((3, 8, 8), np.nan), "paper", "no finite voxel")


@pytest.mark.parametrize("slices", [1, 2])
def test_thin_volumes(realistic, slices):
    img, truth, _ = realistic
    part = hu_of(img)[18 : 18 + slices]
    thin = with_values(part, spacing=img.spacing)
    expect_empty(thin, "paper", "thinner than the structuring element")
    with pytest.warns(SpinevtkWarning, match="thick along z"):
        seg = segment_spine(part, "bone")  # array input: 1 mm spacing, so the element is 3x3x3
    assert seg.parameters["structure_shape"] == (1, 3, 3)
    assert dice(seg.array, hu_of(truth)[18 : 18 + slices]) > 0.9
    assert dice(segment_spine(thin, "bone").array, hu_of(truth)[18 : 18 + slices]) > 0.9


def test_threshold_leaving_nothing(realistic):
    expect_empty(hu_of(realistic[0]), "bone", "bone floor", threshold=5000)


def test_int16_extremes():
    values = np.full((6, 30, 30), -32768, np.int16)
    values[1:5, 10:20, 10:20] = 32767
    for method in ("paper", "bone"):
        seg = segment_spine(values, method)
        np.testing.assert_array_equal(seg.array.astype(bool), values == 32767)
    assert segment_spine(values, "paper").threshold.hu > -32768


def test_float64_gives_the_int16_result(small):
    hu = hu_of(small[0])
    for method in ("paper", "bone"):
        np.testing.assert_array_equal(
            segment_spine(hu.astype(np.float64), method).array, segment_spine(hu, method).array
        )


def test_input_is_not_modified(small):
    img, _ = small
    before = hu_of(img).copy()
    for method in METHODS:
        segment_spine(img, method)
    np.testing.assert_array_equal(hu_of(img), before)
    assert list(img.point_data.keys()) == ["HU"]


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"method": "otsu"}, "method"),
        ({"connectivity": 4}, "connectivity"),
        ({"connectivity": True}, "connectivity"),
        ({"method": "bone", "structure": np.ones((2, 3, 3))}, "structure"),
        ({"method": "bone", "structure": np.zeros((3, 3, 3))}, "structure"),
        ({"method": "bone", "structure": np.ones((3, 3))}, "structure"),
        ({"method": "bone", "threshold": (500, 100)}, "threshold"),
        ({"method": "bone", "threshold": float("nan")}, "threshold"),
        ({"method": "paper", "threshold": 200}, "threshold"),
        ({"method": "bone", "fill_holes": "yes"}, "fill_holes"),
        ({"threshold": 200}, "threshold"),  # the spine method sizes its own steps
        ({"structure": np.ones((3, 3, 3))}, "structure"),
        ({"fill_holes": False}, "fill_holes"),
        ({"connectivity": 2}, "connectivity"),
        ({"roi": np.ones((2, 2, 2), bool)}, "roi"),
        ({"roi": (slice(0, 2), slice(None), slice(5, 5))}, "roi"),
    ],
)
def test_bad_parameters_name_themselves(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        segment_spine(np.zeros((4, 8, 8), np.int16), **kwargs)


def test_bad_inputs():
    with pytest.raises(ParameterError):
        segment_spine(np.zeros((8, 8), np.int16))
    with pytest.raises(ParameterError):
        segment_spine(np.zeros((2, 8, 8), complex))
    with pytest.raises(ParameterError):
        segment_spine(pv.ImageData(dimensions=(3, 3, 3)))


def test_dice():
    assert dice(np.zeros(4), np.zeros(4)) == 1.0
    assert dice(np.array([1, 1, 0, 0]), np.array([0, 0, 1, 1])) == 0.0
    with pytest.raises(ParameterError):
        dice(np.zeros(3), np.zeros(4))


# --------------------------------------------------------------------------------------------
# A real CT
# --------------------------------------------------------------------------------------------
def test_s2020_head_phantom():
    """The real 140 x 512 x 512 head-phantom CT: the paper's method finds the phantom."""
    if not S2020.is_dir():
        pytest.skip(f"{S2020} is not there (the shared data folder is absent)")
    from spinevtk import read_dicom

    img = read_dicom(S2020, progress=False)
    seg = segment_spine(img, "paper")
    hu = hu_of(img)
    mask = seg.array.astype(bool)
    assert seg.mask.bounds == img.bounds
    assert -600 < seg.threshold.hu < 0
    assert (hu[mask] > seg.threshold.hu - 200).mean() > 0.99
    assert 0.03 < mask.mean() < 0.2
