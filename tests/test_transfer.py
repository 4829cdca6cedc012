"""TransferFunction: the paper's spine TF, numpy == VTK, editing, JSON, visible ranges, colour maps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spinevtk.errors import ParameterError
from spinevtk.transfer import (
    STEP_EPSILON,
    ControlPoint,
    TransferFunction,
    transfer_presets,
)

CT_RANGE = (-1024.0, 3071.0)


def vtk_eval(ctf, otf, xs):
    return (np.array([ctf.GetColor(float(x)) for x in xs]), np.array([otf.GetValue(float(x)) for x in xs]))


# --------------------------------------------------------------------------- the paper's spine TF


def test_spine_preset_normalized_classes():
    tf = TransferFunction.preset("spine")
    assert tf.units == "normalized"
    op = tf.opacity_at([0.1, 0.3, 0.6, 0.9])
    col = tf.color_at([0.1, 0.3, 0.6, 0.9])
    assert op[0] == 0.0  # background transparent
    assert 0 < op[1] < 0.3  # soft tissue: faint
    assert col[1][2] > col[1][0] + 0.3 and col[1][2] > col[1][1] + 0.3  # blue dominates
    assert op[2] > op[1]  # bone more opaque than soft tissue
    np.testing.assert_allclose(col[2], (1, 1, 1))  # bone white
    assert op[3] >= 0.9  # dense: nearly opaque
    r, g, b = col[3]
    assert r > 0.95 and g > 0.9 and b < g  # white-yellow
    # the paper's half-open intervals: at the threshold itself the upper class holds
    np.testing.assert_allclose(tf.color_at(0.5), (1, 1, 1))
    assert tf.opacity_at(0.2) == pytest.approx(0.08)
    assert tf.opacity_at(0.2 - 2 * STEP_EPSILON) == 0.0


def test_spine_preset_in_hu():
    tf = TransferFunction.preset("spine")
    hu_tf = tf.in_units(CT_RANGE)
    assert hu_tf.units == "HU"
    lo, hi = CT_RANGE
    v = np.array([0.1, 0.3, 0.6, 0.9])
    hu = lo + v * (hi - lo)
    np.testing.assert_allclose(hu_tf.opacity_at(hu), tf.opacity_at(v), atol=1e-12)
    np.testing.assert_allclose(hu_tf.color_at(hu), tf.color_at(v))
    # the same numbers via scalar_range, and from an image's range
    np.testing.assert_allclose(tf.opacity_at(hu, CT_RANGE), tf.opacity_at(v))
    assert hu_tf.points[0].x == lo and hu_tf.points[-1].x == hi
    assert hu_tf.points[2].x == pytest.approx(lo + 0.2 * (hi - lo))
    # 0.2 of the range is -205 HU: below it transparent
    assert hu_tf.opacity_at(-300) == 0.0 and hu_tf.opacity_at(0) > 0


# --------------------------------------------------------------------------- numpy == VTK


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
@pytest.mark.parametrize("name", transfer_presets())
def test_numpy_matches_vtk(name, interpolation):
    tf = TransferFunction.preset(name, interpolation=interpolation)
    ctf, otf = tf.to_vtk(CT_RANGE)
    xs = np.linspace(-1600, 3600, 1000)
    knots = np.array([p.x for p in tf.in_units(CT_RANGE).points])
    xs = np.concatenate([xs, knots, knots + 0.3, knots - 0.3])
    col, op = vtk_eval(ctf, otf, xs)
    assert np.abs(tf.opacity_at(xs, CT_RANGE) - op).max() < 1e-6
    assert np.abs(tf.color_at(xs, CT_RANGE) - col).max() < 1e-6


def test_smooth_differs_from_linear_but_passes_points():
    lin = TransferFunction([(0, (0, 0, 0), 0.0), (1, (1, 1, 1), 1.0)])
    smo = TransferFunction(lin.points, interpolation="smooth")
    assert smo.opacity_at(0.25) < lin.opacity_at(0.25) - 0.05  # ease-in
    assert smo.opacity_at(0.5) == pytest.approx(0.5)
    assert smo.opacity_at([0.0, 1.0]).tolist() == [0.0, 1.0]
    ys = smo.opacity_at(np.linspace(0, 1, 201))
    assert np.all(np.diff(ys) >= 0)  # monotone, no overshoot


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_numpy_matches_vtk_random(data):
    n = data.draw(st.integers(2, 7))
    xs = sorted(data.draw(st.lists(st.floats(-2000, 4000), min_size=n, max_size=n, unique=True)))
    unit = st.floats(0, 1)
    pts = [(x, (data.draw(unit), data.draw(unit), data.draw(unit)), data.draw(unit)) for x in xs]
    tf = TransferFunction(pts, units="HU", interpolation=data.draw(st.sampled_from(["linear", "smooth"])))
    ctf, otf = tf.to_vtk()
    q = np.linspace(xs[0] - 100, xs[-1] + 100, 300)
    col, op = vtk_eval(ctf, otf, q)
    assert np.abs(tf.opacity_at(q) - op).max() < 1e-6
    assert np.abs(tf.color_at(q) - col).max() < 1e-6


def test_normalized_needs_scalar_range_for_vtk():
    with pytest.raises(ParameterError, match="scalar_range"):
        TransferFunction.preset("spine").to_vtk()
    with pytest.raises(ParameterError, match="scalar_range"):
        TransferFunction.preset("spine").to_vtk((5, 5))


def test_scalar_range_from_image():
    pv = pytest.importorskip("pyvista")
    img = pv.ImageData(dimensions=(2, 2, 1))
    img.point_data["hu"] = np.array([-1000, 0, 500, 1000], dtype=np.int16)
    tf = TransferFunction.preset("grayscale")
    assert tf.opacity_at(0.0, img) == pytest.approx(0.5)


# --------------------------------------------------------------------------- editing


def make_tf():
    return TransferFunction([(0, (0, 0, 0), 0.0), (100, (1, 0, 0), 0.5), (200, (1, 1, 1), 1.0)], units="HU")


def test_add_point_interpolates_and_returns_index():
    tf = make_tf()
    assert tf.add_point(50) == 1
    assert tf.points[1] == ControlPoint(50.0, (0.5, 0.0, 0.0), 0.25)
    assert tf.add_point(300, color=(0, 0, 1), opacity=0.2) == 4
    assert tf.add_point(-10, opacity=0.0) == 0
    assert tf.points[0].color == (0.0, 0.0, 0.0)
    assert [p.x for p in tf.points] == [-10, 0, 50, 100, 200, 300]


def test_add_point_at_existing_x_makes_a_step():
    tf = make_tf()
    i = tf.add_point(100, color=(0, 1, 0), opacity=0.9)
    assert i == 2
    assert tf.points[1].x == 100 - STEP_EPSILON and tf.points[1].opacity == 0.5
    assert tf.points[2].x == 100 and tf.opacity_at(100) == 0.9
    with pytest.raises(ParameterError, match="at most two"):
        TransferFunction([(0, (0, 0, 0), 0), (0, (0, 0, 0), 0), (0, (0, 0, 0), 1)])


def test_duplicate_x_in_constructor_is_a_step():
    tf = TransferFunction([(0, (0, 0, 0), 0), (0.5, (0, 0, 0), 0), (0.5, (1, 1, 1), 1), (1, (1, 1, 1), 1)])
    assert [p.x for p in tf.points] == [0, 0.5 - STEP_EPSILON, 0.5, 1]
    assert tf.opacity_at(0.5) == 1.0 and tf.opacity_at(0.49) == 0.0
    # a left neighbour nearer than epsilon: halfway
    tf = TransferFunction([(0.5 - 1e-4, (0, 0, 0), 0), (0.5, (0, 0, 0), 0), (0.5, (1, 1, 1), 1)])
    assert tf.points[1].x == pytest.approx(0.5 - 0.5e-4)


def test_move_point_resorts_and_returns_new_index():
    tf = make_tf()
    assert tf.move_point(0, x=150) == 1
    assert [p.x for p in tf.points] == [100, 150, 200]
    assert tf.points[1].color == (0.0, 0.0, 0.0)
    assert tf.move_point(-1, opacity=0.3) == 2
    assert tf.points[2] == ControlPoint(200.0, (1.0, 1.0, 1.0), 0.3)
    assert tf.move_point(1, x=500, color=(0, 1, 0)) == 2
    with pytest.raises(ParameterError, match="index"):
        tf.move_point(3, x=1)
    with pytest.raises(ParameterError, match="opacity"):
        tf.move_point(0, opacity=1.5)
    with pytest.raises(ParameterError, match="color"):
        tf.move_point(0, color=(0, 0))
    with pytest.raises(ParameterError, match="x"):
        tf.move_point(0, x=math.nan)


def test_remove_point_keeps_two():
    tf = make_tf()
    tf.remove_point(1)
    assert [p.x for p in tf.points] == [0, 200]
    with pytest.raises(ParameterError, match="at least 2"):
        tf.remove_point(0)
    with pytest.raises(ParameterError, match="index"):
        make_tf().remove_point(5)


def test_update_vtk_refills_same_objects():
    tf = make_tf()
    ctf, otf = tf.to_vtk()
    ids = (id(ctf), id(otf))
    assert otf.GetValue(150) == pytest.approx(0.75)
    tf.add_point(150, color=(0, 0, 1), opacity=0.0)
    tf.update_vtk(ctf, otf)
    assert (id(ctf), id(otf)) == ids and otf.GetSize() == 4 and ctf.GetSize() == 4
    assert otf.GetValue(150) == 0.0
    assert ctf.GetColor(150) == pytest.approx((0, 0, 1))
    tf.move_point(2, x=120)
    tf.update_vtk(ctf, otf)
    assert otf.GetValue(120) == 0.0 and otf.GetValue(150) == pytest.approx(1.0 * 30 / 80)
    tf.remove_point(2)
    tf.update_vtk(ctf, otf)
    assert otf.GetSize() == 3 and otf.GetValue(150) == pytest.approx(0.75)
    tf.interpolation = "smooth"
    tf.update_vtk(ctf, otf)
    assert otf.GetValue(150) == pytest.approx(0.75)  # segment centre: the mean
    assert otf.GetValue(130) == pytest.approx(float(tf.opacity_at(130)), abs=1e-12)
    assert otf.GetValue(130) < 0.5 + 0.5 * 30 / 100 - 0.05  # ease-in, not linear


def test_copy_and_equality():
    tf = make_tf()
    other = tf.copy()
    assert other == tf and other is not tf
    other.add_point(10)
    assert other != tf and len(tf.points) == 3
    assert TransferFunction(tf.points, "HU", "smooth") != tf


@pytest.mark.parametrize(
    "points, field",
    [
        ([(0, (0, 0, 0), 0)], "at least 2"),
        ([(0, (0, 0, 0), 0), (math.inf, (0, 0, 0), 0)], r"points\[1\]\.x"),
        ([(0, (0, 0, 2), 0), (1, (0, 0, 0), 0)], r"points\[0\]\.color\[2\]"),
        ([(0, (0, 0, 0), -0.1), (1, (0, 0, 0), 0)], r"points\[0\]\.opacity"),
        ([(0, "red", 0), (1, (0, 0, 0), 0)], r"points\[0\]\.color"),
    ],
)
def test_validation_names_field(points, field):
    with pytest.raises(ParameterError, match=field):
        TransferFunction(points)


def test_bad_units_and_interpolation():
    pts = [(0, (0, 0, 0), 0), (1, (1, 1, 1), 1)]
    with pytest.raises(ParameterError, match="units"):
        TransferFunction(pts, units="mm")
    with pytest.raises(ParameterError, match="interpolation"):
        TransferFunction(pts, interpolation="cubic")
    assert issubclass(ParameterError, ValueError)


# --------------------------------------------------------------------------- JSON


unit = st.floats(0, 1)
point_lists = st.lists(
    st.tuples(st.floats(-1e6, 1e6), st.tuples(unit, unit, unit), unit),
    min_size=2,
    max_size=12,
    unique_by=lambda p: p[0],
)


@settings(max_examples=60, deadline=None)
@given(point_lists, st.sampled_from(["HU", "normalized"]), st.sampled_from(["linear", "smooth"]))
def test_json_round_trip_exact(points, units, interpolation):
    tf = TransferFunction(points, units=units, interpolation=interpolation)
    back = TransferFunction.from_json(tf.to_json())
    assert back == tf
    assert back.points == tf.points  # bit-exact floats
    assert TransferFunction.from_dict(tf.to_dict()) == tf
    assert sorted(x for x, _, _ in points) == [p.x for p in tf.points]


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["points"][1].update(opacity=2), r"points\[1\]\.opacity"),
        (lambda d: d["points"][0].pop("color"), r"points\[0\].*color"),
        (lambda d: d["points"][0].update(x="a"), r"points\[0\]\.x"),
        (lambda d: d.update(units="inch"), "units"),
        (lambda d: d.update(interpolation=3), "interpolation"),
        (lambda d: d.update(version=99), "version"),
        (lambda d: d.pop("points"), "points"),
        (lambda d: d.update(colour=1), "colour"),
        (lambda d: d.update(points=[d["points"][0]]), "points"),
    ],
)
def test_bad_dict_names_field(mutate, field):
    d = json.loads(TransferFunction.preset("spine").to_json())
    mutate(d)
    with pytest.raises(ParameterError, match=field):
        TransferFunction.from_json(json.dumps(d))


def test_bad_json_text():
    with pytest.raises(ParameterError, match="JSON"):
        TransferFunction.from_json("{not json")
    with pytest.raises(ParameterError, match="NaN|finite"):
        TransferFunction.from_json(
            '{"points": [{"x": NaN, "color": [0,0,0], "opacity": 0},'
            ' {"x": 1, "color": [0,0,0], "opacity": 0}]}'
        )
    with pytest.raises(ParameterError, match="dict"):
        TransferFunction.from_json("[1, 2]")


# --------------------------------------------------------------------------- visible ranges


def test_visible_ranges_examples():
    c = (0, 0, 0)
    tf = TransferFunction([(0, c, 0), (1, c, 0.5), (2, c, 0), (3, c, 0), (4, c, 1)], units="HU")
    assert tf.visible_ranges() == [(0.0, 2.0), (3.0, math.inf)]
    tf = TransferFunction([(0, c, 1), (1, c, 0), (2, c, 1)], units="HU")
    assert tf.visible_ranges() == [(-math.inf, 1.0), (1.0, math.inf)]
    tf = TransferFunction([(0, c, 0), (1, c, 0)], units="HU")
    assert tf.visible_ranges() == []
    spine = TransferFunction.preset("spine")
    assert spine.visible_ranges(CT_RANGE) == [(pytest.approx(-1024 + 0.199 * 4095), math.inf)]
    assert TransferFunction.preset("ct-bone").visible_ranges() == [(150.0, math.inf)]


@settings(max_examples=80, deadline=None)
@given(st.data())
def test_visible_ranges_never_miss_and_exact(data):
    n = data.draw(st.integers(2, 8))
    xs = sorted(data.draw(st.lists(st.floats(-1000, 1000), min_size=n, max_size=n, unique=True)))
    op = st.one_of(st.just(0.0), st.floats(1e-9, 1))  # denormal opacities underflow to 0 when interpolated
    pts = [(x, (0.5, 0.5, 0.5), data.draw(op)) for x in xs]
    interpolation = data.draw(st.sampled_from(["linear", "smooth"]))
    tf = TransferFunction(pts, units="HU", interpolation=interpolation)
    ranges = tf.visible_ranges()
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    v = np.concatenate(
        [rng.uniform(-1200, 1200, 2000), xs, np.nextafter(xs, np.inf), np.nextafter(xs, -np.inf)]
    )
    o = tf.opacity_at(v)
    inside_closed = np.zeros(v.shape, bool)
    inside_open = np.zeros(v.shape, bool)
    for lo, hi in ranges:
        assert lo < hi
        inside_closed |= (v >= lo) & (v <= hi)
        inside_open |= (v > lo) & (v < hi)
    assert not np.any((o > 0) & ~inside_open)  # never miss (not even at the ends)
    assert np.all(o[~inside_closed] == 0)  # outside: exactly 0
    if interpolation == "linear":
        # exact: in the open intervals the opacity is > 0, except where rounding puts v on an end
        ends = np.array([e for r in ranges for e in r if math.isfinite(e)])
        far = (
            np.ones(v.shape, bool)
            if ends.size == 0
            else (np.min(np.abs(v[:, None] - ends[None, :]), axis=1) > 1e-9)
        )
        assert np.all(o[inside_open & far] > 0)
    for (_, hi), (lo, _) in zip(ranges, ranges[1:]):
        assert hi <= lo


# --------------------------------------------------------------------------- colour maps


def test_colormap_grayscale_and_rainbow():
    g = TransferFunction.from_colormap("grayscale")
    np.testing.assert_array_equal(g.color_at(0.0), (0, 0, 0))
    np.testing.assert_array_equal(g.color_at(1.0), (1, 1, 1))
    assert g.opacity_at(0.0) == 0 and g.opacity_at(1.0) == 1
    np.testing.assert_allclose(g.color_at(0.37), (0.37,) * 3)
    r = TransferFunction.from_colormap("rainbow")
    assert np.abs(r.color_at(0.0) - r.color_at(1.0)).max() > 0.5
    b = TransferFunction.from_colormap("bone", opacity=0.4, n=5)
    assert len(b.points) == 5 and all(p.opacity == 0.4 for p in b.points)


def test_colormap_matches_matplotlib():
    matplotlib = pytest.importorskip("matplotlib")
    tf = TransferFunction.from_colormap("viridis", n=16, opacity=[0.0, 0.2, 1.0])
    cmap = matplotlib.colormaps["viridis"]
    for p in tf.points:
        np.testing.assert_allclose(p.color, cmap(p.x)[:3], atol=1e-6)
        np.testing.assert_allclose(tf.color_at(p.x), cmap(p.x)[:3], atol=1e-6)
    assert tf.opacity_at(0.0) == 0.0 and tf.opacity_at(1.0) == 1.0
    xs = np.array([p.x for p in tf.points])
    np.testing.assert_allclose([p.opacity for p in tf.points], np.interp(xs, [0, 0.5, 1], [0, 0.2, 1]))
    hu = TransferFunction.from_colormap("Viridis", units="HU", scalar_range=CT_RANGE)
    assert hu.points[0].x == -1024 and hu.points[-1].x == 3071
    np.testing.assert_allclose(hu.color_at(3071), cmap(1.0)[:3], atol=1e-6)


def test_colormap_errors():
    with pytest.raises(ParameterError, match="viridis"):
        TransferFunction.from_colormap("no-such-map")
    with pytest.raises(ParameterError, match="scalar_range"):
        TransferFunction.from_colormap("gray", units="HU")
    with pytest.raises(ParameterError, match="n"):
        TransferFunction.from_colormap("gray", n=1)
    with pytest.raises(ParameterError, match=r"opacity\[1\]"):
        TransferFunction.from_colormap("gray", opacity=[0, 3])


def test_presets_list_and_errors():
    assert transfer_presets() == ["spine", "ct-bone", "ct-soft-tissue", "grayscale"]
    for name in transfer_presets():
        tf = TransferFunction.preset(name)
        assert len(tf.points) >= 2
    assert TransferFunction.preset("spine", bone_opacity=0.3).opacity_at(0.6) == pytest.approx(0.3)
    with pytest.raises(ParameterError, match="name"):
        TransferFunction.preset("liver")
    with pytest.raises(ParameterError, match="unknown keyword"):
        TransferFunction.preset("grayscale", bone_opacity=0.3)
    soft = TransferFunction.preset("ct-soft-tissue")
    r, g, b = soft.color_at(0.0)
    assert r > g and r > b  # reddish soft tissue
    assert soft.opacity_at(1000) < soft.opacity_at(0)  # bone faint
    bone = TransferFunction.preset("ct-bone")
    assert bone.opacity_at(100) == 0 and bone.opacity_at(1200) == pytest.approx(0.9)


def test_density_threshold_makes_everything_below_transparent():
    tf = TransferFunction.preset("ct-bone")
    cut = tf.with_opacity_below(500.0)
    values = np.linspace(-1024, 3071, 2000)
    below, above = values < 500.0 - 1e-3, values >= 500.0
    assert np.all(cut.opacity_at(values[below]) == 0)
    np.testing.assert_allclose(cut.opacity_at(values[above]), tf.opacity_at(values[above]), atol=1e-12)
    assert min(lo for lo, _ in cut.visible_ranges()) >= 500.0 - 1e-3
    everything = tf.with_opacity_below(5000.0)
    assert everything.visible_ranges() == []
