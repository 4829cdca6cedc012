"""sv.straighten and sv.measure_spine on phantoms with known answers (tests/measure_phantom.py) and
on the shared real CTs' reference label maps."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import skip_unless_available
from measure_phantom import CANAL_R, LEVEL_MM, column, expected_heights
from scipy import ndimage
from scipy.spatial import cKDTree

import spinevtk as sv
from spinevtk.errors import ParameterError

LUMBAR = [(24, "L5"), (23, "L4"), (22, "L3"), (21, "L2"), (20, "L1")]


def _rotation(axis, degrees):
    a = np.radians(degrees)
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * cross + (1 - np.cos(a)) * cross @ cross


@pytest.fixture(scope="module")
def oblique_curve():
    """A lateral curve (radius 250 mm) on an oblique grid with a flipped axis (prone-like)."""
    direction = _rotation((1.0, 0.3, 0.0), 20.0) @ np.diag([-1.0, 1.0, 1.0])
    return column(LUMBAR, kind="coronal", radius_mm=250.0, direction=direction)


@pytest.fixture(scope="module")
def wedge():
    heights = {"L3": (16.2, 25.8)}
    return column(LUMBAR, heights=heights, noise=10.0), heights


def test_straightened_canal_is_straight_on_oblique_flipped_grid(oblique_curve):
    img, labels, names, truth, (centre, _) = oblique_curve
    before = np.asarray(img.active_scalars).copy()
    cpr = sv.straighten(img, labels, width_mm=80.0)
    np.testing.assert_array_equal(np.asarray(img.active_scalars), before)  # input untouched
    # the line within 0.5 mm of the true canal between the outer vertebrae's centres
    s = np.linspace(-2 * LEVEL_MM, 2 * LEVEL_MM, 13201)
    distance, _ = cKDTree(cpr.centreline_mm).query(centre(s))
    assert distance.max() < 0.5, distance.max()
    # in the straightened grid the canal (the hole in the ring) is centred at x = y = 0
    grid_labels = cpr.resample(labels)
    assert grid_labels.active_scalars.dtype == np.uint8  # labels stay labels (nearest)
    nx, ny, nz = cpr.image.dimensions
    lab = np.asarray(grid_labels.active_scalars).reshape(nz, ny, nx)
    sx = cpr.image.spacing[0]
    x = (np.arange(nx) - (nx - 1) / 2) * sx
    xx, yy = np.meshgrid(x, x)
    for name, value in (("L2", 21), ("L3", 22), ("L4", 23)):
        k = int(round(cpr.from_patient(truth[name]["centre"])[2] / cpr.image.spacing[2]))
        hole = (lab[k] == 0) & (np.hypot(xx, yy) < CANAL_R + 2)
        assert abs(xx[hole].mean()) < 0.5 and abs(yy[hole].mean()) < 0.5, name


def test_straight_column_canal_within_half_a_millimetre(wedge):
    (img, labels, _, _, (centre, _)), _ = wedge
    cpr = sv.straighten(img, labels, width_mm=40.0)
    s = np.linspace(-2 * LEVEL_MM, 2 * LEVEL_MM, 13201)
    distance, _ = cKDTree(cpr.centreline_mm).query(centre(s))
    assert distance.max() < 0.5, distance.max()
    assert cpr.image.dimensions[:2] == (41, 41) and cpr.image.spacing[0] == pytest.approx(1.0)
    assert cpr.length_mm == pytest.approx(4 * LEVEL_MM + 25.0, abs=6.0)  # L5's bottom to L1's top


def test_round_trip_within_a_tenth_of_a_voxel(oblique_curve):
    img, labels, *_ = oblique_curve
    cpr = sv.straighten(img, labels, width_mm=80.0)
    rng = np.random.default_rng(1)
    q = np.column_stack(
        [rng.uniform(-25, 25, 500), rng.uniform(-25, 25, 500), rng.uniform(5, cpr.length_mm - 5, 500)]
    )
    p = cpr.to_patient(q)  # within 25 mm of the line: the planes across it do not cross there
    voxel = min(img.spacing)
    assert np.abs(cpr.from_patient(p) - q).max() < 0.1 * voxel
    assert np.abs(cpr.to_patient(cpr.from_patient(p)) - p).max() < 0.1 * voxel
    # the straightened image's voxel (i, j, k) holds the CT at to_patient of its position
    nx, ny, nz = cpr.image.dimensions
    i, j, k = nx // 2 + 7, ny // 2 - 11, nz // 2
    pos = np.array(cpr.image.origin) + np.array([i, j, k]) * np.array(cpr.image.spacing)
    world = cpr.to_patient(pos)
    value = np.asarray(cpr.image["HU"]).reshape(nz, ny, nx)[k, j, i]
    nearest = img.find_closest_point(world)
    assert abs(value - float(img.active_scalars[nearest])) < 400.0  # same tissue (linear vs nearest)


def test_wedge_heights_grade_and_cancellous_hu(wedge):
    (img, labels, names, truth, _), heights = wedge
    m = sv.measure_spine(img, labels, names=names)
    rows = {r["level"]: r for r in m.table}
    assert [r["level"] for r in m.table] == ["L1", "L2", "L3", "L4", "L5"]  # top down
    expected = expected_heights(*heights["L3"])
    got = [rows["L3"][f"body_height_{k}_mm"] for k in ("anterior", "middle", "posterior")]
    assert np.allclose(got, expected, atol=1.0), (got, expected)
    assert rows["L3"]["height_ratio_anterior"] == pytest.approx(expected[0] / expected[2], abs=0.05)
    assert rows["L3"]["genant_grade"] == 2  # 31% anterior reduction
    for name in ("L1", "L2", "L4", "L5"):
        assert np.allclose(
            [rows[name][f"body_height_{k}_mm"] for k in ("anterior", "middle", "posterior")], 25.0, atol=1.0
        )
        assert rows[name]["genant_grade"] == 0
    for row in m.table:
        assert abs(row["cancellous_hu"] - 180.0) < 5.0, row
        assert row["canal_ap_mm"] == pytest.approx(2 * CANAL_R, abs=1.0 + 1e-6)
        assert row["canal_area_mm2"] == pytest.approx(np.pi * CANAL_R**2, rel=0.1)
    assert m.cobb_angle_deg < 2.0  # a straight column


def test_heights_from_the_endplates_where_the_labels_hold_half_the_discs():
    """A label map 3 mm too tall at each end (a mask that took in half of each disc, as a coarse
    or thresholded one does where discs are as bright as marrow): the heights are still the bodies'
    25 mm, from the endplates' edges in the image, not 31 mm from the labels."""
    img, labels, names, _, _ = column(LUMBAR, noise=10.0)
    nx, ny, nz = labels.dimensions
    lab = np.asarray(labels.active_scalars).reshape(nz, ny, nx)
    grown = ndimage.grey_dilation(lab, size=(7, 1, 1))  # 3 voxels of 1 mm up and down
    into_discs = (lab == 0) & (grown > 0)
    hu = np.asarray(img.active_scalars).reshape(nz, ny, nx).copy()
    hu[into_discs] = 110  # a disc's HU: brighter than the soft tissue, darker than the endplates
    img_discs = img.copy()
    img_discs.point_data["HU"] = hu.reshape(-1)
    labels_grown = labels.copy()
    labels_grown.point_data["level"] = np.where(into_discs, grown, lab).reshape(-1)
    rows = {r["level"]: r for r in sv.measure_spine(img_discs, labels_grown, names=names).table}
    for name in ("L2", "L3", "L4"):
        got = [rows[name][f"body_height_{k}_mm"] for k in ("anterior", "middle", "posterior")]
        assert np.allclose(got, 25.0, atol=1.0), (name, got)


def test_cobb_angle_of_a_lateral_curve():
    radius = 4 * LEVEL_MM / np.radians(30.0)  # the end vertebrae 30 degrees apart
    img, labels, names, *_ = column(LUMBAR, kind="coronal", radius_mm=radius)
    m = sv.measure_spine(img, labels, names=names)
    assert m.cobb_angle_deg == pytest.approx(30.0, abs=2.0)
    assert m.cobb.upper == "L1 superior endplate" and m.cobb.lower == "L5 inferior endplate"
    assert m.cobb.plane == "coronal"


def test_lordosis_l1_s1():
    levels = [(26, "sacrum")] + LUMBAR
    radius = 5 * LEVEL_MM / np.radians(40.0)
    img, labels, names, *_ = column(levels, kind="sagittal", radius_mm=radius)
    m = sv.measure_spine(img, labels, names=names)
    assert m.lordosis is not None
    assert m.lordosis.degrees == pytest.approx(40.0, abs=2.0)
    assert (m.lordosis.upper, m.lordosis.lower) == ("L1 superior endplate", "S1 superior endplate")
    assert m.kyphosis is None  # T4 and T12 are not in view
    assert m.cobb_angle_deg < 2.0  # no coronal curve
    rows = {r["level"]: r for r in m.table}
    assert rows["sacrum"]["body_height_anterior_mm"] is None


def test_table_writers_and_bad_input(wedge, tmp_path):
    (img, labels, names, *_), _ = wedge
    m = sv.measure_spine(img, labels, names=names)
    assert set(m.table[0]) == set(sv.measure.TABLE_KEYS)
    text = m.to_csv(tmp_path / "t.csv").read_text().splitlines()
    assert text[0].split(",")[:2] == ["level", "body_height_anterior_mm"] and len(text) == 6
    data = json.loads(m.to_json(tmp_path / "t.json").read_text())
    assert data["levels"][0]["level"] == "L1" and data["angles"][0]["name"] == "cobb"
    nx, ny, nz = img.dimensions
    with pytest.raises(ParameterError, match="levels"):
        sv.measure_spine(img, np.zeros((nz, ny, nx - 1), np.uint8))
    with pytest.raises(ParameterError, match="empty"):
        sv.measure_spine(img, np.zeros((nz, ny, nx), np.uint8))
    with pytest.raises(ParameterError, match="width_mm"):
        sv.straighten(img, labels, width_mm=-3)
    with pytest.raises(ParameterError, match="spacing"):
        sv.straighten(img, labels, spacing=(1.0, 0.0, 1.0))
    with pytest.raises(ParameterError, match="empty"):
        sv.straighten(img, np.zeros((nz, ny, nx), np.uint8))
    with pytest.raises(ParameterError, match="names"):
        sv.measure_spine(img, labels, names=["L1"])
    with pytest.raises(ParameterError, match="img"):
        sv.straighten(np.zeros((nz, ny, nx)), labels)
    cpr = sv.straighten(img, labels, width_mm=20.0, spacing=2.0)
    with pytest.raises(ParameterError, match="order"):
        cpr.resample(labels, order=7)
    with pytest.raises(ParameterError, match="points"):
        cpr.from_patient([[1.0, 2.0]])
    assert sv.measure.genant_grade(0.19) == 0 and sv.measure.genant_grade(0.22) == 1
    assert sv.measure.genant_grade(0.3) == 2 and sv.measure.genant_grade(0.45) == 3


def test_reference_map_of_the_real_abdomen_measures_plausibly():
    from spinevtk.bench.variants import shared_cases
    from spinevtk.segment.levels.anchors import CODES

    cases = [c for c in shared_cases() if c.label == "ts_abdomen"]
    if not cases:
        skip_unless_available("../shared/data/real/ts_abdomen is not there")
    case = cases[0]
    m = sv.measure_spine(case.image, case.reference, names={v: k for k, v in CODES.items()})
    rows = {r["level"]: r for r in m.table}
    for name in ("L1", "L2", "L3", "L4", "L5"):
        heights = [rows[name][f"body_height_{k}_mm"] for k in ("anterior", "middle", "posterior")]
        assert all(20.0 <= h <= 36.0 for h in heights), (name, heights)
        assert 50.0 <= rows[name]["cancellous_hu"] <= 250.0
        assert 150.0 <= rows[name]["canal_area_mm2"] <= 400.0
    assert 35.0 <= m.lordosis.degrees <= 70.0  # a normal lumbar lordosis
    assert rows["T11"]["body_height_anterior_mm"] is None  # cut by the field of view


def test_cpr_png_names_beside_the_levels(wedge, tmp_path):
    from spinevtk.render.cpr import cpr_panels

    (img, labels, names, truth, _), _ = wedge
    cpr = sv.straighten(img, labels, width_mm=60.0)
    panels, marks = cpr_panels(cpr, labels, names, height_px=400)
    assert [t for t, _ in panels] == ["sagittal", "MIP 10 mm", "average 10 mm"] * 1 + [
        "coronal",
        "MIP 10 mm",
        "average 10 mm",
    ]
    assert [n for n, _, _ in marks] == ["L1", "L2", "L3", "L4", "L5"]  # top down
    rows = [r for _, r, _ in marks]
    # each name at its level's middle: LEVEL_MM apart on the picture's scale (superior up)
    pixels_per_mm = 400 / (cpr.image.dimensions[2] * cpr.image.spacing[2])
    assert np.allclose(np.diff(rows), LEVEL_MM * pixels_per_mm, atol=3)
    # the sagittal MIP holds the cortex's 800 HU (178 of 255 in the -250..1250 window), the average less
    mip, average = panels[1][1], panels[2][1]
    assert 170 <= mip.max() <= 190 and average.max() < mip.max()
    pixels = sv.render_png(img, tmp_path / "cpr.png", view="cpr", labels=labels, size=(300, 300))
    assert (tmp_path / "cpr.png").stat().st_size > 1000 and pixels.shape[0] == 300 + 28
    with pytest.raises(ParameterError, match="labels"):
        sv.render_png(img, None, view="cpr")


def test_report_command_writes_one_self_contained_page(tmp_path):
    from spinevtk.cli import main

    img, labels, names, *_ = column(LUMBAR)
    sv.write_image(img, tmp_path / "ct.nii.gz")
    # the phantom has no anchor for label_vertebrae's names: the page still has every figure
    assert main(["report", str(tmp_path / "ct.nii.gz"), "-o", str(tmp_path / "r.html"), "--no-3d"]) == 0
    text = (tmp_path / "r.html").read_text()
    assert text.count("data:image/png;base64,") == 1 and "<table>" in text and "Cobb angle" in text
    assert 'src="http' not in text and "<script" not in text  # nothing fetched from elsewhere


def test_batch_study_writes_its_report_on_the_real_abdomen(tmp_path):
    from spinevtk.batch import _settings, find_studies, process_study
    from spinevtk.bench.variants import REAL

    folder = REAL / "ts_abdomen" / "dicom"
    if not folder.is_dir():
        skip_unless_available("../shared/data/real/ts_abdomen/dicom is not there")
    jobs = find_studies([folder])
    settings = _settings(("anterior",), (64, 64), "phong", "spine", None, None)
    settings["report"] = True
    record = process_study(jobs[0], tmp_path, settings)
    assert record["status"] == "ok", record
    page = (tmp_path / jobs[0].key / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 2  # the straightened spine and the 3-D view
    for name in ("L1", "L3", "L5", "sacrum"):
        assert f"<td>{name}</td>" in page
    assert record["seconds"]["report"] < 30.0


def test_prone_storage_of_the_real_abdomen_measures_the_same():
    from spinevtk.bench.variants import flipped, shared_cases
    from spinevtk.segment.levels.anchors import CODES

    cases = [c for c in shared_cases() if c.label == "ts_abdomen"]
    if not cases:
        skip_unless_available("../shared/data/real/ts_abdomen is not there")
    names = {v: k for k, v in CODES.items()}
    case, prone = cases[0], flipped(cases[0], (1, 2), "prone")  # rows and columns reversed
    a, b = sv.straighten(case.image, case.reference), sv.straighten(prone.image, prone.reference)
    distance, _ = cKDTree(b.centreline_mm).query(a.centreline_mm)
    assert distance.max() < 0.05 and abs(a.length_mm - b.length_mm) < 0.05
    ma = sv.measure_spine(case.image, case.reference, names=names, straightened=a)
    mb = sv.measure_spine(prone.image, prone.reference, names=names, straightened=b)
    for ra, rb in zip(ma.table, mb.table):
        for key, value in ra.items():
            other = rb[key]
            if isinstance(value, float):
                assert other == pytest.approx(value, abs=0.3), (ra["level"], key)
            else:
                assert other == value, (ra["level"], key)
