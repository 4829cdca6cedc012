"""Rendering invariants stated directly (issue 29): the pre-integrated ray against a numeric
integral, the skip margin of every mode and option, a 0/1 integer mask, the density threshold's
offset and the opacity unit distance. Each is a number the renderer must give, not a picture
compared with another picture of the same renderer."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from scipy import integrate

import spinevtk as sv
from spinevtk.render.modes import get_mode
from spinevtk.render.skipping import IN_MASK_VALUE
from spinevtk.render.volume import _mask_and_levels

# opaque only between 0 and 400 HU, white, so that a pixel is 255 times the ray's opacity
BAND = sv.TransferFunction(
    [
        (-1024, (1, 1, 1), 0.0),
        (0, (1, 1, 1), 0.0),
        (200, (1, 1, 1), 0.3),
        (400, (1, 1, 1), 0.0),
        (3071, (1, 1, 1), 0.0),
    ],
    units="HU",
)
MODES = [
    "phong",
    "unshaded",
    "toon",
    "cel",
    "edge",
    "pbr",
    "mip",
    "aip",
    "max_lighting",
    "spine_color",
    "red_blue",
]


def _ramp(n=40, slope_hu=50.0, spacing=1.0, zero_at=20.0):
    """A cube whose value rises along y by ``slope_hu`` a voxel, 0 HU at y = ``zero_at`` voxels:
    the band (0-400 HU) lies well inside the ray."""
    image = pv.ImageData(dimensions=(n, n, n), spacing=(spacing,) * 3, origin=(-(n - 1) / 2 * spacing,) * 3)
    y = np.indices((n, n, n))[1]  # (z, y, x) order: axis 1 is y
    image.point_data["HU"] = (slope_hu * (y - zero_at)).reshape(-1).astype(np.float32)
    return image


def _centre_pixel(image, **kwargs) -> float:
    """The centre pixel (red, 0..255) of a parallel view along +y through the middle."""
    plotter = pv.Plotter(off_screen=True, window_size=(32, 32))
    plotter.set_background("black")
    volume = sv.SpineVolume(image, tf=BAND, mode="unshaded", **kwargs)
    plotter.renderer.AddVolume(volume.actor)
    camera = plotter.renderer.GetActiveCamera()
    camera.ParallelProjectionOn()
    camera.SetFocalPoint(0, 0, 0), camera.SetPosition(0, -500, 0), camera.SetViewUp(0, 0, 1)
    camera.SetParallelScale(8.0)
    plotter.renderer.ResetCameraClippingRange()
    plotter.camera_set = True
    try:
        pixels = plotter.screenshot(None, return_img=True)[..., 0].astype(float)
        volume.check()
        return float(pixels[14:18, 14:18].mean())
    finally:
        plotter.close()


def _band_integral(slope_hu, unit_mm=1.0, spacing=1.0) -> float:
    """The ray's opacity from the definition: 1 - exp(-integral of the extinction along it), the
    extinction per opacity unit distance -ln(1 - opacity(v)), v(y) linear (scipy's quad)."""

    def extinction(hu):
        return -np.log1p(-float(BAND.opacity_at(np.array([hu]))[0]))

    per_hu, _ = integrate.quad(extinction, 0.0, 400.0, points=[200.0], limit=200)
    path_mm = per_hu / slope_hu * spacing  # dv = slope dy, dy in voxels
    return 1.0 - np.exp(-path_mm / unit_mm)


@pytest.mark.parametrize("skip", ["off", "auto"])
@pytest.mark.parametrize("step, zero_at", [(0.5, 20.0), (2.0, 20.0), (4.0, 20.0), (3.0, 16.5)])
def test_a_preintegrated_ray_through_a_linear_ramp_is_the_integral_at_any_step(step, zero_at, skip):
    """Pre-integration is exact for a value linear along each segment: the pixel is the
    continuous integral, whatever the step (point sampling at 4 voxels is far off). At 3 voxels
    with the band from y = 16.5, the samples at y = 3 to 15 lie in the two bricks (of 8 voxels)
    that skipping leaps over, and the next one, y = 18, in the band (75 HU): that segment's
    front is fetched again at the previous sample's position, y = 15 (-75 HU), and a wrong
    position would change the pixel."""
    expected = 255 * _band_integral(50.0)
    got = _centre_pixel(_ramp(zero_at=zero_at), step_size=step, preintegrate=True, skip=skip)
    assert got == pytest.approx(expected, abs=3.0)


def test_point_sampling_of_the_same_ramp_depends_on_the_step():
    """The case above can fail: without pre-integration a coarse step misses the band's shape."""
    expected = 255 * _band_integral(50.0)
    fine = _centre_pixel(_ramp(), step_size=0.25, skip="off")
    coarse = _centre_pixel(_ramp(slope_hu=150.0), step_size=4.0, skip="off")
    assert fine == pytest.approx(expected, abs=4.0)
    assert abs(coarse - 255 * _band_integral(150.0)) > 6.0


@pytest.mark.parametrize("spacing", [0.5, 2.0])
def test_opacity_is_per_finest_spacing_whatever_the_millimetres(spacing):
    """The opacity unit distance is the finest voxel spacing: the same voxels at 0.5 or 2 mm draw
    the same picture, the integral over the ray in voxels."""
    expected = 255 * _band_integral(50.0)
    assert _centre_pixel(_ramp(spacing=spacing), step_size=1.0, preintegrate=True) == pytest.approx(
        expected, abs=3.0
    )


def test_the_opacity_unit_distance_and_sample_distance_follow_the_finest_spacing():
    image = pv.ImageData(dimensions=(8, 9, 10), spacing=(0.7, 0.9, 2.5))
    image.point_data["HU"] = np.linspace(-1000, 1000, image.n_points).astype(np.float32)
    volume = sv.SpineVolume(image, tf=BAND, step_size=1.5)
    assert volume.property.GetScalarOpacityUnitDistance() == pytest.approx(0.7)
    assert volume.mapper.GetSampleDistance() == pytest.approx(1.5 * 0.7)


# the skip margin --------------------------------------------------------------------------------


def _margin_hu(preintegrate, value_range):
    """What the GPU's lookups reach past a visible range: two of VTK's 1024 opacity-table entries
    (linear filtering half a texel off), and with pre-integration 1.5 of its 512 entries more."""
    width = value_range[1] - value_range[0]
    return 2.0 * width / 1023 + (1.5 * width / 511 if preintegrate else 0.0)


@pytest.mark.parametrize("preintegrate", [False, True])
@pytest.mark.parametrize("skip", ["auto", "mask"])
@pytest.mark.parametrize("mode", MODES)
def test_bricks_within_the_lookup_margin_of_a_visible_value_are_drawn(mode, skip, preintegrate):
    """Six bricks along x: empty, just inside the margin below the band's lowest visible value,
    empty, just outside it, empty, in the band. A brick holds its voxels and the next layer,
    so the empty brick before a drawn one is drawn too; nothing else is."""
    brick, width = 8, 3071.0 + 1024.0
    margin = _margin_hu(preintegrate, (-1024.0, 3071.0))
    per_brick = [-1024.0, -0.9 * margin, -1024.0, -1.1 * margin, -1024.0, 3071.0]
    nx = brick * len(per_brick)
    values = np.repeat(per_brick, brick)[None, None, :] * np.ones((brick, brick, 1))
    values[0, 0, -1] = 200.0  # one voxel in the band's middle: the band shows in every mode
    image = pv.ImageData(dimensions=(nx, brick, brick))
    image.point_data["HU"] = values.reshape(-1).astype(np.float32)
    assert width == image.get_data_range()[1] - image.get_data_range()[0]
    chosen = get_mode(mode)
    mask = np.ones(values.shape, bool) if (skip == "mask" or chosen.uses_mask) else None
    volume = sv.SpineVolume(image, tf=BAND, mode=mode, skip=skip, mask=mask, preintegrate=preintegrate)
    if chosen.skip_rule == "none":
        assert volume._occupied is None  # nothing is leapt over
        return
    # per brick along x; the same for the projections' rules (everything above the band's low
    # edge, the span of the visible values): the bricks below it decide
    drawn = volume._occupied.any(axis=(0, 1)).tolist()
    assert drawn == [True, True, False, False, True, True]


# masks and the density threshold ----------------------------------------------------------------


def test_an_integer_zero_one_mask_is_a_mask_not_a_level_map():
    shape = (6, 7, 8)
    binary = np.zeros(shape, np.uint8)
    binary[2:4, 2:5, 3:6] = 1
    mask, levels = _mask_and_levels(binary, shape[::-1])
    assert levels is None and mask.dtype == bool and np.array_equal(mask, binary == 1)
    labelled = binary * 3
    labelled[2, 2, 3] = 7
    mask, levels = _mask_and_levels(labelled, shape[::-1])
    assert np.array_equal(levels, labelled) and np.array_equal(mask, labelled > 0)
    # what the shader gets: "inside the segmentation" (255), not the level colour of label 1 (253)
    image = pv.ImageData(dimensions=shape[::-1])
    image.point_data["HU"] = np.linspace(-1000, 1000, image.n_points).astype(np.float32)
    volume = sv.SpineVolume(image, tf=BAND, mode="spine_color", mask=binary)
    codes = np.asarray(volume._mask_image.point_data["codes"]).reshape(shape)
    assert set(np.unique(codes[binary == 1]).tolist()) == {IN_MASK_VALUE}
    assert set(np.unique(codes[binary == 0]).tolist()) == {0}


@pytest.mark.parametrize("threshold", [0.2, 0.3])
def test_the_density_threshold_is_a_share_of_the_scalar_range_from_its_minimum(threshold):
    """density_threshold t hides every value below min + t (max - min): -205 HU and 204.5 HU on
    a -1024..3071 HU image; the transfer function is unchanged above it."""
    image = pv.ImageData(dimensions=(8, 8, 8))
    image.point_data["HU"] = np.linspace(-1024, 3071, image.n_points).astype(np.float32)
    wide = sv.TransferFunction(
        [(-1024, (1, 1, 1), 0.0), (-600, (1, 1, 1), 0.5), (3071, (1, 1, 1), 0.5)], units="HU"
    )
    volume = sv.SpineVolume(image, tf=wide, density_threshold=threshold)
    cut = -1024 + threshold * 4095
    effective = volume._effective_tf()
    below, above = np.array([cut - 5.0, -590.0]), np.array([cut + 5.0, 1000.0])
    assert effective.opacity_at(below).tolist() == [0.0, 0.0]
    np.testing.assert_allclose(effective.opacity_at(above), wide.opacity_at(above), atol=1e-6)
    assert effective.opacity_at(above).min() > 0.4


@pytest.mark.parametrize(
    "key, inside, outside",
    [
        ("context_opacity", 1.0, 1.01),
        ("context_saturation", 0.0, -0.01),
        ("edge_weight", 1.0, 1.5),
        ("radius", 0.5, 0.0),
    ],
)
def test_the_lens_accepts_its_ranges_up_to_their_ends_and_refuses_beyond(key, inside, outside):
    """context_opacity, context_saturation and edge_weight in [0, 1], a positive radius (mm)."""
    volume = sv.SpineVolume(_ramp(n=8), tf=BAND, mode="unshaded")
    volume.set_lens(mode="edge", **{key: inside})
    assert volume._lens[key] == inside
    with pytest.raises(sv.ParameterError, match="lens radius must be a positive number"):
        volume.set_lens(**{key: outside})
    assert volume._lens[key] == inside  # the refused value left the lens as it was
