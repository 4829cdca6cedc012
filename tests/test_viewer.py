"""The viewer, driven off-screen: clipping, cropping, layers, keys, level of detail, sessions."""

from __future__ import annotations

import json

import numpy as np
import pytest

import spinevtk as sv
from spinevtk.cli import main
from spinevtk.viewer import Viewer


@pytest.fixture()
def viewer(small_phantom):
    image, truth = small_phantom
    v = Viewer(image, mask=truth, off_screen=True, window_size=(160, 120))
    v.show_layer("outline", False)
    v.plotter.hide_axes()  # the orientation marker's corner would count as picture
    yield v
    v.plotter.close()


def _lit(pixels):
    return pixels.max(axis=-1) > 8


def test_clip_plane_removes_the_half_it_should(viewer):
    whole = viewer.pixels().astype(int)
    viewer.set_clip_plane(normal=(1.0, 0.0, 0.0))  # keep x > 0: the patient's left, the screen's right
    clipped = viewer.pixels().astype(int)
    columns = np.nonzero(_lit(whole).any(axis=0))[0]
    middle = (columns.min() + columns.max()) // 2
    assert _lit(clipped)[:, : middle - 3].sum() == 0 < _lit(whole)[:, : middle - 3].sum()
    assert np.abs(clipped[:, middle + 3 :] - whole[:, middle + 3 :]).max() <= 2
    viewer.clear_clipping()
    assert np.abs(viewer.pixels().astype(int) - whole).max() <= 2
    assert viewer.volume.mapper.GetClippingPlanes() is None or viewer.volume.mapper.GetClippingPlanes().GetNumberOfItems() == 0


def test_crop_box_keeps_only_its_inside(viewer, small_phantom):
    image, _ = small_phantom
    whole = viewer.pixels()
    viewer.set_crop((-10, 10, -200, 200, -200, 200))  # a 20 mm wide slab in x
    cropped = viewer.pixels()
    assert 0 < _lit(cropped).sum() < 0.4 * _lit(whole).sum()
    width = np.nonzero(_lit(cropped).any(axis=0))[0]
    assert width.max() - width.min() < 0.4 * np.ptp(np.nonzero(_lit(whole).any(axis=0))[0])
    with pytest.raises(sv.ParameterError, match="bounds must be"):
        viewer.set_crop((1, 0, 0, 1, 0, 1))


def test_layers_toggle_independently(viewer):
    volume_only = viewer.pixels().astype(int)
    viewer.show_layer("volume", False)
    viewer.show_layer("slices", True)
    slices = viewer.pixels().astype(int)
    lit = _lit(slices)
    assert lit.sum() > 500
    assert np.abs(slices[lit][:, 0] - slices[lit][:, 2]).max() <= 2  # grey slices
    viewer.show_layer("slices", False)
    viewer.show_layer("surface", True)
    surface = viewer.pixels().astype(int)
    warm = _lit(surface) & (surface[..., 0] > surface[..., 2] + 30)
    assert warm.sum() > 100  # the orange segmentation surface
    viewer.show_layer("surface", False)
    viewer.show_layer("volume", True)
    assert np.abs(viewer.pixels().astype(int) - volume_only).max() <= 2
    with pytest.raises(sv.ParameterError, match="layer must be one of"):
        viewer.show_layer("labels")


def test_keys_switch_mode_view_and_layers(viewer):
    before = viewer.volume.mode.name
    viewer.plotter.iren.interactor.SetKeySym("m")
    viewer.plotter.iren.interactor.InvokeEvent("KeyPressEvent")
    assert viewer.volume.mode.name != before
    viewer.plotter.iren.interactor.SetKeySym("3")
    viewer.plotter.iren.interactor.InvokeEvent("KeyPressEvent")
    camera = viewer.plotter.renderer.GetActiveCamera()
    towards = np.subtract(camera.GetPosition(), camera.GetFocalPoint())
    assert towards[0] > 0 and abs(towards[1]) < 1e-6 * abs(towards[0])  # from the patient's left (+x in LPS)
    viewer.plotter.iren.interactor.SetKeySym("n")
    viewer.plotter.iren.interactor.InvokeEvent("KeyPressEvent")
    assert viewer.layer_visible("slices")


def test_level_of_detail_while_the_mouse_moves(viewer):
    style = viewer.plotter.iren.interactor.GetInteractorStyle()
    still = viewer.pixels().astype(float)
    style.InvokeEvent("StartInteractionEvent")
    assert viewer.volume.get("step_size") == 2.0 and viewer.volume.get("image_sample_distance") == 4.0
    viewer.set(step_size=0.25)  # a change while moving is kept for the still frame
    moving = viewer.pixels().astype(float)
    style.InvokeEvent("EndInteractionEvent")
    assert viewer.volume.get("step_size") == 0.25 and viewer.volume.get("image_sample_distance") == 1.0
    mse = np.mean((moving - still) ** 2)
    assert 0 < mse and 10 * np.log10(255**2 / mse) > 20  # cheaper, and still the same picture


def test_parameter_sliders_come_from_the_plugin(viewer):
    viewer.set(mode="toon")
    sliders = viewer.add_parameter_sliders()
    assert len(sliders) == len(viewer.volume.mode.parameters) == 1
    sliders[0].GetRepresentation().SetValue(7.0)
    sliders[0].InvokeEvent("EndInteractionEvent")  # pyvista's sliders apply when released
    assert viewer.volume.get("levels") == pytest.approx(7.0)


def test_readout_shows_mode_and_fps(viewer):
    viewer.pixels()
    viewer.toggle_readout()
    viewer.pixels()
    text = viewer._readout.GetText(0)
    assert text.startswith("phong") and "fps" in text and "MB" in text
    viewer.toggle_readout()
    assert viewer._readout is None


def test_saved_session_rerenders_the_same_picture(viewer, small_phantom, tmp_path):
    image, truth = small_phantom
    viewer.set(mode="pbr", roughness=0.3, brightness=1.4)
    viewer.set_clip_plane(origin=(5.0, 0.0, 0.0), normal=(1.0, 0.2, 0.0))
    viewer.plotter.renderer.GetActiveCamera().Azimuth(25)
    viewer.show_layer("outline", True)
    expected = viewer.pixels().astype(int)
    session = tmp_path / "session.json"
    viewer.save_state(session)
    assert json.loads(session.read_text())["mode"] == "pbr"
    other = Viewer(image, mask=truth, off_screen=True, window_size=(160, 120))
    other.plotter.hide_axes()
    try:
        other.apply_state(session)
        assert other.volume.get("roughness") == pytest.approx(0.3)
        assert np.abs(other.pixels().astype(int) - expected).max() <= 2
    finally:
        other.plotter.close()
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(sv.ParameterError, match="cannot read the session"):
        viewer.apply_state(tmp_path / "bad.json")


def test_render_command_reproduces_a_session(tmp_path, capsys):
    first, second, session = tmp_path / "a.png", tmp_path / "b.png", tmp_path / "s.json"
    assert main(["render", "-o", str(first), "--mode", "toon", "--size", "120x90", "--view", "left",
                 "--save-state", str(session)]) == 0
    assert main(["render", "-o", str(second), "--size", "120x90", "--state", str(session)]) == 0
    import pyvista as pv

    a, b = (np.asarray(pv.read(p).active_scalars, dtype=int) for p in (first, second))
    assert a.shape == b.shape and np.abs(a - b).max() <= 2
    assert main(["render", "-o", str(tmp_path / "c.png"), "--size", "big"]) == 2
