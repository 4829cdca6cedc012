"""Pre-integrated transfer functions: the integral tables by brute force, the GPU against a numpy
ray marcher with the same segments, the gain over point sampling, exact skipping, TF changes."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from scipy import ndimage

import spinevtk as sv
from spinevtk.errors import ParameterError
from spinevtk.render import set_view
from spinevtk.render.preintegration import ENTRIES, integral_tables, segment_color_opacity

# a cortex-like band: opaque only between 250 and 350 HU
NARROW = sv.TransferFunction(
    [
        (-1024, (0.2, 0.2, 0.2), 0.0),
        (250, (1.0, 0.9, 0.7), 0.0),
        (300, (1.0, 0.6, 0.3), 0.8),
        (350, (0.9, 0.9, 1.0), 0.0),
        (3071, (1, 1, 1), 0.0),
    ],
    units="HU",
)
RANGE = (-1024.0, 3071.0)


def _extinction(values):
    return -np.log1p(-np.clip(NARROW.opacity_at(values), 0, 1 - 1e-6))


def test_segment_opacity_and_colour_are_the_integrals_over_the_value_interval():
    tables = integral_tables(NARROW, RANGE)
    rng = np.random.default_rng(1)
    front = rng.uniform(0.25, 0.40, 200)  # normalized values about the band (-1024 + 0.3 * 4095 = 204 HU)
    back = rng.uniform(0.25, 0.40, 200)
    keep = np.abs(front - back) > 4.0 / (ENTRIES - 1)  # nearer ends blur over one entry (8 HU)
    front, back = front[keep], back[keep]
    colour, opacity = segment_color_opacity(tables, front, back, distance=1.5)
    for f, b, c, a in zip(front, back, colour, opacity):
        values = RANGE[0] + np.linspace(min(f, b), max(f, b), 20001) * (RANGE[1] - RANGE[0])
        tau = _extinction(values)
        expected_opacity = 1 - np.exp(-1.5 * tau.mean())
        assert a == pytest.approx(expected_opacity, abs=0.01)  # ends next to the peak: 8 HU entries
        if tau.mean() > 0.05:
            expected_colour = (tau[:, None] * NARROW.color_at(values)).mean(axis=0) / tau.mean()
            np.testing.assert_allclose(c, expected_colour, atol=0.01)  # a table entry is 8 HU


def test_a_constant_segment_gets_the_plain_opacity_correction():
    tables = integral_tables(NARROW, RANGE)
    hu = np.array([260.0, 280.0, 320.0, 340.0, 0.0, 1000.0])
    s = (hu - RANGE[0]) / (RANGE[1] - RANGE[0])
    for distance in (0.5, 1.0, 3.0):
        _, opacity = segment_color_opacity(tables, s, s, distance)
        np.testing.assert_allclose(opacity, 1 - (1 - NARROW.opacity_at(hu)) ** distance, atol=0.02)
        # at the band's peak the lookups average the extinction over about two entries (16 HU)
        at_peak = (300.0 - RANGE[0]) / (RANGE[1] - RANGE[0])
        _, peak = segment_color_opacity(tables, at_peak, at_peak, distance)
        window = np.linspace(284.0, 316.0, 4001)
        triangle = 1 - np.abs(window - 300.0) / 16.0
        expected = 1 - np.exp(-distance * np.sum(triangle * _extinction(window)) / np.sum(triangle))
        assert float(peak) == pytest.approx(expected, abs=0.03)
    assert segment_color_opacity(tables, s[-2:], s[-2:], 1.0)[1].max() == 0.0  # outside the band: nothing


def _sphere(n=40, radius=12.0, inside=1500.0):
    image = pv.ImageData(dimensions=(n, n, n), origin=(-(n - 1) / 2,) * 3)
    r = np.linalg.norm(image.points, axis=1)
    values = ndimage.gaussian_filter(np.where(r < radius, inside, -1000.0).reshape(n, n, n), 1.0)
    image.point_data["HU"] = values.reshape(-1).astype(np.int16)
    return image


SIZE, SCALE = (64, 64), 22.0


def _gpu(image, tf, **kwargs):
    """Parallel rays along +y through the centre (the numpy marcher's geometry)."""
    plotter = pv.Plotter(off_screen=True, window_size=SIZE)
    plotter.set_background("black")
    volume = sv.SpineVolume(image, tf=tf, mode="unshaded", **kwargs)
    plotter.renderer.AddVolume(volume.actor)
    camera = plotter.renderer.GetActiveCamera()
    camera.ParallelProjectionOn()
    camera.SetFocalPoint(0, 0, 0), camera.SetPosition(0, -500, 0), camera.SetViewUp(0, 0, 1)
    camera.SetParallelScale(SCALE)
    plotter.renderer.ResetCameraClippingRange()
    plotter.camera_set = True
    try:
        pixels = plotter.screenshot(None, return_img=True)[..., :3].astype(float)
        volume.check()
        return pixels
    finally:
        plotter.close()


def _numpy(image, tf, step, preintegrated):
    """Front-to-back emission-absorption with VTK's sample positions, point samples or segments."""
    n = image.dimensions[0]
    volume = np.asarray(image.active_scalars, dtype=float).reshape(n, n, n)
    low, high = volume.min(), volume.max()
    tables = integral_tables(tf, (low, high))
    half = (n - 1) / 2
    pixel = 2 * SCALE / SIZE[1]
    xs = (np.arange(SIZE[0]) + 0.5 - SIZE[0] / 2) * pixel
    zs = (SIZE[1] / 2 - (np.arange(SIZE[1]) + 0.5)) * pixel
    z, x = np.meshgrid(zs, xs, indexing="ij")
    inside = (np.abs(x) <= half) & (np.abs(z) <= half)
    colour, alpha, front = np.zeros(z.shape + (3,)), np.zeros(z.shape), None
    for y in np.arange(-half + step, half + 1e-9, step):  # VTK starts one step in
        values = ndimage.map_coordinates(
            volume, np.stack([z + half, np.full_like(x, y + half), x + half]), order=1
        )
        s = (values - low) / (high - low)
        if preintegrated:
            c, a = segment_color_opacity(tables, s if front is None else front, s, step)
            front = s
        else:
            c, a = tf.color_at(values), 1 - (1 - tf.opacity_at(values)) ** step
        a = np.where(inside, a, 0.0)
        colour += ((1 - alpha) * a)[..., None] * c
        alpha += (1 - alpha) * a
    compare = inside & (np.abs(x) < half - pixel) & (np.abs(z) < half - pixel)  # not the face's edge pixels
    return np.clip(colour * 255, 0, 255), compare


def _psnr(a, b):
    return float(10 * np.log10(255.0**2 / max(np.mean((a - b) ** 2), 1e-12)))


def test_the_gpu_draws_the_numpy_marchers_segments_and_beats_point_sampling():
    image = _sphere()
    step = 2.0
    got = _gpu(image, NARROW, step_size=step, preintegrate=True, skip="off")
    segments, where = _numpy(image, NARROW, step, preintegrated=True)
    points, _ = _numpy(image, NARROW, step, preintegrated=False)
    fine, _ = _numpy(image, NARROW, 0.05, preintegrated=False)
    plain = _gpu(image, NARROW, step_size=step, skip="off")
    assert _psnr(got[where], segments[where]) >= 45.0
    assert _psnr(got[where], points[where]) <= _psnr(got[where], segments[where]) - 8.0  # really segments
    # the lever: at 2 voxels a band a few voxels thick is drawn closer to the converged picture
    assert _psnr(got[where], fine[where]) >= _psnr(plain[where], fine[where]) + 3.0


@pytest.mark.parametrize("mode", ["phong", "unshaded", "toon"])
@pytest.mark.parametrize("step", [0.5, 4.0])
def test_skipping_stays_exact_with_preintegration(small_phantom, mode, step):
    image, truth = small_phantom
    pictures = []
    for skip in ("off", "auto"):
        plotter = pv.Plotter(off_screen=True, window_size=(96, 96))
        volume = sv.SpineVolume(image, tf="ct-bone", mode=mode, skip=skip, step_size=step, preintegrate=True)
        plotter.renderer.AddVolume(volume.actor)
        set_view(plotter.renderer, volume.actor.GetBounds(), "left")
        plotter.camera_set = True
        pictures.append(plotter.screenshot(None, return_img=True).astype(int))
        volume.check()
        plotter.close()
    assert pictures[0].max() > 0
    assert np.abs(pictures[0] - pictures[1]).max() == 0


def test_tables_follow_a_transfer_function_change_and_preintegration_turns_off():
    image = _sphere()
    wide = sv.TransferFunction(
        [
            (-1024, (0.2, 0.2, 0.2), 0.0),
            (0, (0.2, 0.8, 0.4), 0.0),
            (600, (0.2, 0.8, 0.4), 0.6),
            (3071, (1, 1, 1), 0.9),
        ],
        units="HU",
    )
    plotter = pv.Plotter(off_screen=True, window_size=SIZE)
    plotter.set_background("black")
    volume = sv.SpineVolume(image, tf=NARROW, mode="unshaded", step_size=2.0, preintegrate=True)
    plotter.renderer.AddVolume(volume.actor)
    set_view(plotter.renderer, volume.actor.GetBounds(), "anterior")
    plotter.camera_set = True

    def shot():
        plotter.render()
        pixels = plotter.screenshot(None, return_img=True)[..., :3].astype(float)
        volume.check()
        return pixels

    first = shot()
    volume.set(tf=wide)
    changed = shot()
    volume.set(preintegrate=False)
    plain = shot()
    assert volume.preintegrate is False
    plotter.close()
    fresh_wide = _camera_like(image, wide, step_size=2.0, preintegrate=True)
    fresh_plain = _camera_like(image, wide, step_size=2.0)
    assert np.abs(changed - first).max() > 50  # the new transfer function shows
    assert np.abs(changed - fresh_wide).max() == 0  # and its tables, not the old ones
    assert np.abs(plain - fresh_plain).max() == 0
    assert np.abs(plain - changed).max() > 0


def _camera_like(image, tf, **kwargs):
    plotter = pv.Plotter(off_screen=True, window_size=SIZE)
    plotter.set_background("black")
    volume = sv.SpineVolume(image, tf=tf, mode="unshaded", **kwargs)
    plotter.renderer.AddVolume(volume.actor)
    set_view(plotter.renderer, volume.actor.GetBounds(), "anterior")
    plotter.camera_set = True
    try:
        return plotter.screenshot(None, return_img=True)[..., :3].astype(float)
    finally:
        plotter.close()


def test_preintegrate_must_be_a_boolean():
    with pytest.raises(ParameterError, match="preintegrate"):
        sv.SpineVolume(_sphere(16), preintegrate="yes")


def test_rays_stop_at_the_termination_opacity():
    """A constant slab of opacity 0.1 a step: the ray stops at the first step past the threshold,
    1 - 0.9^7 = 0.522 for 0.5; with VTK's threshold it runs through all 40 voxels."""
    image = pv.ImageData(dimensions=(40, 40, 40), origin=(-19.5,) * 3)
    image.point_data["HU"] = np.full(40**3, 1000, dtype=np.int16)
    white = sv.TransferFunction([(0, (1, 1, 1), 0.1), (2000, (1, 1, 1), 0.1)], units="HU")
    centre = {}
    for threshold in (0.5, 0.9, 1.0 - 1.0 / 255.0):
        centre[threshold] = _gpu(image, white, step_size=1.0, termination_opacity=threshold)[32, 32, 0]
    assert centre[0.5] == pytest.approx(255 * (1 - 0.9**7), abs=2)
    assert centre[0.9] == pytest.approx(255 * (1 - 0.9**22), abs=2)
    assert centre[1.0 - 1.0 / 255.0] >= 255 * (1 - 0.9**35)
