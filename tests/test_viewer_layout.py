"""The viewer's layout: nothing covers the 3D view, at any window size (off-screen, no display)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from spinevtk.viewer import KEYS, Viewer, help_text
from spinevtk.viewer.layout import DEFAULT_WINDOW, overlaps, viewer_layout, window_size_for_screen

SIZES = [(160, 120), (640, 480), (1024, 768), (1280, 1024), (1920, 1080), (3000, 600), (400, 1500)]


def _area(r):
    return (r[2] - r[0]) * (r[3] - r[1])


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("count", [1, 3, 8])
def test_the_panels_tile_the_window_without_overlapping(size, count):
    layout = viewer_layout(*size, sliders=count, editor=True, status=True)
    panels = [layout[name] for name in ("scene", "editor", "status", "column")]
    for a, b in itertools.combinations(panels, 2):
        assert not overlaps(a, b)
    assert sum(_area(r) for r in panels) == pytest.approx(1.0)  # together they fill the window
    assert all(0 <= v <= 1 for r in panels for v in r)
    width, height = size
    # the 3D view keeps most of a usual window (a third of a thumbnail's)
    assert _area(layout["scene"]) > (0.45 if min(size) >= 480 else 0.3)
    column = layout["column"]
    assert len(layout["slots"]) == len(layout["sliders"]) == count
    for a, b in itertools.combinations(layout["slots"], 2):
        assert not overlaps(a, b)  # one slider's text never reaches another's
    for slot, (pa, pb) in zip(layout["slots"], layout["sliders"]):
        assert column[0] <= slot[0] and slot[2] <= column[2] and column[1] <= slot[1] and slot[3] <= column[3]
        for x, y in (pa, pb):
            assert slot[0] < x < slot[2] and slot[1] < y < slot[3]
        slot_px = (slot[3] - slot[1]) * height
        # the value above the tube, the title below it, and the handle between fit in the slot
        assert (2 * layout["text_height"] + layout["handle_width"]) * height <= 0.7 * slot_px


def test_without_panels_the_scene_is_the_whole_window():
    assert viewer_layout(800, 600)["scene"] == (0.0, 0.0, 1.0, 1.0)
    only_editor = viewer_layout(800, 600, editor=True)
    assert only_editor["column"] is None and only_editor["scene"][2] == 1.0 and only_editor["scene"][1] > 0


def test_the_window_is_sized_to_the_screen_when_known():
    assert window_size_for_screen((1920, 1080)) == (1536, 864)
    assert window_size_for_screen((0, 0)) == DEFAULT_WINDOW == (1024, 768)
    assert window_size_for_screen(None) == DEFAULT_WINDOW


@pytest.fixture()
def full_viewer(small_phantom):
    image, truth = small_phantom
    v = Viewer(image, mask=truth, off_screen=True, window_size=(640, 480), mode="toon")
    v.add_parameter_sliders()
    v.add_light_sliders()
    v.add_transfer_function_editor()
    v.add_status_line()
    yield v
    v.plotter.close()


def _region(pixels, rect):
    """The pixels of a normalized (xmin, ymin, xmax, ymax) rectangle (image rows run top down)."""
    height, width = pixels.shape[:2]
    x0, y0, x1, y1 = rect
    return pixels[
        int(round((1 - y1) * height)) : int(round((1 - y0) * height)),
        int(round(x0 * width)) : int(round(x1 * width)),
    ]


def test_the_viewer_puts_each_part_in_its_own_place_and_keeps_it_on_resize(full_viewer):
    v = full_viewer
    for size in ((640, 480), (900, 700), (500, 800)):
        v.plotter.window_size = size
        v.pixels()
        expected = viewer_layout(*size, sliders=4, editor=True, status=True)
        assert v.layout == expected
        assert v.plotter.renderer.GetViewport() == pytest.approx(expected["scene"])
        assert v.editor.renderer.GetViewport() == pytest.approx(expected["editor"])
        assert v._status[0].GetViewport() == pytest.approx(expected["status"])
        for widget, (a, b) in zip(v._sliders, expected["sliders"]):
            rep = widget.GetRepresentation()
            for point, want in ((rep.GetPoint1Coordinate(), a), (rep.GetPoint2Coordinate(), b)):
                assert point.GetCoordinateSystemAsString() == "Normalized Display"
                assert point.GetValue()[:2] == pytest.approx(want)
                assert not overlaps((*want, *want), expected["scene"]) and want[0] > expected["scene"][2]


def test_no_widget_pixel_lands_in_the_3d_view_and_each_slider_stays_in_its_slot(full_viewer):
    v = full_viewer
    everything = v.pixels()
    scene = _region(everything, v.layout["scene"])
    assert (scene.max(axis=-1) > 40).mean() > 0.05  # the volume is drawn there
    for widget in v._sliders:
        widget.Off()
    v.editor.renderer.DrawOff()
    v._status[0].DrawOff()
    bare = v.pixels()
    assert np.array_equal(_region(bare, v.layout["scene"]), scene)  # not one pixel of a widget
    column = v.layout["column"]
    height = everything.shape[0]
    assert np.abs(_region(everything, column).astype(int) - _region(bare, column)).max() > 100  # drawn there
    for widget, slot in zip(v._sliders, v.layout["slots"]):
        widget.On()
        drawn = np.abs(v.pixels().astype(int) - bare).max(axis=-1) > 0
        rows, cols = np.nonzero(drawn)
        widget.Off()
        assert rows.size
        top, bottom = (1 - slot[3]) * height, (1 - slot[1]) * height
        assert top - 1 <= rows.min() and rows.max() <= bottom + 1  # title and value inside the slot
        assert cols.min() >= column[0] * everything.shape[1] - 1


def test_the_status_line_names_mode_and_preset_and_follows_m(full_viewer):
    v = full_viewer
    v.pixels()
    text = v._status[1].GetInput()
    assert "mode toon" in text and "preset ct-bone" in text and "step" in text and "sampling" in text
    v.plotter.iren.interactor.SetKeySym("m")
    v.plotter.iren.interactor.InvokeEvent("KeyPressEvent")
    assert f"mode {v.volume.mode.name}" in v._status[1].GetInput() and v.volume.mode.name != "toon"
    style = v.plotter.iren.interactor.GetInteractorStyle()
    style.InvokeEvent("StartInteractionEvent")
    v.pixels()
    v.pixels()
    assert "fps" in v.status_text()  # while moving
    style.InvokeEvent("EndInteractionEvent")
    assert "fps" not in v.status_text()
    v._hovered = v.probe(v.image.center)
    assert " mm " in v.status_text() and "HU" in v.status_text()


def test_h_and_question_mark_toggle_a_help_listing_every_key(full_viewer):
    v = full_viewer
    interactor = v.plotter.iren.interactor
    assert not v.help_shown
    for key in ("h", "h", "question", "question"):
        before = v.help_shown
        interactor.SetKeySym(key)
        interactor.InvokeEvent("KeyPressEvent")
        assert v.help_shown != before
    text = help_text()
    for key in KEYS:
        if key not in "123456":
            assert f"  {key}  " in text
    assert "1-6" in text
    assert v.layer_visible("volume")  # h no longer hides the volume: u does
    interactor.SetKeySym("u")
    interactor.InvokeEvent("KeyPressEvent")
    assert not v.layer_visible("volume")


def test_the_window_title_names_the_series(small_phantom):
    image, _ = small_phantom
    v = Viewer(image, off_screen=True, window_size=(64, 64))
    try:
        assert v.plotter.title.startswith("spinevtk - ")
    finally:
        v.plotter.close()
