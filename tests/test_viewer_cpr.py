"""The CPR panel beside the 3D view (issue 27): the straightened spine's sagittal plane with the
level names, linked to the 3D view. A click on a level's middle in the panel centres the camera on
that level and puts the slices there; the desktop panel has a viewport of its own. Off-screen, on
the levels phantom named by spinevtk's own levels."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import spinevtk as sv
from spinevtk.viewer import KEYS, Scene, Viewer, help_text
from spinevtk.viewer.layout import overlaps, viewer_layout


@pytest.fixture(scope="module")
def phantom_levels():
    image, _ = sv.data.spine_levels_phantom()
    return image, sv.label_vertebrae(image)


def body_middle(panel, value):
    """The panel pixel (column, row) in the middle of a level's body: on the row of its name, the
    middle of the first (most anterior) run of its pixels."""
    row = next(m[2] for m in panel.marks if m[0] == value)
    columns = np.nonzero(panel.labels[row] == value)[0]
    first_run = columns[: int(np.argmax(np.diff(np.append(columns, columns[-1] + 2)) > 1)) + 1]
    return panel.gutter_px + (first_run[0] + first_run[-1]) / 2.0, row


def _need_trame():
    """Skip where the web extra is missing, never when CI is set (as tests/test_web.py does)."""
    try:
        import trame  # noqa: F401
        import trame_vtk  # noqa: F401
        import trame_vuetify  # noqa: F401
    except ImportError as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"the web extra is not installed: {exc}")


def focal_point(scene) -> np.ndarray:
    return np.asarray(scene.plotter.renderer.GetActiveCamera().GetFocalPoint())


@pytest.fixture()
def scene(phantom_levels):
    image, levels = phantom_levels
    s = Scene(image, pv.Plotter(off_screen=True, window_size=(200, 200)), mask=levels)
    yield s
    s.plotter.close()


def test_the_straightened_spine_is_made_only_when_the_panel_is_asked_for(scene):
    assert scene._straightened == {}  # a scene without the panel straightens nothing
    panel = scene.cpr_panel()
    cpr = scene.straightened
    assert cpr.image.dimensions[0] <= 5  # only the few mm across the canal that the sagittal plane needs
    assert panel.rgb.shape[0] == 600 and panel.rgb.dtype == np.uint8
    assert [m[1] for m in panel.marks] == ["T10", "T11", "T12", "L1", "L2", "L3", "L4", "L5", "sacrum"]
    rows = [m[2] for m in panel.marks]
    assert rows == sorted(rows)  # superior up


def test_a_click_on_a_levels_middle_centres_the_camera_and_the_slices_on_it(scene, phantom_levels):
    _, levels = phantom_levels
    panel = scene.cpr_panel()
    for value, name, _, _ in panel.marks:
        camera = scene.plotter.renderer.GetActiveCamera()
        before = np.asarray(camera.GetPosition()) - focal_point(scene)
        picked = scene.click_cpr(pixel=body_middle(panel, value))
        assert picked["level"] == name
        # the click's patient point lies in that vertebra (the voxel there carries its name)
        assert scene.probe(picked["patient_mm"])["level"] == name
        centroid = np.asarray(levels.centroids[name])
        assert np.linalg.norm(focal_point(scene) - centroid) < 2.0, name
        assert np.allclose(scene.slice_point, centroid, atol=1e-6)
        after = np.asarray(camera.GetPosition()) - focal_point(scene)
        assert np.allclose(
            after, before, atol=1e-6
        )  # the camera moved along, its direction and distance kept


def test_the_panel_maps_pixels_to_the_patient_and_back(scene):
    panel = scene.cpr_panel()
    cpr = scene.straightened
    for column, row in ((120.0, 100.0), (200.0, 450.0)):
        picked = scene.cpr_pick(pixel=(column, row))
        cpr_mm = np.asarray(picked["cpr_mm"])
        assert cpr_mm[0] == 0.0  # the mid-sagittal plane
        assert np.allclose(panel.to_pixel(cpr_mm), (column, row), atol=1e-6)
        assert np.allclose(cpr.from_patient(picked["patient_mm"]), cpr_mm, atol=0.05)
        assert scene.cpr_pick(cpr_mm=cpr_mm)["patient_mm"] == pytest.approx(picked["patient_mm"])
    # off the levels (in front of the bodies): the view centres on the point itself
    front = (panel.gutter_px + 2.0, 300.0)
    picked = scene.click_cpr(pixel=front)
    assert picked["level"] is None
    assert np.allclose(focal_point(scene), picked["patient_mm"], atol=1e-6)
    assert np.allclose(scene.slice_point, picked["patient_mm"])
    assert np.allclose(scene.cpr_focus_pixel(), front, atol=0.05)  # where the panel marks the focus
    # beyond the image (the panel's top corner, above the scan): the slices stay at its edge
    picked = scene.click_cpr(cpr_mm=(0.0, panel.y_mm[0], panel.z_mm[0]))
    low, high = np.reshape(scene.image.bounds, (3, 2)).T
    assert not np.all((low <= picked["patient_mm"]) & (picked["patient_mm"] <= high))  # outside indeed
    assert np.allclose(focal_point(scene), picked["patient_mm"], atol=1e-6)
    assert np.allclose(scene.slice_point, np.clip(picked["patient_mm"], low, high))
    assert all(block.n_points > 0 for block in scene._slices)
    # a click on a name in the gutter: that level
    value, name, row, _ = panel.marks[3]
    assert scene.click_cpr(pixel=(20.0, row + 3))["level"] == name


def test_every_view_of_the_panel_its_plane_its_slab_and_a_click_on_each_level(scene, phantom_levels):
    """The panel's six views: the coronal plane runs through the bodies in front of the canal, its
    columns across the patient; a MIP slab is nowhere darker than its thin plane and an average
    slab lies between; in each view a click on a level's middle centres the view on that level."""
    from spinevtk.render.cpr import _cut
    from spinevtk.viewer.cpr_link import CPR_VIEWS

    _, levels = phantom_levels
    assert scene.cpr_view == ("sagittal", "thin")
    seen = []
    for _ in CPR_VIEWS:
        panel = scene.cpr_panel()
        assert (panel.plane, panel.slab) == scene.cpr_view
        seen.append(scene.cpr_view)
        assert [m[1] for m in panel.marks] == ["T10", "T11", "T12", "L1", "L2", "L3", "L4", "L5", "sacrum"]
        for value, name, _, _ in panel.marks:
            picked = scene.click_cpr(pixel=body_middle(panel, value))
            assert picked["level"] == name, scene.cpr_view
            assert scene.probe(picked["patient_mm"])["level"] == name, scene.cpr_view
            assert np.linalg.norm(focal_point(scene) - levels.centroids[name]) < 2.0
            assert np.allclose(panel.to_pixel(picked["cpr_mm"]), body_middle(panel, value), atol=1e-6)
        if panel.plane == "coronal":
            assert panel.through_mm < -3.0  # in front of the canal: through the bodies
            assert panel.across_mm[0] < -50.0 and panel.across_mm[1] > 50.0  # across the patient
            with pytest.raises(sv.ParameterError, match="across_mm"):
                panel.y_mm
        scene.next_cpr_view()
    assert seen == list(CPR_VIEWS) and scene.cpr_view == CPR_VIEWS[0]  # round again
    wide = scene._straightened[(120.0, 120.0)]  # the views past the first need the wide grid
    for plane in ("sagittal", "coronal"):
        thin, mip, average = (_cut(wide, None, plane, slab, 10.0)[0] for slab in ("thin", "mip", "average"))
        assert np.all(mip >= thin) and np.all(average <= mip + 1e-3)
        assert (mip > thin + 100.0).mean() > 0.01  # the slab shows bone beside the plane
    with pytest.raises(sv.ParameterError, match="plane must be 'sagittal' or 'coronal'"):
        scene.cpr_view = ("axial", "thin")
    with pytest.raises(sv.ParameterError, match="slab 'thin', 'mip' or 'average'"):
        scene.cpr_view = ("coronal", "minip")


def test_focus_level_and_its_errors(scene, phantom_levels):
    _, levels = phantom_levels
    scene.focus_level("L1")
    assert np.allclose(focal_point(scene), levels.centroids["L1"])
    with pytest.raises(sv.ParameterError, match="no level 'C2'"):
        scene.focus_level("C2")
    with pytest.raises(sv.ParameterError, match="one of them"):
        scene.cpr_pick()
    image, _ = phantom_levels
    plain = Scene(image, pv.Plotter(off_screen=True, window_size=(64, 64)))
    with pytest.raises(sv.ParameterError, match="vertebra levels"):
        plain.cpr_panel()
    plain.plotter.close()


@pytest.mark.parametrize("size", [(640, 480), (1024, 768), (1920, 1080), (3000, 600), (400, 1500)])
def test_the_cpr_panel_tiles_the_window_with_the_others(size):
    layout = viewer_layout(*size, sliders=6, editor=True, status=True, cpr=True, cpr_aspect=0.44)
    panels = [layout[name] for name in ("scene", "editor", "status", "column", "cpr")]
    for a, b in itertools.combinations(panels, 2):
        assert not overlaps(a, b)
    assert sum((r[2] - r[0]) * (r[3] - r[1]) for r in panels) == pytest.approx(1.0)
    cpr, scene = layout["cpr"], layout["scene"]
    assert cpr[0] == pytest.approx(scene[2]) and cpr[2] == pytest.approx(layout["column"][0])  # beside
    assert (cpr[2] - cpr[0]) <= 0.3 + 1e-9 and (cpr[2] - cpr[0]) <= (scene[2] - scene[0]) + 1e-9
    # with three panels beside it, the 3D view keeps a quarter of a usual window (a fifth of a narrow one)
    assert (scene[2] - scene[0]) * (scene[3] - scene[1]) > (0.25 if min(size) >= 480 else 0.2)


@pytest.fixture()
def desktop(phantom_levels):
    image, levels = phantom_levels
    v = Viewer(image, mask=levels, off_screen=True, window_size=(900, 600))
    v.add_parameter_sliders()
    v.add_transfer_function_editor()
    v.add_status_line()
    yield v
    v.plotter.close()


def _region(pixels, rect):
    height, width = pixels.shape[:2]
    x0, y0, x1, y1 = rect
    return pixels[
        int(round((1 - y1) * height)) : int(round((1 - y0) * height)),
        int(round(x0 * width)) : int(round(x1 * width)),
    ]


def test_the_desktop_panel_has_its_own_viewport_and_a_click_on_it_moves_the_3d_view(desktop, phantom_levels):
    v = desktop
    _, levels = phantom_levels
    without = v.pixels()
    assert v.layout["cpr"] is None and not v.cpr_panel_shown
    assert v.toggle_cpr_panel() is True
    shown = v.pixels()
    layout = v.layout
    assert v._cpr_renderer.GetViewport() == pytest.approx(layout["cpr"])
    assert v.plotter.renderer.GetViewport() == pytest.approx(layout["scene"])
    for other in ("scene", "editor", "column", "status"):
        assert not overlaps(layout["cpr"], layout[other]), other
    assert v.editor.renderer.GetViewport() == pytest.approx(layout["editor"])
    panel = _region(shown, layout["cpr"])
    assert (panel.max(axis=-1) > 60).mean() > 0.1  # the plane is drawn in its viewport
    assert (_region(shown, layout["scene"]).max(axis=-1) > 40).mean() > 0.05  # and the volume in its own
    # the picture fills the panel's height, pixels square
    rows, columns = v.cpr_panel().rgb.shape[:2]
    top = v.cpr_display_point(0, 0)
    bottom = v.cpr_display_point(columns - 1, rows - 1)
    height_px = (layout["cpr"][3] - layout["cpr"][1]) * 600
    assert abs((top[1] - bottom[1]) - height_px * (rows - 1) / rows) < 2
    assert abs((bottom[0] - top[0]) / (top[1] - bottom[1]) - (columns - 1) / (rows - 1)) < 0.01
    before = v.pixels()
    value = next(m[0] for m in v.cpr_panel().marks if m[1] == "L4")
    x, y = v.cpr_display_point(*body_middle(v.cpr_panel(), value))
    picked = v.click_cpr_panel(x, y)
    assert picked["level"] == "L4"
    assert np.linalg.norm(focal_point(v) - levels.centroids["L4"]) < 2.0
    assert np.allclose(v.slice_point, levels.centroids["L4"])
    after = v.pixels()
    assert np.abs(_region(after, layout["scene"]).astype(int) - _region(before, layout["scene"])).max() > 50
    v.plotter.window_size = (700, 800)  # resized: the panel keeps its place, the picture its pixels square
    v.pixels()
    assert v._cpr_renderer.GetViewport() == pytest.approx(v.layout["cpr"])
    assert v.layout == viewer_layout(
        700, 800, sliders=len(v._sliders), editor=True, status=True, cpr=True, cpr_aspect=columns / rows
    )
    top, bottom = v.cpr_display_point(0, 0), v.cpr_display_point(columns - 1, rows - 1)
    assert abs((bottom[0] - top[0]) / (top[1] - bottom[1]) - (columns - 1) / (rows - 1)) < 0.01
    v.plotter.window_size = (900, 600)
    v.pixels()
    layout = v.layout
    # the focus line across the plane, at L4's row
    line_y = v._cpr_focus.GetPoint1()[1]
    assert abs((rows - 1 - line_y) - v.cpr_focus_pixel()[1]) < 1e-6
    assert v.click_cpr_panel(*[c * s for c, s in zip(layout["scene"][:2], (900, 600))]) is None  # not on it
    assert v.toggle_cpr_panel() is False  # hidden: the 3D view takes its room back
    assert v.layout["cpr"] is None and v.layout["scene"][2] == pytest.approx(layout["cpr"][2])
    assert v.plotter.renderer.GetViewport() == pytest.approx(v.layout["scene"])
    v.focus_point(v.image.center)
    v.set_view("anterior")
    assert np.abs(v.pixels().astype(int) - without).max() <= 2  # as it was before the panel


def test_the_key_c_is_in_the_help_and_the_key_table():
    assert "c" in KEYS and "CPR panel" in KEYS["c"]
    assert any(line.strip().startswith("c  CPR panel") for line in help_text().splitlines())
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert "| `c` | CPR panel on and off" in readme


def test_the_web_page_click_on_the_panel_reaches_the_scene(phantom_levels):
    """The web page's handler (what a click on the panel's picture sends), called directly: the
    picture shown at twice its size in a wider element (letterboxed across), a click on L3's body."""
    _need_trame()
    from spinevtk.viewer.web import WebViewer

    image, levels = phantom_levels
    scene = Scene(image, pv.Plotter(off_screen=True, window_size=(200, 200)), mask=levels)
    app = WebViewer(scene)
    assert app.state.has_levels and app.state.cpr_on
    assert app.state.cpr_png.startswith("data:image/png;base64,")
    rows, columns = scene.cpr_panel().rgb.shape[:2]
    column, row = body_middle(scene.cpr_panel(), next(m[0] for m in scene.cpr_panel().marks if m[1] == "L3"))
    shown_w, shown_h = 2 * columns + 100, 2 * rows  # 50 px of black each side of the picture
    picked = app.click_cpr_panel(50 + 2 * column, 2 * row, shown_w, shown_h)
    assert picked["level"] == "L3"
    assert np.linalg.norm(focal_point(scene) - levels.centroids["L3"]) < 2.0
    assert [app.state[f"slice_{a}"] for a in "xyz"] == pytest.approx(levels.centroids["L3"])
    assert app.state.camera["focal_point"] == pytest.approx(list(levels.centroids["L3"]))
    assert app.state.cpr_pick.startswith("L3 at")
    assert app.click_cpr_panel(10, 2 * row, shown_w, shown_h) is None  # on the black beside it
    # the menu's coronal view: the scene's panel and the page's picture follow
    assert app.state.cpr_views[0] == app.state.cpr_view == "sagittal" and len(app.state.cpr_views) == 6
    sagittal_png = app.state.cpr_png
    app.state.cpr_view = "coronal MIP 10 mm"
    app._on_cpr_view("coronal MIP 10 mm")
    assert scene.cpr_view == ("coronal", "mip")
    assert app.state.cpr_png.startswith("data:image/png;base64,") and app.state.cpr_png != sagittal_png
    app._on_cpr_view("axial")  # not a view of the menu: nothing changes
    assert scene.cpr_view == ("coronal", "mip")
    scene.plotter.close()


def test_on_the_real_abdomen_a_click_on_each_level_centres_the_view_on_it():
    """The shared real CT (TotalSegmentator's abdomen), named by spinevtk's own levels: a click on
    the middle of each body in the desktop panel lands in that vertebra and centres the camera and
    the slices on its centroid."""
    from conftest import REAL_CT

    if not REAL_CT.exists():
        pytest.skip(f"{REAL_CT} is absent (the real CT with its reference lives in ../shared)")
    image = sv.read_dicom(REAL_CT / "dicom")
    levels = sv.label_vertebrae(image)
    v = Viewer(image, mask=levels, off_screen=True, window_size=(800, 600))
    v.show_cpr_panel()
    panel = v.cpr_panel()
    names = [m[1] for m in panel.marks]
    assert {"L1", "L2", "L3", "L4", "L5"} <= set(names)
    for value, name, _, _ in panel.marks:
        picked = v.click_cpr_panel(*v.cpr_display_point(*body_middle(panel, value)))
        assert picked["level"] == name
        assert v.probe(picked["patient_mm"])["level"] == name  # the click's point is in that vertebra
        assert np.linalg.norm(focal_point(v) - levels.centroids[name]) < 2.0, name
        assert np.allclose(v.slice_point, levels.centroids[name])
    v.plotter.close()


def test_key_c_and_a_real_mouse_press_on_the_panel_go_through_the_interactor(desktop, phantom_levels):
    """The window's own events (as the interactor gets them from the display): key c shows the
    panel (PyVista keeps C for its cell picking); a left press on L5 in it centres the view on L5
    and does not start turning the camera."""
    v = desktop
    _, levels = phantom_levels
    interactor = v._interactor
    interactor.SetKeySym("c")
    interactor.InvokeEvent("KeyPressEvent")
    assert v.cpr_panel_shown and v.layout["cpr"] is not None
    v.pixels()
    panel = v.cpr_panel()
    x, y = v.cpr_display_point(*body_middle(panel, next(m[0] for m in panel.marks if m[1] == "L5")))
    camera = v.plotter.renderer.GetActiveCamera()
    direction = np.asarray(camera.GetDirectionOfProjection())
    interactor.SetEventInformation(int(round(x)), int(round(y)), 0, 0)
    interactor.InvokeEvent("LeftButtonPressEvent")
    interactor.SetEventInformation(int(round(x)) + 40, int(round(y)), 0, 0)
    interactor.InvokeEvent("MouseMoveEvent")  # a drag after the press would turn the 3D camera
    interactor.InvokeEvent("LeftButtonReleaseEvent")
    assert np.linalg.norm(focal_point(v) - levels.centroids["L5"]) < 2.0
    # the press was the panel's: without it, the drag turns the camera (0.15 of its direction, measured)
    assert np.allclose(camera.GetDirectionOfProjection(), direction, atol=1e-9)
    # key V: the panel's next view, its picture in the panel's actor
    for expected in (("sagittal", "mip"), ("sagittal", "average"), ("coronal", "thin")):
        interactor.SetKeySym("V")
        interactor.InvokeEvent("KeyPressEvent")
        assert v.cpr_view == expected
    shown = v._cpr_actor.GetMapper().GetInput()
    rows, columns = v.cpr_panel().rgb.shape[:2]
    assert shown.GetDimensions()[:2] == (columns, rows)
    flat = np.asarray(shown.GetPointData().GetScalars()).reshape(rows, columns, 3)[::-1]
    assert np.array_equal(flat, v.cpr_panel().rgb)
    interactor.SetKeySym("c")
    interactor.InvokeEvent("KeyPressEvent")
    assert not v.cpr_panel_shown


def _levels_file(image, tmp_path):
    path = tmp_path / "levels.nrrd"
    sv.write_image(image, path)
    return path


def test_view_levels_opens_the_window_with_the_panel(phantom_levels, tmp_path, monkeypatch):
    """``spinevtk view PATH --levels``: the vertebrae named, the window opened with the panel shown
    (not opened here: ``show`` is replaced)."""
    from spinevtk.cli import main

    image, levels = phantom_levels
    shown = []
    monkeypatch.setenv("DISPLAY", ":0")  # the command's check; the window stays off-screen
    monkeypatch.setattr(pv, "OFF_SCREEN", True)
    monkeypatch.setattr(Viewer, "show", lambda self, **_: shown.append(self))
    assert main(["view", str(_levels_file(image, tmp_path)), "--levels"]) == 0
    (viewer,) = shown
    assert viewer.cpr_panel_shown and viewer.levels.names == levels.names
    assert [m[1] for m in viewer.cpr_panel().marks][-3:] == ["L4", "L5", "sacrum"]
    viewer.plotter.close()


def test_serve_levels_gives_the_page_its_panel(phantom_levels, tmp_path, monkeypatch):
    """``spinevtk serve PATH --levels``: the page's scene has the named levels and the panel on
    (not served here: ``start`` is replaced)."""
    _need_trame()
    from spinevtk.cli import main
    from spinevtk.viewer.web import WebViewer

    image, levels = phantom_levels
    served = []
    monkeypatch.setattr(WebViewer, "start", lambda self, **_: served.append(self))
    assert main(["serve", str(_levels_file(image, tmp_path)), "--levels", "--port", "0"]) == 0
    (app,) = served
    assert app.state.cpr_on and app.scene.levels.names == levels.names
    assert app.state.cpr_png.startswith("data:image/png;base64,")
    app.scene.plotter.close()


def test_a_session_keeps_the_panel_and_its_view(phantom_levels, tmp_path):
    """Saved with the coronal MIP panel shown, a session opens with that panel; one saved without the
    panel closes it again."""
    image, levels = phantom_levels
    v = Viewer(image, mask=levels, off_screen=True, window_size=(600, 400))
    v.show_cpr_panel()
    v.cpr_view = ("coronal", "mip")
    v.save_state(tmp_path / "session.json")
    v.plotter.close()
    w = Viewer(image, mask=levels, off_screen=True, window_size=(600, 400))
    assert not w.cpr_panel_shown and w.cpr_view == ("sagittal", "thin")
    w.apply_state(tmp_path / "session.json")
    assert w.cpr_panel_shown and w.cpr_view == ("coronal", "mip") and w.layout["cpr"] is not None
    shown = w._cpr_actor.GetMapper().GetInput()
    rows, columns = w.cpr_panel().rgb.shape[:2]
    assert shown.GetDimensions()[:2] == (columns, rows)  # the coronal picture, not the first view's
    state = w.state()
    state["cpr_shown"], state["cpr_view"] = False, ["sagittal", "average"]
    w.apply_state(state)
    assert not w.cpr_panel_shown and w.cpr_view == ("sagittal", "average")
    with pytest.raises(sv.ParameterError, match="the session: cpr view"):
        w.apply_state({**state, "cpr_view": ["axial", "thin"]})
    assert w.cpr_view == ("sagittal", "average")  # a bad session leaves the viewer as it was
    w.plotter.close()
