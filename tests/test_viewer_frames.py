"""Only the frames a user sees, at the quality they need (issue 26): the moving frames' sample
distance held to a frame rate and multisampling off while moving (spinevtk/viewer/detail.py), the
sampling parameters set without transfer-function work, and the web server's frame rules
(spinevtk/viewer/web_frames.py): an unchanged window is not drawn again, a frame left at the
moving size after a drag keeps the moving quality, and one small frame before serving."""

from __future__ import annotations

import math
import time

import pytest
import pyvista as pv

import spinevtk as sv
from spinevtk.errors import ParameterError
from spinevtk.viewer import Scene, Viewer
from spinevtk.viewer.detail import (
    FRAME_SHARE,
    SAMPLE_DISTANCE_RANGE,
    STEP_RANGE,
    next_quality,
    next_sample_distance,
)
from spinevtk.viewer.web_frames import FrameReuse, InBetweenQuality, warm_up

SIZE = (160, 160)


@pytest.fixture(scope="module")
def phantom():
    image, _ = sv.data.spine_phantom(shape=(16, 64, 64), seed=3)
    return image


def test_the_sample_distance_follows_the_frame_time():
    budget = FRAME_SHARE / 20.0
    # rays go as 1 / d**2: a frame 4 times the budget doubles d, a quarter of it halves d
    assert next_sample_distance(2.0, 4 * budget, 20.0) == pytest.approx(4.0)
    assert next_sample_distance(4.0, budget / 4, 20.0) == pytest.approx(2.0)
    assert next_sample_distance(3.0, 0.8 * budget, 20.0) == 3.0  # within the band: no change
    assert next_sample_distance(3.0, 2.0 * budget, 20.0) == pytest.approx(round(3 * math.sqrt(2) * 4) / 4)
    assert next_sample_distance(6.0, 100 * budget, 20.0) == SAMPLE_DISTANCE_RANGE[1]
    assert next_sample_distance(1.5, budget / 100, 20.0) == SAMPLE_DISTANCE_RANGE[0]


def test_the_step_grows_only_where_the_rays_are_fewest_and_comes_back_first():
    budget = FRAME_SHARE / 20.0
    slow, fast = 2.0 * budget, budget / 4.0
    largest = SAMPLE_DISTANCE_RANGE[1]
    assert next_quality({"step_size": 3.0, "image_sample_distance": 4.0}, slow, 20.0, 3.0) == {
        "step_size": 3.0,
        "image_sample_distance": round(4 * math.sqrt(2) * 4) / 4,
    }
    grown = next_quality({"step_size": 3.0, "image_sample_distance": largest}, slow, 20.0, 3.0)
    assert grown == {"step_size": STEP_RANGE[1], "image_sample_distance": largest}  # 3 x 2, at most 4
    back = next_quality(grown, fast, 20.0, 3.0)
    assert back == {"step_size": 3.0, "image_sample_distance": largest}  # the step first
    assert next_quality(back, fast, 20.0, 3.0)["image_sample_distance"] == largest / 2


def _turn(viewer, frames):
    camera = viewer.plotter.renderer.GetActiveCamera()
    for _ in range(frames):
        camera.Azimuth(3.0)
        viewer.plotter.ren_win.Render()


def test_moving_frames_are_held_to_the_frame_rate_without_multisampling(phantom):
    # 240 fps asks for 3 ms a frame; each frame here takes 20 ms or more (a pause inside it: a small
    # frame on an idle machine may take only a few ms), so the distance grows to its largest
    viewer = Viewer(phantom, off_screen=True, window_size=SIZE, interactive_fps=240.0)
    viewer.plotter.renderer.AddObserver("StartEvent", lambda *_: time.sleep(0.02))
    try:
        window = viewer.plotter.ren_win
        window.SetMultiSamples(4)
        still = {name: viewer.volume.get(name) for name in ("step_size", "image_sample_distance")}
        viewer.start_interaction()
        assert window.GetMultiSamples() == 0
        assert viewer.volume.get("step_size") == 3.0 and viewer.volume.get("image_sample_distance") == 4.0
        _turn(viewer, 6)
        assert len(viewer.moving_frame_times_s) == 6
        assert viewer.interactive_quality == {
            "step_size": STEP_RANGE[1],
            "image_sample_distance": SAMPLE_DISTANCE_RANGE[1],
        }
        assert viewer.volume.mapper.GetImageSampleDistance() == SAMPLE_DISTANCE_RANGE[1]
        assert viewer.volume.mapper.GetSampleDistance() == pytest.approx(STEP_RANGE[1] * min(phantom.spacing))
        viewer.end_interaction()
        assert window.GetMultiSamples() == 4
        assert {n: viewer.volume.get(n) for n in still} == still
        assert viewer.volume.mapper.GetImageSampleDistance() == still["image_sample_distance"]
        viewer.start_interaction()  # the next interaction starts where the last one ended
        assert viewer.volume.get("image_sample_distance") == SAMPLE_DISTANCE_RANGE[1]
        viewer.end_interaction()
    finally:
        viewer.plotter.close()


def test_fast_moving_frames_get_more_rays_and_a_fixed_quality_stays(phantom):
    # 1 fps leaves 0.75 s a frame: a 160 x 160 frame takes far less, so the distance shrinks
    viewer = Viewer(phantom, off_screen=True, window_size=SIZE, interactive_fps=1.0)
    fixed = Viewer(phantom, off_screen=True, window_size=SIZE, interactive_fps=None)
    try:
        viewer.start_interaction()
        _turn(viewer, 6)
        assert viewer.interactive_quality["image_sample_distance"] == SAMPLE_DISTANCE_RANGE[0]
        viewer.end_interaction()
        fixed.start_interaction()
        _turn(fixed, 4)
        assert fixed.interactive_quality == {"step_size": 3.0, "image_sample_distance": 4.0}
        assert fixed.volume.get("image_sample_distance") == 4.0
        fixed.end_interaction()
    finally:
        viewer.plotter.close()
        fixed.plotter.close()
    with pytest.raises(ParameterError, match="interactive_fps"):
        Viewer(phantom, off_screen=True, window_size=SIZE, interactive_fps=0.0)


def test_sampling_parameters_skip_the_transfer_function_work(phantom, monkeypatch):
    volume = sv.SpineVolume(phantom, mode="phong", tf="ct-bone")
    derived = []
    monkeypatch.setattr(type(volume), "_update_leap_map", lambda self, tf: derived.append(tf))
    volume.set(step_size=2.0, image_sample_distance=3.0)
    assert derived == []  # no brick codes, no transfer-function tables for a new step
    assert volume.mapper.GetSampleDistance() == pytest.approx(2.0 * min(phantom.spacing))
    assert volume.mapper.GetImageSampleDistance() == 3.0
    volume.set(step_size=0.5, ambient=0.2)  # anything else: the whole update, as before
    assert len(derived) == 1 and volume.mapper.GetSampleDistance() == pytest.approx(
        0.5 * min(phantom.spacing)
    )
    volume.set(preintegrate=True)
    derived.clear()
    volume.set(step_size=1.0)  # pre-integration's tables hold the step: rebuilt
    assert len(derived) == 1


class _FakeApp:
    """trame-vtk's vtkWebApplication as far as FrameReuse uses it: counts what reaches it."""

    def __init__(self):
        self.invalidated, self.asked = 0, []
        self.encoding = 0  # asks until the frame drawn last is encoded

    def InvalidateCache(self, view):
        self.invalidated += 1

    def StillRenderToBuffer(self, view, mtime, quality):
        self.asked.append(mtime)
        self.encoding = max(self.encoding - 1, 0)
        return f"picture {len(self.asked)}"

    def GetHasImagesBeingProcessed(self, view):
        return self.encoding > 0


def test_an_unchanged_window_is_not_drawn_again(phantom):
    scene = Scene(phantom, pv.Plotter(off_screen=True, window_size=SIZE), mode="phong")
    app = _FakeApp()
    frames = FrameReuse(app, scene.plotter.ren_win)
    window = scene.plotter.ren_win
    try:
        window.Render()
        app.InvalidateCache(window)  # the page asks again; nothing changed
        app.StillRenderToBuffer(window, 1234, 95)
        assert app.invalidated == 0 and app.asked == [0] and frames.reused == 1  # the frame that is there

        def changes_draw(change):
            window.Render()
            change()
            app.InvalidateCache(window)
            app.StillRenderToBuffer(window, 77, 95)
            return app.asked[-1] == 77

        before = app.invalidated
        assert changes_draw(lambda: scene.plotter.renderer.GetActiveCamera().Azimuth(5.0))
        assert changes_draw(lambda: scene.show_layer("outline", False))
        assert changes_draw(lambda: scene.volume.set(ambient=0.31))
        assert changes_draw(lambda: scene.set_light(30.0, 10.0, 0.8))
        assert changes_draw(lambda: window.SetSize(SIZE[0] + 20, SIZE[1]))
        assert changes_draw(frames.changed)  # what the page changes (WebViewer._changed)
        assert changes_draw(lambda: scene.set(mode="toon"))  # a new mode: its shader
        assert not changes_draw(lambda: None)  # and nothing at all: the frame that is there
        assert changes_draw(lambda: scene.volume.set(levels=7.0))  # a shader uniform alone
        assert app.invalidated == before + 8
    finally:
        scene.plotter.close()


def _web_scene_recording_steps(image):
    """A scene as the web front end has it (fixed moving quality, no still frame of its own) and
    the ray step (mm) each of its frames was drawn with."""
    scene = Scene(image, pv.Plotter(off_screen=True, window_size=SIZE), mode="phong", interactive_fps=None)
    scene.render_when_still = False
    drawn_with = []
    scene.plotter.ren_win.AddObserver(
        "EndEvent", lambda *_: drawn_with.append(scene.volume.mapper.GetSampleDistance()), 5.0
    )
    return scene, drawn_with


def test_a_frame_left_at_the_moving_size_keeps_the_moving_quality(phantom):
    scene, drawn_with = _web_scene_recording_steps(phantom)
    told = []
    rule = InBetweenQuality(scene, after_frame=lambda: told.append(1))
    window = scene.plotter.ren_win
    spacing = min(phantom.spacing)
    try:
        window.SetSize(80, 80)
        scene.start_interaction()
        window.Render()  # a moving frame at the moving size
        scene.end_interaction()
        window.Render()  # trame's last animation frame: still at the moving size
        assert drawn_with[-1] == pytest.approx(3.0 * spacing) and rule.frames_drawn == 1 and told == [1]
        assert scene.volume.get("step_size") == 0.5  # the still quality is back after it
        window.SetSize(*SIZE)
        window.Render()  # the page's still frame, at full size
        assert drawn_with[-1] == pytest.approx(0.5 * spacing) and rule.frames_drawn == 1
        window.SetSize(80, 80)
        window.Render()  # the moving size again, long after the drag: still quality
        assert drawn_with[-1] == pytest.approx(0.5 * spacing) and rule.frames_drawn == 1
    finally:
        scene.plotter.close()


def test_warm_up_draws_one_small_frame_and_leaves_the_window_as_it_was(phantom):
    scene = Scene(phantom, pv.Plotter(off_screen=True, window_size=SIZE), mode="phong")
    sizes = []
    scene.plotter.ren_win.AddObserver("EndEvent", lambda w, e: sizes.append(tuple(w.GetSize())))
    try:
        warm_up(scene, size=(48, 40))
        assert sizes == [(48, 40)] and tuple(scene.plotter.ren_win.GetSize()) == SIZE
    finally:
        scene.plotter.close()


def test_the_page_gets_the_frame_just_drawn_not_the_one_before(phantom):
    # the encoder works on its own thread: right after drawing, the application still holds the
    # previous picture; the server waits for the new one and sends that
    scene = Scene(phantom, pv.Plotter(off_screen=True, window_size=SIZE), mode="phong")
    app = _FakeApp()
    FrameReuse(app, scene.plotter.ren_win)
    window = scene.plotter.ren_win
    try:
        app.encoding = 3  # the first answer and one poll find it still encoding
        sent = app.StillRenderToBuffer(window, 55, 95)
        assert app.asked == [55, 0, 0, 0] and sent == "picture 4"  # drawn, polled twice, then taken
        app.encoding = 0
        app.asked.clear()
        window.SetSize(SIZE[0] + 4, SIZE[1])
        app.InvalidateCache(window)
        assert app.StillRenderToBuffer(window, 56, 95) == "picture 1" and app.asked == [56]  # encoded already
    finally:
        scene.plotter.close()


def test_the_pages_first_frame_is_quick_and_a_still_one_is_asked_for(phantom):
    scene, drawn_with = _web_scene_recording_steps(phantom)
    asked = []
    rule = InBetweenQuality(scene, refresh=lambda: asked.append(1))
    window = scene.plotter.ren_win
    spacing = min(phantom.spacing)
    try:
        window.Render()  # before serving (the warm-up): nothing pending, the still quality
        assert drawn_with == [pytest.approx(0.5 * spacing)] and asked == []
        rule.first_frame_pending = True  # what WebViewer.warm_up sets
        window.Render()
        assert drawn_with[-1] == pytest.approx(3.0 * spacing) and asked == [1]
        window.Render()  # the still frame that follows
        assert drawn_with[-1] == pytest.approx(0.5 * spacing) and asked == [1]
        assert scene.volume.get("step_size") == 0.5
    finally:
        scene.plotter.close()


def test_a_change_on_the_page_gets_a_quick_frame_then_one_still_frame(phantom):
    import asyncio

    pytest.importorskip("trame")
    from spinevtk.viewer.web import STILL_AFTER_S, WebViewer

    web = WebViewer(Scene(phantom, pv.Plotter(off_screen=True, window_size=SIZE), mode="phong"))
    steps = []
    web.ctrl.view_update = lambda *a, **k: steps.append((web.scene.volume.get("step_size"), web.scene.busy))

    async def two_changes_in_a_row():
        web.set_view("left")
        web.set_view("posterior")  # before the still frame of the first: it is shared
        assert steps == [(3.0, True), (3.0, True)]  # quick frames, the busy sign on
        await asyncio.sleep(STILL_AFTER_S + 0.1)

    try:
        asyncio.run(two_changes_in_a_row())
        assert steps == [(3.0, True), (3.0, True), (0.5, True)]  # then one still frame
        assert web.scene.busy is False and web.state.busy is False
        assert web.scene.volume.get("step_size") == 0.5
        web.set_view("anterior")  # no server loop running (a script): the still frame at once
        assert steps[-1] == (0.5, True) and len(steps) == 4 and web.state.busy is False
    finally:
        web.scene.plotter.close()
