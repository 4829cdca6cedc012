"""The viewer, driven off-screen: clipping, cropping, layers, keys, level of detail, sessions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import pyvista as pv

import spinevtk as sv
from spinevtk.cli import main
from spinevtk.viewer import Viewer


@pytest.fixture()
def viewer(small_phantom):
    image, truth = small_phantom
    # phong: these tests are about VTK's own shading (a mask alone would start spine_color)
    v = Viewer(image, mask=truth, mode="phong", off_screen=True, window_size=(160, 120))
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
    assert (
        viewer.volume.mapper.GetClippingPlanes() is None
        or viewer.volume.mapper.GetClippingPlanes().GetNumberOfItems() == 0
    )


def test_crop_box_keeps_only_its_inside(viewer, small_phantom):
    image, _ = small_phantom
    whole = viewer.pixels()
    viewer.set_crop((-10, 10, -200, 200, -200, 200))  # a 20 mm wide slab in x
    cropped = viewer.pixels()
    assert 0 < _lit(cropped).sum() < 0.4 * _lit(whole).sum()
    width = np.nonzero(_lit(cropped).any(axis=0))[0]
    assert width.max() - width.min() < 0.4 * np.ptp(np.nonzero(_lit(whole).any(axis=0))[0])

    # off-centre boxes land where they should: left and right of the middle by the same amount
    def centre_column(pixels):
        return np.nonzero(_lit(pixels).any(axis=0))[0].mean()

    viewer.set_crop((20, 40, -200, 200, -200, 200))
    right = centre_column(viewer.pixels())  # anterior view: the patient's left (+x) on the right
    viewer.set_crop((-40, -20, -200, 200, -200, 200))
    left = centre_column(viewer.pixels())
    middle = centre_column(whole)
    assert right - middle > 10 and middle - left > 10
    assert abs((right - middle) - (middle - left)) <= 2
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
    assert viewer.volume.get("step_size") == 3.0 and viewer.volume.get("image_sample_distance") == 4.0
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


def _camera(viewer) -> dict:
    camera = viewer.plotter.renderer.GetActiveCamera()
    return {
        "position": camera.GetPosition(),
        "focal_point": camera.GetFocalPoint(),
        "view_up": camera.GetViewUp(),
        "view_angle": camera.GetViewAngle(),
        "parallel": camera.GetParallelProjection(),
        "parallel_scale": camera.GetParallelScale(),
    }


def _clipping_planes(viewer) -> list:
    planes = viewer.volume.mapper.GetClippingPlanes()
    count = 0 if planes is None else planes.GetNumberOfItems()
    return [(planes.GetItem(i).GetOrigin(), planes.GetItem(i).GetNormal()) for i in range(count)]


def test_a_session_with_every_field_set_comes_back_field_by_field(small_phantom, tmp_path):
    """Every field away from a fresh viewer's default, saved to a file and loaded into a fresh
    viewer, then compared where it acts (the viewer, its volume, mapper and camera), not only
    through the session dict: a field that is neither saved nor restored would compare equal there."""
    image, truth = small_phantom
    size = (64, 48)
    v = Viewer(image, mask=truth, mode="toon", off_screen=True, window_size=size)
    fresh = Viewer(image, mask=truth, off_screen=True, window_size=size)
    for viewer in (v, fresh):
        viewer.plotter.hide_axes()
    try:
        v.volume.set(tf="ct-soft-tissue", skip="off")
        v.set(levels=5, brightness=1.3, step_size=0.75)
        v.set_crop((-30.0, 25.0, -40.0, 30.0, -10.0, 12.0))
        v.set_clip_plane(origin=(4.0, -3.0, 1.0), normal=(1.0, 0.5, 0.2))
        v.set_lens(
            center=(5.0, 10.0, -2.0), radius=18.0, mode="edge", context_opacity=0.4, context_saturation=0.3
        )
        v.set_light(azimuth=30.0, elevation=-15.0, intensity=0.8)
        v.move_slices((7.5, -4.5, 3.0))
        for name, visible in (("outline", False), ("slices", True), ("surface", True)):
            v.show_layer(name, visible)
        v.set_view("left")
        camera = v.plotter.renderer.GetActiveCamera()
        camera.Azimuth(20)
        camera.Elevation(10)
        camera.SetViewAngle(25.0)
        camera.ParallelProjectionOn()
        camera.SetParallelScale(70.0)
        expected = v.pixels().astype(int)
        assert 0.05 < _lit(expected).mean() < 0.9  # a picture, cut by the box and the plane
        v.save_state(tmp_path / "every.json")
        fresh.apply_state(tmp_path / "every.json")

        assert fresh.crop_bounds == pytest.approx(v.crop_bounds) and fresh.crop_bounds is not None
        assert fresh.clip_plane is not None
        np.testing.assert_allclose(np.ravel(fresh.clip_plane), np.ravel(v.clip_plane))
        assert len(_clipping_planes(v)) == 7  # the plane and the box's six
        np.testing.assert_allclose(np.ravel(_clipping_planes(fresh)), np.ravel(_clipping_planes(v)))
        lens, saved_lens = fresh.volume.lens, v.volume.lens
        assert (
            lens is not None
            and lens.keys() == saved_lens.keys()
            and lens["mode"] == saved_lens["mode"] == "edge"
        )
        for key in set(lens) - {"mode"}:
            assert np.ravel(lens[key]) == pytest.approx(np.ravel(saved_lens[key])), key
        assert fresh.light == v.light == {"azimuth": 30.0, "elevation": -15.0, "intensity": 0.8}
        assert {n: fresh.layer_visible(n) for n in ("volume", "surface", "slices", "outline")} == {
            "volume": True,
            "surface": True,
            "slices": True,
            "outline": False,
        }
        assert fresh.slice_point == pytest.approx(v.slice_point)
        for key, value in _camera(v).items():
            assert _camera(fresh)[key] == pytest.approx(value), key
        assert fresh.volume.mode.name == "toon" and fresh.volume._skip == "off"
        assert fresh.volume.transfer_function.to_dict() == v.volume.transfer_function.to_dict()
        for name in ("levels", "brightness", "step_size", "edge_weight"):
            assert fresh.volume.get(name) == pytest.approx(v.volume.get(name)), name
        assert np.abs(fresh.pixels().astype(int) - expected).max() <= 2
    finally:
        v.plotter.close()
        fresh.plotter.close()


def test_render_command_reproduces_a_session(tmp_path, capsys):
    first, second, session = tmp_path / "a.png", tmp_path / "b.png", tmp_path / "s.json"
    assert (
        main(
            [
                "render",
                "-o",
                str(first),
                "--mode",
                "toon",
                "--size",
                "120x90",
                "--view",
                "left",
                "--save-state",
                str(session),
            ]
        )
        == 0
    )
    assert main(["render", "-o", str(second), "--size", "120x90", "--state", str(session)]) == 0
    import pyvista as pv

    a, b = (np.asarray(pv.read(p).active_scalars, dtype=int) for p in (first, second))
    assert a.shape == b.shape and np.abs(a - b).max() <= 2
    assert main(["render", "-o", str(tmp_path / "c.png"), "--size", "big"]) == 2


def test_magic_lens_changes_pixels_inside_and_not_outside(small_phantom):
    image, truth = small_phantom
    v = Viewer(image, mask=truth, mode="toon", off_screen=True, window_size=(160, 120))
    v.plotter.hide_axes()
    v.show_layer("outline", False)
    try:
        plain = v.pixels().astype(int)
        v.set_lens(
            center=(0.0, 30.0, 0.0), radius=25.0, mode="edge", context_opacity=1.0, context_saturation=1.0
        )
        lensed = v.pixels().astype(int)
        changed = np.abs(lensed - plain).max(axis=-1) > 8
        rows, columns = np.nonzero(changed)
        assert changed.sum() > 50
        # the changed pixels gather around the lens's projection (image centre), not everywhere
        assert np.ptp(columns) < 0.6 * plain.shape[1]
        programs = _programs(v)
        v.pixels()
        v.set_lens(center=(-40.0, 30.0, 0.0))  # moving it: a uniform, no rebuild
        moved = v.pixels().astype(int)
        assert len(set(programs)) == 1
        assert np.abs(moved - lensed).max() > 8
        v.set_lens(context_opacity=1.0, context_saturation=0.0)  # the context in grey
        grey = v.pixels().astype(int)
        outside = ~ndimage_dilate(changed | (np.abs(moved - plain).max(-1) > 8), 6) & (plain.max(-1) > 8)
        assert outside.sum() > 100
        assert np.abs(plain[outside][:, 0] - plain[outside][:, 2]).mean() > 5
        assert np.abs(grey[outside][:, 0] - grey[outside][:, 2]).max() <= 3
        v.set_lens(context_opacity=0.0)  # the context gone: only the lens is drawn
        assert v.pixels().max(-1)[outside].max() <= 3
        state = v.state()
        assert state["lens"]["mode"] == "edge" and state["lens"]["center"] == (-40.0, 30.0, 0.0)
        v.clear_lens()
        assert np.abs(v.pixels().astype(int) - plain).max() <= 2
        with pytest.raises(sv.ParameterError, match="magic lens needs modes"):
            v.set(mode="phong")
            v.set_lens()
    finally:
        v.plotter.close()


def _programs(viewer) -> list:
    """Handles of the shader programs the volume draws with, from now on."""
    import vtk
    from vtkmodules.util.misc import calldata_type

    handles = []

    @calldata_type(vtk.VTK_OBJECT)
    def record(caller, event, program):
        handles.append(program.GetHandle())

    viewer.volume.mapper.AddObserver(vtk.vtkCommand.UpdateShaderEvent, record)
    viewer._keep_recorder = record
    return handles


def ndimage_dilate(mask, iterations):
    from scipy import ndimage

    return ndimage.binary_dilation(mask, iterations=iterations)


def test_light_direction_and_intensity(viewer):
    viewer.set(mode="toon")
    front = viewer.pixels().astype(float)
    viewer.set_light(azimuth=70.0)
    side = viewer.pixels().astype(float)
    assert np.abs(side - front).max() > 20  # other bands lit
    viewer.set_light(azimuth=0.0, intensity=0.5)
    dim = viewer.pixels().astype(float)
    lit = front.max(-1) > 8
    assert dim[lit].mean() < 0.7 * front[lit].mean()
    viewer.set(mode="phong")
    viewer.set_light(intensity=1.0)
    phong = viewer.pixels().astype(float)
    viewer.set_light(intensity=0.3)
    assert viewer.pixels().astype(float)[lit].mean() < phong[lit].mean()
    with pytest.raises(sv.ParameterError, match="light"):
        viewer.set_light(intensity=-1)


def test_transfer_function_editor_edits_apply_live_and_stay_exact(small_phantom):
    from spinevtk.viewer import transfer_function_from_vtk

    image, truth = small_phantom
    v = Viewer(image, mask=truth, off_screen=True, window_size=(160, 160))
    try:
        editor = v.add_transfer_function_editor()
        before = v.pixels().astype(int)
        opacity = v.volume._opacity_function
        node = [0.0] * 4
        opacity.GetNodeValue(1, node)  # the first point of ct-bone at 150 HU, opacity 0
        opacity.SetNodeValue(1, [node[0] - 250.0, 0.5, 0.5, 0.0])  # what dragging it does
        tf = v.volume.transfer_function
        assert tf.units == "HU" and float(tf.opacity_at(node[0] - 250.0)) == pytest.approx(0.5, abs=1e-6)
        assert opacity is v.volume._opacity_function  # the same VTK objects, refilled
        after = v.pixels().astype(int)
        assert np.abs(after - before).max() > 20  # soft tissue now shows
        reference = Viewer(
            image,
            mask=truth,
            off_screen=True,
            window_size=(160, 160),
            skip="off",
            tf=transfer_function_from_vtk(v.volume._color_function, opacity),
        )
        reference.add_transfer_function_editor()
        try:
            assert np.abs(reference.pixels().astype(int) - after).max() <= 2  # skipping still exact
        finally:
            reference.plotter.close()
        assert editor.chart.GetNumberOfPlots() == 4  # histogram, colours, opacity curve, control points
    finally:
        v.plotter.close()


def test_preset_key_cycles_transfer_functions(viewer):
    first = viewer.volume.transfer_function
    viewer.plotter.iren.interactor.SetKeySym("t")
    viewer.plotter.iren.interactor.InvokeEvent("KeyPressEvent")
    assert viewer.volume.transfer_function != first


def test_widgets_drive_the_scene_through_their_callbacks(viewer, small_phantom):
    image, _ = small_phantom
    plane = viewer.add_clip_plane_widget()
    plane.SetNormal(0.0, 0.0, 1.0)
    plane.SetOrigin(0.0, 0.0, 5.0)
    plane.InvokeEvent("EndInteractionEvent")
    origin, normal = viewer.clip_plane
    assert normal == pytest.approx((0.0, 0.0, 1.0)) and origin[2] == pytest.approx(5.0)

    box = viewer.add_crop_widget()
    box.SetPlaceFactor(1.0)
    box.PlaceWidget([-20, 20, -30, 30, -10, 10])
    box.InvokeEvent("EndInteractionEvent")
    assert viewer.crop_bounds == pytest.approx((-20, 20, -30, 30, -10, 10), abs=1e-6)

    lens = viewer.add_lens_widget() if viewer.volume.mode.shade else None
    assert lens is None  # phong is drawn by VTK: no lens
    viewer.set(mode="toon")
    lens = viewer.add_lens_widget()
    lens.SetCenter(10.0, -5.0, 0.0)
    lens.InvokeEvent("EndInteractionEvent")
    assert viewer.volume.lens["center"] == pytest.approx((10.0, -5.0, 0.0))

    slices = viewer.add_slice_widget()
    slices.SetCenter(20.0, 0.0, -3.0)
    slices.InvokeEvent("EndInteractionEvent")
    assert viewer.slice_point == pytest.approx((20.0, 0.0, -3.0))
    x_slice = viewer._slices[0]
    # the x slice now lies at x = 20 mm: at the nearest voxel plane (1.5 mm spacing), flat
    assert np.abs(np.asarray(x_slice.points)[:, 0] - 20.0).max() <= 0.76

    sliders = viewer.add_light_sliders()
    sliders[2].GetRepresentation().SetValue(0.5)
    sliders[2].InvokeEvent("EndInteractionEvent")
    assert viewer.light["intensity"] == pytest.approx(0.5)


def test_colormap_keeps_the_opacity_curve(viewer):
    before = viewer.volume.transfer_function.in_units(viewer.volume.scalar_range)
    viewer.set_colormap("viridis")
    after = viewer.volume.transfer_function
    values = np.linspace(*viewer.volume.scalar_range, 200)
    np.testing.assert_allclose(after.opacity_at(values), before.opacity_at(values), atol=0.02)
    import matplotlib

    expected = matplotlib.colormaps["viridis"](0.0)[:3]
    np.testing.assert_allclose(after.color_at(viewer.volume.scalar_range[0]), expected, atol=0.02)


def test_sessions_keep_lens_slices_brightness_and_still_quality(small_phantom):
    image, truth = small_phantom
    v = Viewer(image, mask=truth, mode="toon", off_screen=True, window_size=(120, 90))
    v.plotter.hide_axes()
    try:
        v.set(brightness=1.6)
        v.set_light(azimuth=20.0, intensity=1.0)
        assert v.volume.get("brightness") == pytest.approx(1.6)  # the light keeps the user's brightness
        v.set_lens(center=(0.0, 20.0, 0.0), radius=20.0, mode="edge")
        v.move_slices((10.0, 0.0, 0.0))
        v.start_interaction()
        state = v.state()  # taken while moving: the still-frame quality is what is saved
        v.end_interaction()
        assert state["parameters"]["step_size"] == 0.5 and state["parameters"]["image_sample_distance"] == 1.0
        expected = v.pixels().astype(int)
    finally:
        v.plotter.close()
    fresh = Viewer(image, mask=truth, off_screen=True, window_size=(120, 90))
    fresh.plotter.hide_axes()
    try:
        fresh.apply_state(state)  # the lens mode's parameters are accepted
        assert fresh.volume.lens["mode"] == "edge" and fresh.slice_point == (10.0, 0.0, 0.0)
        assert fresh.volume.get("brightness") == pytest.approx(1.6)
        assert np.abs(fresh.pixels().astype(int) - expected).max() <= 2
        with pytest.raises(sv.ParameterError, match="cannot read the session"):
            fresh.apply_state(42)
    finally:
        fresh.plotter.close()


def test_bad_arguments_leave_the_viewer_working(viewer):
    viewer.set(mode="toon")
    for call in (
        lambda: viewer.set_clip_plane(origin=(1, 2)),
        lambda: viewer.set_clip_plane(normal="ab"),
        lambda: viewer.set_clip_plane(normal=(0, 0, 0)),
        lambda: viewer.set_lens(center=(1, 2)),
        lambda: viewer.set_lens(radius=float("nan")),
        lambda: viewer.set_lens(radius="x"),
        lambda: viewer.volume.set_light((0, 0, 0)),
        lambda: viewer.volume.set_light((1, 2)),
        lambda: viewer.set_light("a"),
        lambda: viewer.move_slices((1, 2)),
    ):
        with pytest.raises(sv.ParameterError):
            call()
    assert viewer.clip_plane is None and viewer.volume.lens is None
    viewer.set_crop(None)
    viewer.set(mode="pbr")
    assert viewer.pixels().max() > 20
    with pytest.raises(sv.ParameterError, match="size"):
        sv.render_png(viewer.image, None, size=(0, 0))
    with pytest.raises(sv.ParameterError, match="zoom"):
        sv.render_png(viewer.image, None, zoom=-1)


def test_the_outline_follows_a_tilted_image_axes():
    angle = np.radians(20)
    direction = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    image = pv.ImageData(
        dimensions=(5, 6, 7), spacing=(1.0, 2.0, 3.0), origin=(10.0, -4.0, 2.0), direction_matrix=direction
    )
    box = sv.viewer.oriented_outline(image)
    corners = {tuple(np.round(p, 6)) for p in np.asarray(box.points)}
    last = np.array(image.dimensions) - 1
    expected = {
        tuple(np.round(image.origin + direction @ (np.array(corner) * last * image.spacing), 6))
        for corner in np.ndindex(2, 2, 2)
    }
    assert corners == expected and box.n_lines == 12
    # each edge runs along one image axis: its direction is a column of the direction matrix
    for start, end in np.asarray(box.lines).reshape(-1, 3)[:, 1:]:
        edge = box.points[end] - box.points[start]
        cosines = np.abs(direction.T @ (edge / np.linalg.norm(edge)))
        assert np.isclose(cosines.max(), 1.0)


def test_a_mode_switch_keeps_the_light_intensity(small_phantom):
    """The light's intensity scales VTK's lights in phong and the colour in the other modes: a
    mode switch must redo that, or the picture differs from its own restored session."""
    image, truth = small_phantom
    pictures = []
    for switched in (True, False):
        v = Viewer(
            image, mask=truth, off_screen=True, window_size=(96, 72), mode="phong" if switched else "toon"
        )
        v.show_layer("outline", False)
        v.plotter.hide_axes()
        try:
            v.set_light(intensity=0.5)
            if switched:
                v.set(mode="toon")
            pictures.append(v.pixels().astype(int))
        finally:
            v.plotter.close()
    assert _lit(pictures[1]).sum() > 100
    assert np.abs(pictures[0] - pictures[1]).max() <= 2


def test_the_editor_reads_back_edits_only_not_the_volumes_own_refills(small_phantom):
    image, truth = small_phantom
    v = Viewer(image, mask=truth, off_screen=True, window_size=(96, 96), mode="toon")
    try:
        v.add_transfer_function_editor()
        low, high = v.volume.scalar_range
        xs = np.linspace(low, high, 9)

        def opacity():
            return np.array([v.volume._opacity_function.GetValue(x) for x in xs])

        start = opacity()
        v.set(density_threshold=0.8)
        assert opacity()[-3] == 0 < start[-3] and v.volume.get("density_threshold") == 0.8
        v.set(density_threshold=0.0)  # undone: the threshold was not baked into the function
        np.testing.assert_allclose(opacity(), start, atol=1e-6)
        builds = []
        original = v.volume._update_leap_map
        v.volume._update_leap_map = lambda tf: (builds.append(1), original(tf))
        v.set(levels=5)
        assert len(builds) == 1
        # an edit in the chart is read back: the volume's transfer function follows it
        node = [0.0] * 4
        v.volume._opacity_function.GetNodeValue(v.volume._opacity_function.GetSize() - 1, node)
        v.volume._opacity_function.AddPoint(node[0], 0.05)
        assert v.volume.transfer_function.opacity_at(node[0]) == pytest.approx(0.05)
    finally:
        v.plotter.close()


def test_key_3_shows_the_left_view_without_turning_on_stereo(viewer):
    interactor = viewer.plotter.iren.interactor
    interactor.SetKeySym("3")
    interactor.SetKeyCode("3")
    interactor.InvokeEvent("KeyPressEvent")
    interactor.InvokeEvent("CharEvent")
    assert not viewer.plotter.ren_win.GetStereoRender()


def test_a_bad_session_is_refused_whole_and_leaves_the_viewer_as_it_was(viewer, tmp_path):
    viewer.set(mode="toon", levels=5)
    before = viewer.state()
    for damage in (
        {"camera": {}},
        {"clip_plane": [[0, 0, 0], [0, 0, 0]]},
        {"crop": [10, 0, 0, 1, 0, 1]},
        {"light": {"azimuth": 1, "colour": 2}},
        {"mode": "nope"},
        {"parameters": {"levels": "x"}},
    ):
        broken = {**before, "mode": "edge", **damage}
        with pytest.raises(sv.ParameterError, match="the session"):
            viewer.apply_state(broken)
        after = viewer.state()
        assert after["mode"] == "toon" and after["parameters"]["levels"] == 5, damage
        assert after["camera"] == before["camera"] and after["clip_plane"] == before["clip_plane"], damage
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**before, "camera": {}}))
    assert main(["render", "-o", str(tmp_path / "x.png"), "--state", str(path)]) == 2
    assert not (tmp_path / "x.png").exists()


def test_a_restored_session_keeps_following_each_modes_defaults(small_phantom):
    image, truth = small_phantom
    original = Viewer(image, mask=truth, off_screen=True, window_size=(64, 64), mode="edge")
    restored = Viewer(image, mask=truth, off_screen=True, window_size=(64, 64))
    try:
        restored.apply_state(original.state())
        assert restored.volume.get("edge_weight") == original.volume.get("edge_weight") == 0.6
        for v in (original, restored):
            v.set(mode="toon")
        assert restored.volume.get("edge_weight") == original.volume.get("edge_weight") == 0.0
    finally:
        original.plotter.close()
        restored.plotter.close()


def test_still_frame_values_set_while_moving_survive_the_release(viewer):
    viewer.start_interaction()
    viewer.set(brightness=1.5, step_size=0.25)
    assert viewer.volume.get("step_size") == 3.0  # still the interactive quality
    session = {**viewer.state(), "parameters": {**viewer.state()["parameters"], "image_sample_distance": 2.0}}
    viewer.apply_state(session)
    viewer.end_interaction()
    assert viewer.volume.get("step_size") == 0.25 and viewer.volume.get("image_sample_distance") == 2.0
    assert viewer.volume.get("brightness") == 1.5


def test_render_with_a_session_keeps_its_window_size(tmp_path, small_phantom):
    image, truth = small_phantom
    v = Viewer(image, mask=truth, off_screen=True, window_size=(72, 48))
    try:
        v.save_state(tmp_path / "s.json")
    finally:
        v.plotter.close()
    picture = tmp_path / "again.png"
    assert main(["render", "-o", str(picture), "--state", str(tmp_path / "s.json")]) == 0
    import pyvista as pv

    assert pv.read(picture).dimensions[:2] == (72, 48)


def test_probe_names_the_voxel_at_a_patient_position_on_an_oblique_grid():
    angle = np.radians(30)
    direction = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    image = pv.ImageData(
        dimensions=(20, 16, 12),
        spacing=(0.8, 1.1, 2.5),
        origin=(-5.0, 12.0, 40.0),
        direction_matrix=direction,
    )
    i, j, k = np.meshgrid(np.arange(20), np.arange(16), np.arange(12), indexing="ij")
    values = np.zeros((12, 16, 20), np.int16)
    values[k.T, j.T, i.T] = (7 * i + 3 * j + 11 * k - 200).T
    image.point_data["HU"] = values.reshape(-1)
    v = Viewer(image, off_screen=True, window_size=(64, 64))
    try:
        for index in [(0, 0, 0), (19, 15, 11), (7, 3, 9)]:
            centre = image.origin + direction @ (np.array(index) * image.spacing)
            nudge = direction @ (np.array([0.3, -0.4, 0.45]) * image.spacing)  # less than half a voxel
            voxel = v.probe(centre + nudge)
            assert voxel["index"] == index
            assert voxel["value"] == 7 * index[0] + 3 * index[1] + 11 * index[2] - 200
            np.testing.assert_allclose(voxel["position_mm"], centre, atol=1e-9)
        assert v.probe(image.origin - direction @ np.array([2.0, 0, 0])) is None
    finally:
        v.plotter.close()


def test_the_readout_names_the_first_visible_voxel_under_the_mouse():
    """A bone slab (1000 HU) in air: the pixel in the middle of the anterior view hits its front
    face, and the readout names a voxel of that face with its HU."""
    image = pv.ImageData(dimensions=(30, 30, 30), spacing=(1.0, 1.0, 1.0), origin=(-14.5, -14.5, -14.5))
    values = np.full((30, 30, 30), -1000, np.int16)
    values[:, 10:20, :] = 1000  # y from -4.5 to 4.5 mm
    image.point_data["HU"] = values.reshape(-1)
    v = Viewer(image, off_screen=True, window_size=(80, 80), tf="ct-bone")
    try:
        v.pixels()
        voxel = v.readout_at(40, 40)
        assert voxel is not None and voxel["value"] == 1000
        assert voxel["index"][1] == 10  # the first bone voxel row seen from the front (-y)
        assert abs(voxel["position_mm"][0]) <= 1.5 and abs(voxel["position_mm"][2]) <= 1.5
        assert v.readout_at(2, 2) is None  # past the volume
        v.toggle_readout()
        v._hovered = voxel
        assert "voxel (" in v._readout_text() and "1000 HU" in v._readout_text()
    finally:
        v.plotter.close()


@pytest.mark.parametrize("mode", ["phong", "toon"])
def test_the_light_direction_turns_the_light_in_vtks_phong_too(mode):
    """Light from the viewer's right brightens the right side of a sphere, whoever shades it."""
    image = pv.ImageData(dimensions=(40, 40, 40), origin=(-19.5, -19.5, -19.5))
    r = np.linalg.norm(image.points, axis=1)
    from scipy import ndimage

    image.point_data["HU"] = (
        ndimage.gaussian_filter(np.where(r < 14, 1000.0, -1000.0).reshape(40, 40, 40), 1.0)
        .reshape(-1)
        .astype(np.int16)
    )
    v = Viewer(image, off_screen=True, window_size=(96, 96), mode=mode, tf="ct-bone")
    v.show_layer("outline", False)
    v.plotter.hide_axes()
    try:

        def sides():  # mean brightness of the sphere's left and right halves on screen
            lum = v.pixels().astype(float) @ np.array([0.299, 0.587, 0.114])
            disc = lum > 5
            columns = np.nonzero(disc.any(axis=0))[0]
            middle = (columns.min() + columns.max()) // 2
            return lum[:, :middle][disc[:, :middle]].mean(), lum[:, middle:][disc[:, middle:]].mean()

        left, right = sides()
        v.set_light(azimuth=70.0)
        lit_left, lit_right = sides()
        assert lit_right - lit_left > (right - left) + 20
        v.set_light(azimuth=-70.0)
        lit_left, lit_right = sides()
        assert lit_left - lit_right > (left - right) + 20
        v.set_light(azimuth=0.0)
        assert np.allclose(sides(), (left, right), atol=0.5)  # back to the lights it had
    finally:
        v.plotter.close()
