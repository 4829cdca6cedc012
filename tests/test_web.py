"""The web front end without a browser: each page control reaches the scene (the handlers the page
triggers, called directly), the scene's probe gives the label the status lines show, and
``spinevtk serve`` refuses a taken port in one line.

Skipped where the web extra (trame) is missing, never when CI is set.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import numpy as np
import pytest
import pyvista as pv

import spinevtk as sv
from spinevtk.viewer import Scene, Viewer, describe_voxel


def _need_trame():
    try:
        import trame  # noqa: F401
        import trame_vtk  # noqa: F401
        import trame_vuetify  # noqa: F401
    except ImportError as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"the web extra is not installed: {exc}")


@pytest.fixture
def small(small_phantom):
    image, truth = small_phantom
    return image, truth


@pytest.fixture
def app(small):
    _need_trame()
    from spinevtk.viewer.web import WebViewer

    image, truth = small
    scene = Scene(image, pv.Plotter(off_screen=True, window_size=(200, 200)), mask=truth)
    yield WebViewer(scene)
    scene.plotter.close()


def test_probe_gives_the_segmentation_label_at_a_patient_point(small):
    image, truth = small
    scene = Scene(image, pv.Plotter(off_screen=True, window_size=(64, 64)), mask=truth)
    labels = np.asarray(truth.active_scalars)
    inside = int(np.flatnonzero(labels)[0])
    outside = int(np.flatnonzero(labels == 0)[0])
    for flat, label in ((inside, labels[inside]), (outside, 0)):
        point = image.points[flat]
        voxel = scene.probe(point)
        assert voxel["label"] == label
        assert voxel["value"] == np.asarray(image.active_scalars)[flat]
        assert np.allclose(voxel["position_mm"], point)
        assert f"label {label}" in describe_voxel(voxel)
    without_mask = Scene(image, pv.Plotter(off_screen=True, window_size=(64, 64)))
    assert without_mask.probe(image.points[inside])["label"] is None
    assert "label" not in describe_voxel(without_mask.probe(image.points[inside]))
    scene.plotter.close()
    without_mask.plotter.close()


def test_the_desktop_viewer_is_the_scene_with_a_gui(small):
    image, truth = small
    viewer = Viewer(image, mask=truth, off_screen=True, window_size=(200, 200))
    assert isinstance(viewer, Scene)
    viewer.add_status_line()
    viewer._hovered = viewer.probe(image.points[int(np.flatnonzero(np.asarray(truth.active_scalars))[0])])
    assert "label 1" in viewer.status_text()  # one probe, one description, both front ends
    viewer.plotter.close()


def test_mode_switch_gives_the_modes_own_parameters_and_defaults(app):
    app.state.mode = "toon"
    app._on_mode("toon")
    assert app.scene.volume.mode.name == "toon"
    levels = next(p for p in sv.get_mode("toon").parameters if p.name == "levels")
    assert app.state.param_levels == levels.default == app.scene.volume.get("levels")
    app._on_parameter("levels", 2)
    assert app.scene.volume.get("levels") == 2
    app._on_mode("cel")  # the user's levels stay (as in SpineVolume); cel's own default for the rest
    assert app.state.param_levels == 2 == app.scene.volume.get("levels")
    width = next(p for p in sv.get_mode("cel").parameters if p.name == "outline_width")
    assert app.state.param_outline_width == width.default == app.scene.volume.get("outline_width")
    app._on_parameter("roughness", 0.9)  # pbr's, not cel's: ignored
    assert "mode cel" in app.status_text()


def test_clip_crop_slices_and_layers_reach_the_scene(app, small):
    image, truth = small
    b = np.asarray(image.bounds).reshape(3, 2)
    app._on_clip(True, "P-A (y)", 0.0, True)  # a new normal: the plane starts through the centre
    assert np.allclose(app.scene.clip_plane[0], image.center)
    app._on_clip(True, "P-A (y)", float(b[1].mean()) + 5.0, True)  # then its slider moves it
    origin, normal = app.scene.clip_plane
    assert np.allclose(normal, (0, -1, 0)) and origin[1] == pytest.approx(b[1].mean() + 5.0)
    app._on_clip(True, "I-S (z)", float(b[1].mean()) + 5.0, False)  # another normal: the centre again
    origin, normal = app.scene.clip_plane
    assert np.allclose(normal, (0, 0, 1)) and np.allclose(origin, image.center)
    assert app.state.clip_position == pytest.approx(image.center[2])
    app._on_clip(False, "I-S (z)", 0.0, False)
    assert app.scene.clip_plane is None
    crop = [[b[0, 0] + 2, b[0, 1] - 2], [b[1, 0] + 3, b[1, 1] - 3], [b[2, 0], b[2, 1]]]
    app._on_crop(True, *crop)
    assert np.allclose(app.scene.crop_bounds, np.ravel(crop))
    app._on_crop(True, [5.0, 5.0], *crop[1:])  # an empty range while dragging: the box stays
    assert np.allclose(app.scene.crop_bounds, np.ravel(crop))
    app._on_crop(False, *crop)
    assert app.scene.crop_bounds is None
    point = image.points[int(np.flatnonzero(np.asarray(truth.active_scalars))[0])]
    app._on_slices(*point)
    assert np.allclose(app.scene.slice_point, point)
    assert "label 1" in app.state.status and "HU" in app.state.status  # the voxel where the slices cross
    app._on_layer("surface", True)
    assert app.scene.layer_visible("surface")
    app.set_view("superior")
    position, focal = (np.asarray(app.state.camera[k]) for k in ("position", "focal_point"))
    assert (position - focal)[2] > 0.99 * np.linalg.norm(position - focal)  # from the head: +S


def test_opacity_points_edit_the_transfer_function_in_hu(app):
    points = app.state.tf_points
    index = len(points) - 1
    app._on_tf_point(index, "opacity", 0.25)
    tf = app.scene.volume.transfer_function.in_units(app.scene.volume.scalar_range)
    assert tf.points[index].opacity == pytest.approx(0.25)
    assert app.state.tf_points[index]["opacity"] == pytest.approx(0.25)
    assert app.state.preset == "custom" and "preset custom" in app.status_text()
    app._on_tf_point(index, "hu", 300.0)
    moved = app.scene.volume.transfer_function.in_units(app.scene.volume.scalar_range)
    assert any(p.x == pytest.approx(300.0) and p.opacity == pytest.approx(0.25) for p in moved.points)
    count = len(app.state.tf_points)
    app.add_opacity_point()
    assert len(app.state.tf_points) == count + 1
    app.remove_opacity_point(0)
    assert len(app.state.tf_points) == count
    app._on_tf_point(99, "opacity", 0.5)  # no such point: the page is told the function as it is
    assert len(app.state.tf_points) == count
    assert app.state.tf_plot.startswith("data:image/png;base64,")
    app.state.preset = "grayscale"
    app._on_preset("grayscale")
    assert app.scene.volume.transfer_function == sv.TransferFunction.preset("grayscale")


def test_serve_refuses_a_taken_port_in_one_line():
    _need_trame()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        run = subprocess.run(
            [sys.executable, "-m", "spinevtk.cli", "serve", "--port", str(port)],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert run.returncode == 2
    assert f"127.0.0.1:{port}" in run.stderr and run.stderr.count("\n") == 1
