"""Tests of the synthetic lumbar-spine CT phantom."""

import doctest

import numpy as np
import pytest
from scipy import ndimage

from spinevtk.data import phantom
from spinevtk.data.phantom import spine_phantom

CUBE = np.ones((3, 3, 3), bool)  # 26-connectivity


def volume(img, name):
    """Point array ``name`` of ``img`` as a (nz, ny, nx) view."""
    nx, ny, nz = img.dimensions
    return img.point_data[name].reshape(nz, ny, nx)


def axes(img):
    """Voxel-centre coordinates (x, y, z) in mm of ``img``."""
    return tuple(o + d * np.arange(n) for o, d, n in zip(img.origin, img.spacing, img.dimensions))


@pytest.fixture(scope="module")
def default():
    return spine_phantom()


@pytest.fixture(scope="module")
def clean():
    """Default phantom without noise and blur: exact analytic HU values."""
    img, truth = spine_phantom(noise=False, blur=False)
    return volume(img, "HU"), volume(truth, "mask").astype(bool), img


@pytest.fixture(scope="module")
def regions(clean):
    """Components of non-air voxels (HU > -500): the body and the table."""
    hu, truth, _ = clean
    labels, n = ndimage.label(hu > -500, structure=CUBE)
    body = labels == labels[truth][0]
    return labels, n, body


# ---------------------------------------------------------------- geometry
def test_geometry_and_arrays(default):
    img, truth = default
    assert img.dimensions == (512, 512, 40)
    assert img.spacing == pytest.approx((0.75, 0.75, 3.0))
    assert img.origin == pytest.approx((-191.625, -191.625, -58.5))
    b = np.asarray(img.bounds).reshape(3, 2)
    assert np.all(np.abs(b.mean(axis=1)) < 0.5 * np.asarray(img.spacing))
    np.testing.assert_array_equal(np.asarray(img.direction_matrix), np.eye(3))

    assert list(img.point_data.keys()) == ["HU"]
    assert img.active_scalars_name == "HU"
    assert img.point_data["HU"].dtype == np.int16
    assert len(img.field_data) == 0
    hu = img.point_data["HU"]
    assert hu.min() >= -1024 and hu.max() <= 3071

    assert list(truth.point_data.keys()) == ["mask"]
    assert truth.active_scalars_name == "mask"
    mask = truth.point_data["mask"]
    assert mask.dtype == np.uint8
    assert set(np.unique(mask).tolist()) == {0, 1}
    assert truth.dimensions == img.dimensions
    assert truth.spacing == img.spacing and truth.origin == img.origin
    np.testing.assert_array_equal(np.asarray(truth.direction_matrix), np.eye(3))


def test_truth_fraction(default):
    frac = default[1].point_data["mask"].mean()
    assert 0.005 <= frac <= 0.06


def test_lps_orientation(clean, regions):
    """Spine posterior of the body centre, table posterior of the body."""
    hu, truth, img = clean
    labels, _, body = regions
    _, y, _ = axes(img)
    body_y = y[np.nonzero(body)[1]].mean()
    spine_y = y[np.nonzero(truth)[1]].mean()
    table_y = y[np.nonzero(~body & (labels > 0))[1]].mean()
    assert body_y < spine_y < table_y


# ------------------------------------------------------------- determinism
def test_determinism():
    shape = (8, 96, 96)
    a_img, a_truth = spine_phantom(shape, seed=3)
    b_img, b_truth = spine_phantom(shape, seed=3)
    c_img, c_truth = spine_phantom(shape, seed=4)
    np.testing.assert_array_equal(a_img.point_data["HU"], b_img.point_data["HU"])
    np.testing.assert_array_equal(a_truth.point_data["mask"], b_truth.point_data["mask"])
    assert not np.array_equal(a_img.point_data["HU"], c_img.point_data["HU"])
    np.testing.assert_array_equal(a_truth.point_data["mask"], c_truth.point_data["mask"])
    # Without noise the seed has no effect.
    d = spine_phantom(shape, seed=3, noise=False)[0].point_data["HU"]
    e = spine_phantom(shape, seed=4, noise=False)[0].point_data["HU"]
    np.testing.assert_array_equal(d, e)


def test_noise_level():
    shape = (8, 128, 128)
    noisy = spine_phantom(shape, seed=1, blur=False)[0].point_data["HU"].astype(float)
    exact = spine_phantom(shape, blur=False, noise=False)[0].point_data["HU"].astype(float)
    unclipped = exact > -900
    assert np.std(noisy[unclipped] - exact[unclipped]) == pytest.approx(20.0, abs=1.0)


def test_blur_smooths_within_range():
    shape = (8, 128, 128)
    exact_img, exact_truth = spine_phantom(shape, noise=False, blur=False)
    blur_img, blur_truth = spine_phantom(shape, noise=False, blur=True)
    exact, blurred = exact_img.point_data["HU"], blur_img.point_data["HU"]
    assert not np.array_equal(exact, blurred)
    assert exact.min() <= blurred.min() and blurred.max() <= exact.max()
    np.testing.assert_array_equal(exact_truth.point_data["mask"], blur_truth.point_data["mask"])


# ------------------------------------------------------------- HU realism
def test_air(clean):
    hu, _, _ = clean
    assert np.median(hu[:, :20, :]) == -1000
    assert np.all(hu[:, :20, :20] == -1000)


def test_soft_tissue(clean, regions):
    hu, truth, _ = clean
    _, _, body = regions
    soft = hu[body & ~truth & (hu < 150)]  # everything in the body but bone
    assert np.mean(soft == 40) > 0.1  # skin, muscle, organs
    assert np.mean(soft == -100) > 0.1  # subcutaneous and visceral fat
    assert soft.min() >= -120 and soft.max() <= 100  # at most disc annulus


def test_bone_values(clean):
    hu, truth, _ = clean
    bone = hu[truth]
    assert np.percentile(bone, 95) > 800
    assert 200 <= bone.min() and bone.max() <= 1100
    assert np.mean((bone >= 200) & (bone <= 300)) > 0.3  # cancellous cores
    # The outermost voxels of every vertebra are cortical bone.
    border = truth & ~ndimage.binary_erosion(truth, structure=np.ones((1, 3, 3), bool))
    assert np.all(hu[border] >= 700)
    assert np.mean(hu[border] == 1000) > 0.7


def test_cancellous_core_and_discs(clean):
    hu, truth, img = clean
    sx, sy, _ = img.spacing
    deepest = []
    for k in range(hu.shape[0]):
        if truth[k].any():
            dist = ndimage.distance_transform_edt(truth[k], sampling=(sy, sx))
            j, i = np.unravel_index(np.argmax(dist), dist.shape)
            deepest.append((k, j, i, hu[k, j, i]))
    mid = hu.shape[0] // 2
    assert [d[3] for d in deepest if d[0] == mid] == [250]
    assert np.median([d[3] for d in deepest]) == 250
    # Slices without bone lie between two vertebrae: disc tissue at the core.
    _, j, i, _ = next(d for d in deepest if d[0] == mid)
    gaps = [k for k in range(hu.shape[0]) if not truth[k].any()]
    assert len(gaps) >= 4
    assert all(60 <= hu[k, j, i] <= 100 for k in gaps)


def test_canal_enclosed_by_posterior_ring(clean):
    hu, truth, img = clean
    sx, sy, _ = img.spacing
    k = hu.shape[0] // 2
    hole = ndimage.binary_fill_holes(truth[k]) & ~truth[k]
    assert hole.any()
    assert 0 <= np.median(hu[k][hole]) <= 30
    csf = hole & (hu[k] == 20)
    diameter = np.sqrt(4.0 * csf.sum() * sx * sy / np.pi)
    assert 15.0 <= diameter <= 20.0


def test_vertebrae_separated_by_discs(clean):
    hu, truth, img = clean
    _, y, z = axes(img)
    labels, n = ndimage.label(truth, structure=CUBE)
    assert n == 5  # three whole vertebrae and one endplate slice at each end
    whole = 0
    for sl in ndimage.find_objects(labels):
        height = z[sl[0].stop - 1] - z[sl[0].start]
        depth = y[sl[1].stop - 1] - y[sl[1].start]
        assert height <= 27.0
        if height >= 24.0:
            whole += 1
            assert depth >= 60.0  # body and posterior elements in one piece
    assert whole == 3


# -------------------------------------------------------- table and bones
def test_table_separated_from_body(clean, regions):
    hu, truth, img = clean
    labels, n, body = regions
    assert n == 2
    table = (labels > 0) & ~body
    assert np.all(table.any(axis=(1, 2)))  # spans every slice
    assert set(np.unique(hu[table]).tolist()) <= {300, 600}
    _, y, _ = axes(img)
    yy = y[None, :, None]
    body_back = np.where(body, yy, -np.inf).max(axis=1)
    table_top = np.where(table, yy, np.inf).min(axis=1)
    both = np.isfinite(body_back) & np.isfinite(table_top)
    assert both.any()
    assert np.min(table_top[both] - body_back[both]) >= 5.0  # air gap, mm

    img2, truth2 = spine_phantom(noise=False, blur=False, table=False)
    hu2 = volume(img2, "HU")
    assert ndimage.label(hu2 > -500, structure=CUBE)[1] == 1
    assert np.all(hu2[table] == -1000)
    np.testing.assert_array_equal(volume(truth2, "mask"), truth)


def test_extra_bones_separate_from_spine(clean, regions):
    hu, truth, img = clean
    _, _, body = regions
    labels, n = ndimage.label((hu > 150) & body, structure=CUBE)
    spine_labels = np.unique(labels[truth])
    # Every bony voxel connected to the spine is spine.
    np.testing.assert_array_equal(np.isin(labels, spine_labels), truth)
    extra = (labels > 0) & ~truth
    assert n - spine_labels.size >= 2
    assert np.all(hu[extra] >= 200) and hu[extra].max() >= 700

    # At least 5 mm of soft tissue between them and the vertebrae.
    sx, sy, sz = img.spacing
    _, jj, ii = np.nonzero(truth)
    pad_j, pad_i = int(12 / sy), int(12 / sx)
    box = (
        slice(None),
        slice(max(jj.min() - pad_j, 0), jj.max() + pad_j),
        slice(max(ii.min() - pad_i, 0), ii.max() + pad_i),
    )
    dist = ndimage.distance_transform_edt(~truth[box], sampling=(sz, sy, sx))
    assert extra[box].any()
    assert dist[extra[box]].min() >= 5.0

    img2, truth2 = spine_phantom(noise=False, blur=False, extra_bones=False)
    hu2 = volume(img2, "HU")
    assert not np.any((hu2 > 150) & body & ~truth)
    np.testing.assert_array_equal(volume(truth2, "mask"), truth)


# ------------------------------------------------------- scaling and sizes
@pytest.mark.parametrize(
    "shape, spacing",
    [
        ((40, 256, 256), (1.5, 1.5, 3.0)),  # same field, coarser voxels
        ((60, 512, 512), (0.75, 0.75, 2.0)),  # same 120 mm, thinner slices
        ((40, 512, 512), (1.0, 1.0, 3.0)),
    ],  # larger field: same spine, bigger body
)
def test_anatomy_is_in_mm(clean, shape, spacing):
    _, truth, img = clean
    ref_mm3 = truth.sum() * np.prod(img.spacing)
    other = spine_phantom(shape, spacing=spacing, noise=False, blur=False)[1]
    mm3 = other.point_data["mask"].sum() * np.prod(spacing)
    assert mm3 == pytest.approx(ref_mm3, rel=0.12)


@pytest.mark.parametrize("shape", [(8, 64, 64), (1, 64, 64), (1, 32, 32), (3, 40, 72)])
def test_small_shapes(shape):
    img, truth = spine_phantom(shape)
    nz, ny, nx = shape
    assert img.dimensions == (nx, ny, nz) == truth.dimensions
    b = np.asarray(img.bounds).reshape(3, 2)
    assert np.all(np.abs(b.mean(axis=1)) < 0.5 * np.asarray(img.spacing))
    hu, mask = img.point_data["HU"], truth.point_data["mask"]
    assert hu.dtype == np.int16 and mask.dtype == np.uint8
    assert hu.size == mask.size == nx * ny * nz
    assert mask.any()
    assert np.median(hu[mask == 1]) > 150
    assert np.median(hu) < -500  # mostly air around the body


def test_flags_are_keyword_only():
    with pytest.raises(TypeError):
        spine_phantom((8, 64, 64), 0, (0.75, 0.75, 3.0))


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(shape=(0, 64, 64)), "shape"),
        (dict(shape=(4, 16, 64)), "shape"),
        (dict(shape=(4, 64)), "shape"),
        (dict(shape=(4.0, 64, 64)), "shape"),
        (dict(shape=(True, 64, 64)), "shape"),
        (dict(shape="abc"), "shape"),
        (dict(shape=8), "shape"),
        (dict(spacing=(0.0, 0.75, 3.0)), "spacing"),
        (dict(spacing=(0.75, -0.75, 3.0)), "spacing"),
        (dict(spacing=(0.75, 0.75, float("nan"))), "spacing"),
        (dict(spacing=(0.75, float("inf"), 3.0)), "spacing"),
        (dict(spacing=(0.75, 0.75)), "spacing"),
        (dict(spacing=("a", 0.75, 3.0)), "spacing"),
        (dict(seed=-1), "seed"),
        (dict(seed=1.5), "seed"),
    ],
)
def test_invalid_arguments(kwargs, name):
    kwargs.setdefault("shape", (4, 64, 64))
    with pytest.raises(ValueError, match=name):
        spine_phantom(**kwargs)


def test_numpy_scalars_accepted():
    img, _ = spine_phantom(np.array([2, 48, 40]), seed=np.int64(2), spacing=np.array([0.8, 0.7, 2.5]))
    assert img.dimensions == (40, 48, 2)
    assert img.spacing == pytest.approx((0.8, 0.7, 2.5))


def test_docstring_examples():
    result = doctest.testmod(phantom, verbose=False)
    assert result.attempted > 0 and result.failed == 0
