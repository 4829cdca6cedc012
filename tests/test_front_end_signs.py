"""What the front ends tell the user (issue 28): the web page's title names the series and
spinevtk, its status line reads the voxel and level under the mouse, the desktop's transfer-function
strip has its axes in HU and opacity, and both viewers show a busy sign while the frame is stale.
The page in a real browser is in the last test (headless Chromium, as tests/test_web_browser.py)."""

from __future__ import annotations

import os

import pytest
import pyvista as pv

import spinevtk as sv
from spinevtk.viewer import Scene, Viewer, describe_voxel
from spinevtk.viewer.scene import BUSY_SIGN

SIZE = (200, 200)


@pytest.fixture(scope="module")
def levels_phantom():
    """A phantom and its vertebra levels, so that the readout can name a level."""
    image, truth = sv.data.spine_phantom(shape=(24, 128, 128), seed=1, spacing=(1.5, 1.5, 3.0))
    return image, sv.label_vertebrae(image, sv.segment_spine(image))


def _web(image, mask=None):
    pytest.importorskip("trame")
    from spinevtk.viewer.web import WebViewer

    return WebViewer(Scene(image, pv.Plotter(off_screen=True, window_size=SIZE), mask=mask))


def _a_pixel_on_the_spine(scene) -> tuple[int, int, dict]:
    """A display pixel (x from the left, y from the bottom) whose readout names a level."""
    scene.pixels()
    for y in range(SIZE[1] // 2, SIZE[1], 7):
        for x in range(SIZE[0] // 2 - 30, SIZE[0] // 2 + 30, 5):
            voxel = scene.readout_at(x, y)
            if voxel is not None and voxel.get("level"):
                return x, y, voxel
    raise AssertionError("no pixel of the picture looks at a named level")


def test_the_web_page_is_titled_by_the_series(tmp_path):
    image, _ = sv.data.spine_phantom(shape=(8, 48, 48), seed=2)
    sv.data.write_dicom_series(image, tmp_path / "exam", seed=21)
    from_dicom = sv.read_dicom(tmp_path / "exam")
    series = sv.get_metadata(from_dicom)["series"]
    web = _web(from_dicom)
    assert web.state.trame__title == f"spinevtk - {series}" and series
    web.scene.plotter.close()
    phantom = _web(image)
    assert phantom.state.trame__title == "spinevtk - image (no DICOM series)"
    phantom.scene.plotter.close()


def test_the_web_status_line_reads_the_voxel_and_level_under_the_mouse(levels_phantom):
    image, levels = levels_phantom
    web = _web(image, mask=levels)
    try:
        x, y, voxel = _a_pixel_on_the_spine(web.scene)
        # the page sends the position of the vtk.js mouse-move event: display pixels, from the bottom left
        web._on_mouse_move({"x": x, "y": y, "z": 0})
        status = web.state.status
        assert describe_voxel(voxel, index=False) in status
        assert str(voxel["level"]) in status and f"{voxel['value']:.0f} HU" in status
        web._on_mouse_move({"x": 0, "y": 0, "z": 0})  # the black corner: no voxel
        assert "LPS" not in web.state.status.split("slices at")[0]
    finally:
        web.scene.plotter.close()


def test_the_web_page_shows_the_busy_sign_while_the_frame_is_stale(levels_phantom, monkeypatch):
    image, levels = levels_phantom
    web = _web(image, mask=levels)
    seen = []
    flushed = []
    monkeypatch.setattr(type(web.state), "flush", lambda state, *a, **k: flushed.append(bool(state.busy)))
    web.ctrl.view_update = lambda *a, **k: seen.append((bool(web.state.busy), web.state.status))
    try:
        web._on_mode("mip")  # a mode switch
        web.set_opacity_point(1, opacity=0.5)  # a transfer-function change
        assert [busy for busy, _ in seen] == [True, True]  # the frame is made while the sign shows
        assert all(status.startswith(BUSY_SIGN) for _, status in seen)
        assert flushed and all(flushed)  # the sign is sent before the frame, not with it
        assert web.state.busy is False and not web.state.status.startswith(BUSY_SIGN)
    finally:
        web.scene.plotter.close()


def test_the_web_page_shows_the_busy_sign_while_a_resized_view_is_drawn(levels_phantom):
    image, levels = levels_phantom
    web = _web(image, mask=levels)
    window = web.scene.plotter.ren_win
    during = []
    window.AddObserver("StartEvent", lambda *_: during.append((bool(web.state.busy), web.state.status)))
    try:
        web.scene.pixels()
        assert during[-1] == (False, web.state.status) and not web.state.status.startswith(BUSY_SIGN)
        window.SetSize(160, 120)  # what trame does when the page's view changes size
        assert web.state.busy is True and web.state.status.startswith(BUSY_SIGN)
        window.Render()  # the frame at the new size
        assert during[-1][0] is True and during[-1][1].startswith(BUSY_SIGN)
        assert web.state.busy is False and not web.state.status.startswith(BUSY_SIGN)
    finally:
        web.scene.plotter.close()


def test_the_desktop_editor_axes_are_hu_and_opacity(levels_phantom):
    from vtkmodules.vtkChartsCore import vtkAxis

    image, _ = levels_phantom
    viewer = Viewer(image, off_screen=True, window_size=(320, 240))
    try:
        editor = viewer.add_transfer_function_editor()
        assert editor.chart.GetAxis(vtkAxis.BOTTOM).GetTitle() == "HU"
        assert editor.chart.GetAxis(vtkAxis.LEFT).GetTitle() == "opacity"
    finally:
        viewer.plotter.close()


def test_the_desktop_draws_a_quick_frame_with_the_busy_sign_before_the_still_one(levels_phantom):
    image, _ = levels_phantom
    viewer = Viewer(image, off_screen=True, window_size=(240, 200))
    viewer.add_status_line()
    viewer.pixels()  # PyVista renders on render() only after a first picture or show()
    frames = []
    render = viewer.plotter.render

    def recording_render(*args, **kwargs):
        render(*args, **kwargs)
        frames.append((viewer._status[1].GetInput(), viewer.volume.get("step_size")))

    viewer.plotter.render = recording_render
    try:
        still_step = viewer.volume.get("step_size")
        viewer.next_mode()
        viewer.redraw_stale()  # what the "m" key does after the switch
        (busy_text, busy_step), (still_text, step) = frames
        assert busy_text.startswith(BUSY_SIGN) and busy_step == viewer.interactive_quality["step_size"]
        assert not still_text.startswith(BUSY_SIGN) and step == still_step
        assert not viewer.busy
    finally:
        viewer.plotter.close()


def test_the_page_in_a_browser_has_the_title_and_reads_the_voxel_under_the_mouse(tmp_path):
    from spinevtk.bench import web

    missing = web.browser_missing()
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set and the browser tests cannot run: {missing}")
        pytest.skip(missing)
    from selenium.webdriver.common.action_chains import ActionChains

    image, _ = sv.data.spine_phantom(shape=(16, 96, 96), seed=4, spacing=(1.5, 1.5, 3.0))
    sv.data.write_dicom_series(image, tmp_path / "exam", seed=41)
    shown_image = sv.read_dicom(tmp_path / "exam")
    title = f"spinevtk - {sv.get_metadata(shown_image)['series']}"
    view = (300, 300)
    # the server's scene, here: which pixel looks at the spine, and what the readout says there
    local = Scene(
        shown_image, pv.Plotter(off_screen=True, window_size=view), mask=sv.segment_spine(shown_image).mask
    )
    local.pixels()
    x, y = view[0] // 2, view[1] // 2
    # the browser rounds the mouse's position: any pixel next to (x, y) may be the one read
    expected = {
        describe_voxel(voxel, index=False)
        for voxel in (local.readout_at(x + dx, y + dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1))
        if voxel is not None
    }
    centre = local.readout_at(x, y)
    local.plotter.close()
    assert centre is not None and centre["label"] == 1  # the centre looks at the spine
    with web.running_server([tmp_path / "exam"]) as (url, _), web.chromium() as driver:
        element = web.open_viewer(driver, url, view_size=view)
        web.wait_for_still_frame(driver)
        assert driver.title == title
        # the mouse to the view's pixel (x, y from the bottom left): selenium's offsets are from the centre
        ActionChains(driver).move_to_element_with_offset(
            element, x - view[0] // 2, view[1] // 2 - 1 - y
        ).perform()
        status = web.wait_for(
            lambda: (lambda s: s if "LPS" in s.split("slices at")[0] else None)(
                driver.find_element("id", "status").text
            ),
            20,
            "the readout of the voxel under the mouse",
        )
        readout = status.split("slices at")[0].split("   |   ")[-2]  # the part before "slices at"
        assert readout in expected
