"""The renderer, off-screen on llvmpipe: against a numpy ray marcher, exact skipping, every mode."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import pyvista as pv
import vtk
from scipy import ndimage

import spinevtk as sv
from spinevtk.render import set_view

SHADED_MODES = ["phong", "toon", "cel", "edge", "pbr", "max_lighting", "red_blue"]
ALL_MODES = SHADED_MODES + ["unshaded", "mip", "aip"]  # and spine_color, which needs a mask
BONE = sv.TransferFunction(
    [(100, (0.9, 0.8, 0.6), 0.0), (400, (1.0, 0.95, 0.85), 0.5), (1200, (1, 1, 1), 0.9)], units="HU"
)


def _blob(n=40, centre=(4.0, 0.0, 6.0), radius=11.0, dtype=np.float32, spacing=(1.0, 1.0, 1.0)):
    image = pv.ImageData(
        dimensions=(n, n, n), spacing=spacing, origin=tuple(-(n - 1) / 2 * s for s in spacing)
    )
    r = np.linalg.norm(image.points - np.asarray(centre), axis=1)
    image.point_data["HU"] = (1000 * np.exp(-((r / radius) ** 2))).astype(dtype)
    return image


def _sphere(n=40, radius=12.0, inside=1000.0, dtype=np.int16, spacing=(1.0, 1.0, 1.0), direction=None):
    dims = n if isinstance(n, tuple) else (n, n, n)
    image = pv.ImageData(
        dimensions=dims, spacing=spacing, origin=tuple(-(k - 1) / 2 * s for k, s in zip(dims, spacing))
    )
    if direction is not None:
        image.direction_matrix = direction
    r = np.linalg.norm((image.points - np.asarray(image.center)), axis=1)
    values = np.where(r < radius, inside, -1000.0)
    nx, ny, nz = image.dimensions
    smooth = ndimage.gaussian_filter(values.reshape(nz, ny, nx), 1.0)
    image.point_data["HU"] = smooth.reshape(-1).astype(dtype)
    return image


class Scene:
    """One off-screen plotter with a SpineVolume, looked at from the front."""

    def __init__(self, image, size=(96, 96), parallel_scale=None, **kwargs):
        self.plotter = pv.Plotter(off_screen=True, window_size=size)
        self.plotter.set_background("black")
        self.volume = sv.SpineVolume(image, **kwargs)
        self.plotter.renderer.AddVolume(self.volume.actor)
        bounds = np.array(image.bounds).reshape(3, 2)
        if parallel_scale is None:
            set_view(self.plotter.renderer, self.volume.actor.GetBounds(), "anterior")
        else:
            centre = bounds.mean(axis=1)
            camera = self.plotter.renderer.GetActiveCamera()
            camera.ParallelProjectionOn()
            camera.SetFocalPoint(*centre)
            camera.SetPosition(centre[0], centre[1] - 500.0, centre[2])
            camera.SetViewUp(0, 0, 1)
            camera.SetParallelScale(parallel_scale)
            self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.camera_set = True
        self.programs = []

        @vtk.calldata_type(vtk.VTK_OBJECT)
        def record(caller, event, program):
            self.programs.append(program.GetHandle())

        self.volume.mapper.AddObserver(vtk.vtkCommand.UpdateShaderEvent, record)

    def pixels(self) -> np.ndarray:
        self.plotter.render()
        image = self.plotter.screenshot(None, return_img=True).astype(np.float64)
        self.volume.check()
        return image

    def close(self):
        self.plotter.close()


def render(image, **kwargs) -> np.ndarray:
    scene = Scene(image, **kwargs)
    try:
        return scene.pixels()
    finally:
        scene.close()


def reference_unshaded(image, tf, size, parallel_scale, step_size):
    """Emission-absorption along +y (anterior view, parallel rays) with the same step and TF.

    Returns the picture and the pixels to compare: those whose centre lies more than one pixel
    inside the volume's face (which pixels of the face's edge get covered is the rasteriser's
    convention, not the ray marcher's)."""
    nx, ny, nz = image.dimensions
    volume = np.asarray(image.active_scalars, dtype=np.float64).reshape(nz, ny, nx)
    spacing, origin = np.asarray(image.spacing), np.asarray(image.origin)
    width, height = size
    bounds = np.array(image.bounds).reshape(3, 2)
    pixel = 2 * parallel_scale / height
    xs = bounds[0].mean() + (np.arange(width) + 0.5 - width / 2) * pixel
    zs = bounds[2].mean() + (height / 2 - (np.arange(height) + 0.5)) * pixel
    z, x = np.meshgrid(zs, xs, indexing="ij")
    inside = (x >= bounds[0, 0]) & (x <= bounds[0, 1]) & (z >= bounds[2, 0]) & (z <= bounds[2, 1])
    compare = (
        (x > bounds[0, 0] + pixel)
        & (x < bounds[0, 1] - pixel)
        & (z > bounds[2, 0] + pixel)
        & (z < bounds[2, 1] - pixel)
    ) | ~inside
    step = step_size * spacing.min()
    colour, alpha = np.zeros((height, width, 3)), np.zeros((height, width))
    for y in np.arange(bounds[1, 0] + step, bounds[1, 1] + 1e-9, step):  # VTK starts one step in
        coords = np.stack(
            [
                (z - origin[2]) / spacing[2],
                np.full_like(x, (y - origin[1]) / spacing[1]),
                (x - origin[0]) / spacing[0],
            ]
        )
        values = ndimage.map_coordinates(volume, coords, order=1, mode="nearest")
        a = np.where(inside, 1 - (1 - tf.opacity_at(values)) ** step_size, 0.0)  # opacity correction
        colour += ((1 - alpha) * a)[..., None] * tf.color_at(values)
        alpha += (1 - alpha) * a
    return np.clip(colour * 255, 0, 255), compare & ~_ring(inside)


def _ring(inside):
    return inside & ~ndimage.binary_erosion(inside) | (ndimage.binary_dilation(inside) & ~inside)


def psnr(a, b) -> float:
    return float(10 * np.log10(255.0**2 / max(np.mean((a - b) ** 2), 1e-12)))


def test_registry_lists_every_mode_and_refuses_unknown_ones():
    assert set(ALL_MODES) <= set(sv.modes())
    with pytest.raises(sv.ParameterError, match="unknown mode 'glow'.*phong"):
        sv.get_mode("glow")
    mode = sv.get_mode("toon")
    assert [p.name for p in mode.parameters] == ["levels"]


@pytest.mark.parametrize("step_size", [0.5, 1.0])
@pytest.mark.parametrize("volume", ["blob", "sphere", "noise"])
def test_unshaded_composite_matches_numpy_reference(volume, step_size):
    if volume == "blob":
        image = _blob()
    elif volume == "sphere":
        image = _sphere(dtype=np.float32)
    else:
        rng = np.random.default_rng(1)
        image = _blob()
        noise = ndimage.gaussian_filter(rng.normal(0, 400, (40, 40, 40)), 3.0) * 6
        image.point_data["HU"] = np.clip(noise.reshape(-1) + 200, -1000, 2000).astype(np.float32)
    tf = sv.TransferFunction(
        [(0, (0, 0, 1), 0.0), (300, (1, 0.5, 0), 0.05), (1000, (1, 1, 1), 0.3)], units="HU"
    )
    got = render(image, tf=tf, mode="unshaded", skip="off", step_size=step_size, parallel_scale=25.0)
    expected, compared = reference_unshaded(image, tf, (96, 96), 25.0, step_size)
    assert expected.max() > 100 and compared.mean() > 0.9  # a picture, nearly all of it compared
    assert psnr(got[compared], expected[compared]) >= 35.0


@pytest.mark.parametrize("mode", ALL_MODES + ["spine_color"])
def test_skipping_is_exact_for_every_mode(small_phantom, mode):
    image, truth = small_phantom
    for tf in ("ct-bone", BONE):
        off = render(image, tf=tf, mode=mode, skip="off", mask=truth)
        auto = render(image, tf=tf, mode=mode, skip="auto", mask=truth)
        assert off.max() > 30
        assert np.abs(off - auto).max() <= 2


def _cube(n=32):
    return pv.ImageData(dimensions=(n, n, n), origin=(-(n - 1) / 2,) * 3)


def _skip_off_and_auto(image, view="anterior", **kwargs):
    pictures = []
    for skip in ("off", "auto"):
        scene = Scene(image, size=(64, 64), skip=skip, **kwargs)
        set_view(scene.plotter.renderer, scene.volume.actor.GetBounds(), view)
        try:
            pictures.append(scene.pixels())
        finally:
            scene.close()
    return pictures


@pytest.mark.parametrize("hu", [-209.5, -209.2])
def test_skipping_is_exact_just_below_a_steep_opacity_edge(hu):
    """The "spine" preset turns visible at -209.1 HU within a few HU; the GPU's sampled,
    interpolated opacity table already shows a little a fraction of an HU below that."""
    image = _cube()
    values = np.full((32, 32, 32), hu, np.float32)
    values[0, 0, 0], values[-1, -1, -1] = -1024, 3071  # the CT range the table spans
    image.point_data["HU"] = values.reshape(-1)
    assert sv.TransferFunction.preset("spine").visible_ranges((-1024, 3071))[0][0] > hu
    off, auto = _skip_off_and_auto(image, tf="spine", mode="unshaded")
    assert off.max() > 20  # the GPU does show it
    assert np.abs(off - auto).max() <= 2


def test_skipping_is_exact_for_an_average_over_two_visible_bands():
    """VTK averages every sample between the lowest and highest visible value, the gap too."""
    image = _cube(40)
    r = np.linalg.norm(image.points, axis=1)
    values = np.where(r < 8, 150.0, np.where(r < 14, 1000.0, 0.0))  # the core lies in the gap
    values = np.where((r >= 14) & (image.points[:, 0] > 0), -500.0, values)
    image.point_data["HU"] = (
        ndimage.gaussian_filter(values.reshape(40, 40, 40), 0.7).reshape(-1).astype(np.float32)
    )
    white = (1, 1, 1)
    two_bands = sv.TransferFunction(
        [
            (-600, white, 0.0),
            (-400, white, 1.0),
            (-100, white, 1.0),
            (50, white, 0.0),
            (600, white, 0.0),
            (900, white, 1.0),
            (3000, white, 1.0),
        ],
        units="HU",
    )
    off, auto = _skip_off_and_auto(image, tf=two_bands, mode="aip")
    assert off.max() > 50
    assert np.abs(off - auto).max() <= 2


def test_skipping_is_exact_next_to_nan_voxels():
    image = _cube()
    values = np.full((32, 32, 32), -1000.0, np.float32)
    values[:, :, :2] = 800.0  # a bone slab two voxels thick, then a plane of NaN beside it
    values[:, :, 2] = np.nan
    image.point_data["HU"] = values.reshape(-1)
    off, auto = _skip_off_and_auto(image, view="right", tf="ct-bone", mode="unshaded")
    assert off[24:40, 24:40].mean() > 100
    assert np.abs(off - auto).max() <= 2


def test_skipping_is_exact_at_sharp_steps_on_brick_boundaries_under_a_band_pass():
    """An octant of bone in air, its three faces on brick boundaries (voxel 15 to 16, brick 2): no
    voxel lies in the band, only the cells across each face, so a face vanishes if the bricks
    beside it forget the next voxel layer on that axis. Seen face-on along each axis."""
    image = _cube()
    values = np.full((32, 32, 32), -1000, np.int16)
    values[:16, :16, :16] = 1000
    image.point_data["HU"] = values.reshape(-1)
    white = (1.0, 1.0, 1.0)
    band = sv.TransferFunction(
        [
            (-1000, white, 0.0),
            (-700, white, 0.0),
            (-300, white, 1.0),
            (300, white, 1.0),
            (700, white, 0.0),
            (1000, white, 0.0),
        ],
        units="HU",
    )
    scenes = [Scene(image, size=(48, 48), tf=band, mode="unshaded", skip=skip) for skip in ("off", "auto")]
    try:
        for view in ("left", "anterior", "superior"):  # along x, y and z
            off, auto = [], []
            for scene, pictures in zip(scenes, (off, auto)):
                set_view(scene.plotter.renderer, scene.volume.actor.GetBounds(), view)
                pictures.append(scene.pixels())
            assert (off[0].max(-1) > 100).mean() > 0.05, view  # the face: about a quarter of the box
            assert np.abs(off[0] - auto[0]).max() <= 2, view
    finally:
        for scene in scenes:
            scene.close()


def test_skipping_follows_transfer_function_changes(small_phantom):
    image, _ = small_phantom
    scene = Scene(image, tf="ct-bone", mode="phong", skip="auto")
    reference = Scene(image, tf="ct-bone", mode="phong", skip="off")
    try:
        scene.pixels()
        band = sv.TransferFunction(
            [(-200, (1, 0, 0), 0), (-100, (1, 0, 0), 0.4), (0, (1, 0, 0), 0)], units="HU"
        )
        scene.volume.set(tf=band)  # soft tissue only: bricks that were empty are now shown
        reference.volume.set(tf=band)
        got, expected = scene.pixels(), reference.pixels()
        assert expected[..., 0].max() > 50
        assert np.abs(got - expected).max() <= 2
    finally:
        scene.close()
        reference.close()


def test_mask_skipping_renders_only_the_segmentation(small_phantom):
    image, truth = small_phantom
    focus = render(image, tf="ct-bone", mode="phong", skip="mask", mask=truth)
    everything = render(image, tf="ct-bone", mode="phong", skip="off")
    outside = render(image, tf="ct-bone", mode="phong", skip="mask", mask=np.zeros(truth.n_points, np.uint8))
    assert outside.max() == 0
    assert 0 < (focus.max(-1) > 0).sum() < (everything.max(-1) > 0).sum()
    with pytest.raises(sv.ParameterError, match="skip='mask' needs mask="):
        sv.SpineVolume(image, skip="mask")


def test_parameters_change_uniforms_without_rebuilding_and_modes_rebuild_once():
    """UpdateShaderEvent hands over the shader program in use (on renders after its build)."""
    image = _sphere()
    scene = Scene(image, tf=BONE, mode="toon", levels=2)
    try:
        two = [scene.pixels() for _ in range(2)][-1]
        first = set(scene.programs)
        scene.volume.set(levels=8)
        eight = [scene.pixels() for _ in range(2)][-1]
        scene.volume.set(brightness=2.0, color_shift=0.25, step_size=1.0)
        [scene.pixels() for _ in range(2)]
        assert len(first) == 1 and set(scene.programs) == first  # only uniforms changed
        assert np.abs(two - eight).max() > 20
        scene.volume.set(mode="pbr")
        [scene.pixels() for _ in range(2)]
        assert len(set(scene.programs)) == 2  # one rebuild for the mode switch
    finally:
        scene.close()


def test_parameter_errors_are_named():
    image = _sphere()
    with pytest.raises(sv.ParameterError, match=r"levels must lie in \[2, 12\]"):
        sv.SpineVolume(image, mode="toon", levels=50)
    with pytest.raises(sv.ParameterError, match="has no parameter 'roughness'"):
        sv.SpineVolume(image, mode="toon", roughness=0.5)
    with pytest.raises(sv.ParameterError, match="skip must be one of"):
        sv.SpineVolume(image, skip="sometimes")


def _luminance(pixels):
    return pixels @ np.array([0.299, 0.587, 0.114])


# an opaque surface at about 200 HU: one or two samples make each pixel, so shading shows crisply
SURFACE = sv.TransferFunction([(100, (0.6, 0.55, 0.45), 0.0), (300, (0.6, 0.55, 0.45), 1.0)], units="HU")


def _close_up(mode, image=None, tf=SURFACE, **kwargs):
    image = _sphere() if image is None else image
    return _luminance(render(image, tf=tf, mode=mode, size=(128, 128), parallel_scale=14.0, **kwargs))


def _disc(lum):
    disc = lum > 5
    return disc, ndimage.binary_erosion(disc, iterations=3)


def _share_of_three_commonest_levels(lum, where) -> float:
    counts = np.bincount(np.round(lum[where]).astype(int))
    return np.sort(counts)[-3:].sum() / where.sum()


def test_toon_quantises_light_into_bands():
    phong, toon = _close_up("phong"), _close_up("toon", levels=3)
    disc, core = _disc(phong)
    assert _share_of_three_commonest_levels(toon, core) > 0.8  # three flat bands
    assert _share_of_three_commonest_levels(phong, core) < 0.3  # smooth shading


def test_cel_draws_dark_outlines_where_the_surface_turns_away():
    toon, cel = (
        _close_up("toon", levels=3),
        _close_up("cel", levels=3, outline_width=0.4, gradient_threshold=50.0),
    )
    disc, core = _disc(toon)
    rim = disc & ~ndimage.binary_erosion(disc, iterations=5)
    centre = ndimage.binary_erosion(disc, iterations=25)
    assert cel[rim].mean() < 0.5 * toon[rim].mean()
    assert abs(cel[centre].mean() - toon[centre].mean()) < 3


def test_edge_enhancement_brightens_boundaries_only_above_the_threshold():
    plain = _close_up("edge", edge_weight=0.0, edge_enhancement=0.0)
    edged = _close_up("edge", edge_weight=1.0, gradient_threshold=50.0)
    muted = _close_up("edge", edge_weight=1.0, gradient_threshold=5000.0)
    disc, core = _disc(plain)
    assert edged[core].mean() > plain[core].mean() + 30
    assert abs(muted[core].mean() - plain[core].mean()) < 2


def test_pbr_roughness_sharpens_the_highlight_and_metal_tints_it():
    shiny, rough = _close_up("pbr", roughness=0.15), _close_up("pbr", roughness=1.0)
    disc, core = _disc(rough)
    assert shiny[core].max() > rough[core].max() + 30
    assert (shiny[core] > 0.9 * shiny[core].max()).mean() < 0.5  # a highlight, not a flat disc
    # a metal reflects with its own colour (F0 = albedo) and has no diffuse light: a brighter
    # highlight, a darker body
    metal, plastic = (
        _close_up("pbr", roughness=0.5, metalness=1.0),
        _close_up("pbr", roughness=0.5, metalness=0.0),
    )
    assert metal[core].max() > plastic[core].max() + 10
    assert np.median(metal[core]) < np.median(plastic[core]) - 10


def test_max_lighting_is_brighter_than_phong_everywhere_on_the_surface():
    phong, bright = _close_up("phong"), _close_up("max_lighting")
    disc, core = _disc(phong)
    assert np.percentile(bright[core] - phong[core], 5) > 10


def test_spine_color_paints_the_segmentation_and_fades_the_rest(small_phantom):
    image, truth = small_phantom
    painted = render(image, tf="ct-bone", mode="spine_color", mask=truth, size=(128, 128))
    plain = render(
        image,
        tf="ct-bone",
        mode="spine_color",
        mask=truth,
        highlight=0.0,
        context_opacity=1.0,
        size=(128, 128),
    )
    warm = (painted[..., 0] - painted[..., 2] > 60) & (painted[..., 0] > 120)
    assert warm.sum() > 100  # the vertebrae in orange
    assert ((plain[..., 0] - plain[..., 2] > 60) & (plain[..., 0] > 120)).sum() < warm.sum() / 4
    context = (plain.max(-1) > 20) & ~ndimage.binary_dilation(warm, iterations=2)
    assert painted[context].mean() < 0.7 * plain[context].mean()  # context faded
    with pytest.raises(sv.ParameterError, match="spine_color.*pass mask="):
        sv.SpineVolume(image, mode="spine_color")


def test_red_blue_separates_low_and_high_densities():
    """A sphere that never exceeds 250 HU is all blue side of 400; one seen where it passes 800 HU, red."""
    dense = sv.TransferFunction([(700, (0.6, 0.55, 0.45), 0.0), (900, (0.6, 0.55, 0.45), 1.0)], units="HU")
    low = render(
        _sphere(inside=250.0), tf=SURFACE, mode="red_blue", center=400.0, width=100.0, parallel_scale=14.0
    )
    high = render(
        _sphere(inside=1000.0), tf=dense, mode="red_blue", center=400.0, width=100.0, parallel_scale=14.0
    )
    lit_low, lit_high = low.max(-1) > 20, high.max(-1) > 20
    assert low[lit_low][:, 2].mean() > 2 * low[lit_low][:, 0].mean()  # blue
    assert high[lit_high][:, 0].mean() > 2 * high[lit_high][:, 2].mean()  # red


def _ray_values(image, size, parallel_scale, step_size=0.5):
    """Sampled values along the reference rays: (steps, rows, columns), and the covered pixels."""
    nx, ny, nz = image.dimensions
    volume = np.asarray(image.active_scalars, dtype=np.float64).reshape(nz, ny, nx)
    bounds = np.array(image.bounds).reshape(3, 2)
    width, height = size
    pixel = 2 * parallel_scale / height
    xs = bounds[0].mean() + (np.arange(width) + 0.5 - width / 2) * pixel
    zs = bounds[2].mean() + (height / 2 - (np.arange(height) + 0.5)) * pixel
    z, x = np.meshgrid(zs, xs, indexing="ij")
    origin, spacing = np.asarray(image.origin), np.asarray(image.spacing)
    ys = np.arange(bounds[1, 0] + step_size, bounds[1, 1] + 1e-9, step_size * spacing.min())
    values = [
        ndimage.map_coordinates(
            volume,
            np.stack(
                [
                    (z - origin[2]) / spacing[2],
                    np.full_like(x, (y - origin[1]) / spacing[1]),
                    (x - origin[0]) / spacing[0],
                ]
            ),
            order=1,
            mode="nearest",
        )
        for y in ys
    ]
    inside = (
        (x > bounds[0, 0] + pixel)
        & (x < bounds[0, 1] - pixel)
        & (z > bounds[2, 0] + pixel)
        & (z < bounds[2, 1] - pixel)
    )
    return np.stack(values), inside


def test_projections_follow_their_definitions():
    image = _blob()
    ramp = sv.TransferFunction(
        [(0, (0, 0, 0), 1.0), (1000, (1, 1, 1), 1.0)], units="HU"
    )  # opaque: no blending
    mip = _luminance(render(image, tf=ramp, mode="mip", skip="off", parallel_scale=25.0))
    values, inside = _ray_values(image, (96, 96), 25.0)
    expected = np.clip(values.max(axis=0), 0, 1000) / 1000 * 255
    assert psnr(mip[inside], expected[inside]) >= 35.0
    aip = _luminance(render(image, tf=ramp, mode="aip", skip="off", parallel_scale=25.0))
    assert np.all(aip[inside] <= mip[inside] + 2) and aip[inside].mean() < 0.8 * mip[inside].mean()
    # VTK's average is a grey level: the mean sample, normalised by the image's value range
    low, high = image.get_data_range()
    assert psnr(aip[inside], ((values.mean(axis=0) - low) / (high - low) * 255)[inside]) >= 35.0
    bright = _luminance(render(image, tf=ramp, mode="aip", skip="off", parallel_scale=25.0, brightness=2.0))
    assert bright[inside].mean() > 1.5 * aip[inside].mean()  # the grayscale enhancement of Fig. 6


@pytest.mark.parametrize("mode", ["mip", "aip"])
def test_colour_styles_on_projections_leave_empty_pixels_empty(mode):
    """Contrast below 1 lifts dark grey toward mid grey, but must not paint where nothing is
    visible; translucency lets the background through."""
    image = _blob()
    bone = sv.TransferFunction([(300, (1, 1, 1), 0.0), (600, (1, 1, 1), 1.0)], units="HU")
    plain = _luminance(render(image, tf=bone, mode=mode, parallel_scale=25.0))
    low_contrast = _luminance(render(image, tf=bone, mode=mode, parallel_scale=25.0, contrast=0.5))
    faded = _luminance(render(image, tf=bone, mode=mode, parallel_scale=25.0, translucency=0.9))
    values, inside = _ray_values(image, (96, 96), 25.0)
    empty = inside & (values.max(axis=0) < 280)  # rays through the volume that meet no visible value
    assert empty.mean() > 0.2 and plain.max() > 100
    assert low_contrast[empty].max() == 0
    shown = plain > 50
    assert faded[shown].mean() < 0.3 * plain[shown].mean()


@pytest.mark.parametrize("mode", SHADED_MODES)
@pytest.mark.parametrize("case", ["constant", "anisotropic", "tilted", "uint8", "float32", "one-slice"])
def test_no_nan_or_black_speckles(mode, case):
    """Flat regions (zero gradient) and odd geometry still give a clean, speckle-free picture."""
    tf = BONE
    if case == "constant":
        image = _sphere()
        image.point_data["HU"][:] = 700
    elif case == "anisotropic":
        image = _sphere(n=(80, 80, 14), spacing=(0.5, 0.5, 3.0), radius=15.0)
    elif case == "tilted":
        angle = np.radians(20)
        image = _sphere(direction=np.array([[1, 0, 0], [0, np.cos(angle), 0], [0, np.sin(angle), 1.0]]))
    elif case == "uint8":
        image = _sphere(dtype=np.float32)
        image.point_data["HU"] = sv.normalize(image.point_data["HU"])
        tf = sv.TransferFunction([(0.3, (1, 1, 1), 0.0), (0.6, (1, 1, 1), 0.8)])
    elif case == "float32":
        image = _sphere(dtype=np.float32)
    else:
        image = pv.ImageData(dimensions=(40, 40, 1), spacing=(1, 1, 1))
        image.point_data["HU"] = np.full(1600, 800, dtype=np.int16)
    if case == "one-slice":  # seen from the head: the slice face on
        lum = _luminance(sv.render_png(image, None, tf=tf, mode=mode, view="superior", size=(96, 96)))
    else:
        extent = np.ptp(np.array(image.bounds).reshape(3, 2), axis=1)
        lum = _luminance(
            render(
                image,
                tf=tf,
                mode=mode,
                skip="auto",
                size=(96, 96),
                parallel_scale=0.6 * max(extent[0], extent[2], 1),
            )
        )
    covered = lum > 0  # a NaN colour reaches the screen as black: the speckle test below finds it
    assert covered.mean() > 0.05
    core = ndimage.binary_erosion(covered, iterations=3)
    neighbourhood = ndimage.median_filter(lum, size=5)
    speckles = core & (lum < 0.3 * neighbourhood)
    assert speckles.sum() <= 2, f"{speckles.sum()} dark speckles"


@pytest.mark.parametrize("lights", ["light kit", "headlight"])
def test_modes_compile_under_both_lighting_setups(lights):
    image = _sphere()
    for mode in ALL_MODES:
        plotter = pv.Plotter(
            off_screen=True, window_size=(64, 64), lighting="light kit" if lights == "light kit" else "none"
        )
        if lights == "headlight":
            plotter.add_light(pv.Light(light_type="headlight"))
        volume = sv.add_volume(plotter, image, tf=BONE, mode=mode)
        pixels = plotter.screenshot(None, return_img=True)
        plotter.close()
        volume.check()
        assert pixels.max() > 20, mode


def test_render_png_writes_the_picture_atomically(tmp_path, small_phantom):
    image, _ = small_phantom
    target = tmp_path / "out.png"
    pixels = sv.render_png(image, target, mode="toon", size=(80, 60), view="left", tf="ct-bone")
    assert pixels.shape == (60, 80, 3) and target.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]
    read = pv.read(target)
    assert read.dimensions[:2] == (80, 60)
    with pytest.raises(sv.ParameterError, match="view must be one of"):
        sv.render_png(image, tmp_path / "x.png", view="sideways")
    assert not (tmp_path / "x.png").exists()


def test_named_views_follow_the_patient_axes(small_phantom):
    """The CT table lies posterior (+y in LPS): from the patient's left it is on the screen's right,
    from the right on the left, and seen from the head (anterior up) at the bottom."""
    image, _ = small_phantom
    table = sv.TransferFunction(
        [(250, (1, 1, 1), 0), (320, (1, 1, 1), 1.0), (620, (1, 1, 1), 1.0), (650, (1, 1, 1), 0.0)], units="HU"
    )

    def centroid(view):
        lum = _luminance(sv.render_png(image, None, mode="unshaded", tf=table, view=view, size=(120, 120)))
        rows, columns = np.indices(lum.shape)
        return (rows * lum).sum() / lum.sum() / 120, (columns * lum).sum() / lum.sum() / 120

    assert centroid("left")[1] > 0.55 and centroid("right")[1] < 0.45
    assert centroid("superior")[0] > 0.55 and centroid("inferior")[0] > 0.55


def test_wrong_kinds_of_mode_and_transfer_function_are_named():
    image = _sphere()
    with pytest.raises(sv.ParameterError, match="mode must be"):
        sv.SpineVolume(image, mode=3)
    with pytest.raises(sv.ParameterError, match="tf must be"):
        sv.SpineVolume(image, tf=[(0, (1, 1, 1), 1)])
    with pytest.raises(sv.ParameterError, match="must be one of.*'spine'.*got 'no-such-preset'"):
        sv.SpineVolume(image, tf="no-such-preset")


def test_an_image_longer_than_the_texture_limit_is_averaged_with_its_geometry():
    """With max_texture_size=16, a 40-voxel x axis is averaged in blocks of 3; on a linear HU
    field along an oblique grid, each averaged voxel holds the value at its own patient position."""
    angle = np.radians(25)
    direction = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    image = pv.ImageData(
        dimensions=(40, 12, 9), spacing=(0.7, 1.1, 2.5), origin=(-10.0, 5.0, 30.0), direction_matrix=direction
    )

    def field(points):
        return 3.0 * points[:, 0] - 2.0 * points[:, 1] + 5.0 * points[:, 2]

    image.point_data["HU"] = field(image.points).astype(np.float32)
    mask = np.zeros((9, 12, 40), bool)
    mask[4, 6, 39] = True  # the last, partial block
    with pytest.warns(sv.SpinevtkWarning, match="40 along x exceed the GPU's 16-voxel 3D texture"):
        volume = sv.SpineVolume(image, tf=BONE, mask=mask, max_texture_size=16, skip="mask")
    reduced = volume.image
    assert reduced.dimensions == (14, 12, 9)
    np.testing.assert_allclose(reduced.spacing, (2.1, 1.1, 2.5))
    np.testing.assert_allclose(reduced.direction_matrix, direction)
    values = np.asarray(reduced.point_data["HU"]).reshape(9, 12, 14)
    expected = field(reduced.points).reshape(9, 12, 14)
    # the last block (x voxel 39 only) is completed with copies of it, as texture clamping would
    np.testing.assert_allclose(values[..., :-1], expected[..., :-1], atol=1e-3)
    assert volume._mask.shape == (9, 12, 14) and volume._mask.sum() == 1 and volume._mask[4, 6, 13]
    assert image.dimensions == (40, 12, 9)  # the caller's image is not touched


def test_an_image_past_the_gpu_texture_limit_still_renders():
    """VTK draws nothing for a texture side beyond GL_MAX_3D_TEXTURE_SIZE (2048 on llvmpipe)."""
    image = pv.ImageData(dimensions=(6, 6, 2100), spacing=(150.0, 150.0, 1.0))
    values = np.full(image.n_points, 1000, dtype=np.int16)
    values.reshape(2100, 6, 6)[:, :, :3] = -1000  # a bone bar beside air
    image.point_data["HU"] = values
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sv.SpinevtkWarning)  # only where this machine's limit is 2048
        lum = _luminance(sv.render_png(image, None, mode="phong", tf=BONE, size=(64, 64)))
    assert (lum > 0.2).mean() > 0.05


def test_max_texture_size_is_checked():
    with pytest.raises(sv.ParameterError, match="max_texture_size"):
        sv.SpineVolume(_sphere(n=8), max_texture_size=1)


def test_edge_enhancement_is_a_common_parameter_on_top_of_any_shaded_mode():
    """The paper's Phong shading with edge enhancement (Fig. 4), and edges on toon: the rim,
    where the gradient is strong, moves toward white; below the threshold nothing changes."""
    for mode in ("phong", "toon"):
        plain = _close_up(mode)
        edged = _close_up(mode, edge_weight=1.0, gradient_threshold=50.0)
        muted = _close_up(mode, edge_weight=1.0, gradient_threshold=5000.0)
        disc, core = _disc(plain)
        assert edged[core].mean() > plain[core].mean() + 30, mode
        assert np.abs(muted - plain).max() < 1, mode
    scene = Scene(_sphere(), tf=SURFACE, mode="toon")
    try:
        scene.volume.set(mode="toon", edge_weight=0.6)  # the example
        [scene.pixels() for _ in range(2)]
        first = set(scene.programs)
        scene.volume.set(edge_weight=0.2, gradient_threshold=300.0)
        [scene.pixels() for _ in range(2)]
        assert set(scene.programs) == first  # uniforms only
    finally:
        scene.close()


def test_a_mode_switch_gives_each_mode_its_defaults_unless_the_user_set_them():
    volume = sv.SpineVolume(_sphere(n=8), mode="toon")
    assert volume.get("levels") == 4 and volume.get("edge_weight") == 0.0
    volume.set(mode="cel")
    assert volume.get("levels") == 3  # cel's default, not toon's
    volume.set(mode="edge")
    assert volume.get("edge_weight") == 0.6  # the edge mode turns the common edges up
    volume.set(mode="phong")
    assert volume.get("edge_weight") == 0.0
    volume.set(mode="toon", levels=7, edge_weight=0.3)
    volume.set(mode="cel")
    assert volume.get("levels") == 7  # the user's values survive the switches
    volume.set(mode="edge")
    assert volume.get("edge_weight") == 0.3


_ROTATIONS = {
    "rotated 90 degrees about z": np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]),
    "prone (x and y flipped)": np.diag([-1.0, -1.0, 1.0]),
    "rotated 90 degrees about x": np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]),
}


@pytest.mark.parametrize("lights", ["headlight", "light kit"])
@pytest.mark.parametrize("mode", ["phong", "toon", "pbr"])
def test_shading_follows_the_direction_matrix(mode, lights):
    """A sphere is a sphere whatever the image axes: its picture must not change when the grid
    is rotated or flipped (a prone patient, a reformatted series), under either lighting."""

    def picture(direction):
        image = _sphere(n=(40, 40, 30), direction=direction, spacing=(1.0, 1.0, 1.3))
        plotter = pv.Plotter(
            off_screen=True, window_size=(96, 96), lighting="light kit" if lights == "light kit" else "none"
        )
        if lights == "headlight":
            plotter.add_light(pv.Light(light_type="headlight"))
        volume = sv.SpineVolume(image, tf=SURFACE, mode=mode)
        plotter.renderer.AddVolume(volume.actor)
        set_view(plotter.renderer, volume.actor.GetBounds(), "anterior")
        plotter.camera_set = True
        plotter.render()
        pixels = plotter.screenshot(None, return_img=True).astype(float)
        volume.check()
        plotter.close()
        return _luminance(pixels)

    upright = picture(np.eye(3))
    disc = ndimage.binary_erosion(upright > 5, iterations=2)
    assert disc.mean() > 0.1
    for name, direction in _ROTATIONS.items():
        turned = picture(direction)
        assert np.abs(turned - upright)[disc].mean() < 3, name


@pytest.mark.parametrize(
    "dtype, value",
    [(np.uint8, 255), (np.int16, 32767), (np.int16, -32768), (np.float32, 1e8), (np.float32, -1024.0)],
)
def test_a_constant_volume_at_its_type_limits_gets_a_real_range(dtype, value):
    image = pv.ImageData(dimensions=(8, 8, 8))
    image.point_data["v"] = np.full(512, value, dtype=dtype)
    volume = sv.SpineVolume(image, tf="grayscale")
    values = np.asarray(volume.image.active_scalars)
    low, high = volume.scalar_range
    assert (low, high) == (float(values.min()), float(values.max())) and high > low
    assert value in (low, high) and (values == value).sum() == 511
    assert np.all(np.asarray(image.active_scalars) == value)  # the caller's image is untouched


def test_infinite_and_all_nan_images_and_scrambled_masks_are_refused_by_name():
    image = pv.ImageData(dimensions=(20, 12, 6))
    values = np.zeros(image.n_points, np.float32)
    values[5] = np.inf
    image.point_data["HU"] = values
    with pytest.raises(sv.ParameterError, match="image: holds infinite values"):
        sv.SpineVolume(image)
    image.point_data["HU"] = np.full(image.n_points, np.nan, np.float32)
    with pytest.raises(sv.ParameterError, match="image: every value is NaN"):
        sv.SpineVolume(image)
    image.point_data["HU"] = np.zeros(image.n_points, np.float32)
    mask = np.zeros((6, 12, 20), bool)
    assert sv.SpineVolume(image, mask=mask)._mask.shape == (6, 12, 20)
    with pytest.raises(
        sv.ParameterError, match=r"mask must be flat .* \(6, 12, 20\), got shape \(20, 12, 6\)"
    ):
        sv.SpineVolume(image, mask=np.zeros((20, 12, 6), bool))


def test_normals_under_the_light_kit_do_not_depend_on_the_volume_box():
    """VTK's own light-kit Phong maps gradients to the eye with the texture-to-eye matrix, which
    holds the volume's extents: a sphere in a long, flat box came out lit differently from the
    same sphere in a cube (mean difference 5.3 grey levels). spinevtk maps them as normals."""

    def picture(image):
        plotter = pv.Plotter(off_screen=True, window_size=(96, 96), lighting="light kit")
        volume = sv.SpineVolume(image, tf=SURFACE, mode="phong")
        plotter.renderer.AddVolume(volume.actor)
        centre = np.asarray(image.center)
        camera = plotter.renderer.GetActiveCamera()
        camera.ParallelProjectionOn()
        camera.SetFocalPoint(*centre)
        camera.SetPosition(centre[0], centre[1] - 500, centre[2])
        camera.SetViewUp(0, 0, 1)
        camera.SetParallelScale(16)
        plotter.renderer.ResetCameraClippingRange()
        plotter.camera_set = True
        plotter.render()
        pixels = plotter.screenshot(None, return_img=True).astype(float)
        plotter.close()
        return _luminance(pixels)

    cube = picture(_sphere(n=(40, 40, 40)))
    box = picture(_sphere(n=(80, 40, 24), spacing=(1.0, 1.0, 1.6)))
    both = (cube > 5) & (box > 5)
    assert both.mean() > 0.3
    assert np.abs(cube - box)[both].mean() < 3.5


def test_brick_ranges_are_computed_only_for_a_scene_that_skips():
    image = _sphere(n=16)
    plain = sv.SpineVolume(image, skip="off")
    assert plain._brick_ranges is None and plain.mapper.GetMaskInput() is None
    plain.set(tf="ct-soft-tissue")
    assert plain._brick_ranges is None
    plain.set(skip="auto")
    assert plain._brick_ranges is not None and plain._bricks.codes is not None
    # the skipping data is per brick: no mask input (a byte a voxel) unless a mask is needed
    assert plain.mapper.GetMaskInput() is None
    assert plain._bricks.nbytes * 8**3 >= image.n_points > (plain._bricks.nbytes - 1) * 4**3
