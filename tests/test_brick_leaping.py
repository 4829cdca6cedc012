"""Leaping from spinevtk's own brick texture (render/brick_leaping.py), off-screen on llvmpipe:
exact along oblique rays and partial bricks, in the mask focus, and across windows."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from scipy import ndimage

import spinevtk as sv
from spinevtk.render import set_view

WHITE = (1.0, 1.0, 1.0)
BAND = sv.TransferFunction(
    [(-1000, WHITE, 0.0), (-700, WHITE, 0.0), (-300, WHITE, 0.8), (300, WHITE, 0.8), (700, WHITE, 0.0)],
    units="HU",
)


def _blobs(dims=(37, 29, 43), seed=1):
    """Scattered bone blobs in air, dimensions no multiple of a brick (partial bricks at every far edge)."""
    nx, ny, nz = dims
    rng = np.random.default_rng(seed)
    zz, yy, xx = np.indices((nz, ny, nx))
    values = np.full((nz, ny, nx), -1000.0)
    for _ in range(6):
        z, y, x = (rng.integers(3, n - 3) for n in (nz, ny, nx))
        values[(zz - z) ** 2 + (yy - y) ** 2 + (xx - x) ** 2 <= 6] = 1000.0
    values = ndimage.gaussian_filter(values, 0.8)
    image = pv.ImageData(dimensions=dims, spacing=(1.0, 1.2, 0.9))
    image.point_data["HU"] = values.reshape(-1).astype(np.float32)
    return image


def _pictures(volumes, image, view_turns, size=(64, 64)):
    """One picture per volume (SpineVolume), each from the same oblique perspective view."""
    pictures = []
    for volume in volumes:
        plotter = pv.Plotter(off_screen=True, window_size=size)
        plotter.set_background("black")
        plotter.renderer.AddVolume(volume.actor)
        set_view(plotter.renderer, volume.actor.GetBounds(), "anterior")
        camera = plotter.renderer.GetActiveCamera()
        camera.Azimuth(view_turns[0])
        camera.Elevation(view_turns[1])
        camera.OrthogonalizeViewUp()
        plotter.renderer.ResetCameraClippingRange()
        plotter.camera_set = True
        try:
            plotter.render()
            pictures.append(plotter.screenshot(None, return_img=True).astype(float))
            volume.check()
        finally:
            plotter.close()
    return pictures


@pytest.mark.parametrize("view_turns", [(33.0, 21.0), (-70.0, -48.0), (135.0, 5.0)])
def test_leaping_is_exact_along_oblique_rays_through_partial_bricks(view_turns):
    image = _blobs()
    volumes = [sv.SpineVolume(image, tf=BAND, mode="unshaded", skip=skip) for skip in ("off", "auto")]
    off, auto = _pictures(volumes, image, view_turns)
    assert (off.max(-1) > 40).mean() > 0.02  # the shells are there
    assert (volumes[1]._bricks.codes >= 1).mean() > 0.5  # and most bricks are leapt over
    assert np.abs(off - auto).max() <= 2


def test_leaping_is_exact_with_pre_integration_along_oblique_rays():
    image = _blobs(seed=2)
    volumes = [
        sv.SpineVolume(image, tf=BAND, mode="unshaded", skip=skip, preintegrate=True, step_size=2.0)
        for skip in ("off", "auto")
    ]
    off, auto = _pictures(volumes, image, (40.0, 30.0))
    assert off.max() > 40
    assert np.abs(off - auto).max() <= 2


def test_the_mask_focus_leaps_only_where_no_masked_voxel_lies(small_phantom):
    """skip="mask" leaps over bricks that hold no voxel of the mask, and near the mask by its
    per-voxel distance codes: the same picture as the focus sampled at every step of every brick
    (a plain per-voxel skip outside the mask)."""
    image, truth = small_phantom
    leaping = sv.SpineVolume(image, tf="ct-bone", mode="phong", skip="mask", mask=truth)
    every_brick = sv.SpineVolume(image, tf="ct-bone", mode="phong", skip="mask", mask=truth)
    every_brick._bricks.set_codes(np.zeros_like(leaping._bricks.codes))
    codes = every_brick._mask_image.point_data["codes"]
    assert codes.max() >= 2  # the mask codes leap too; the reference only skips, voxel by voxel
    np.minimum(codes, 1, out=codes)
    codes.Modified()
    every_brick._mask_image.Modified()
    assert (leaping._bricks.codes >= 1).mean() > 0.5
    focus, sampled = _pictures([leaping, every_brick], image, (20.0, 10.0))
    assert focus.max() > 30
    assert np.abs(focus - sampled).max() <= 2


def test_the_brick_texture_follows_the_volume_into_a_new_window():
    image = _blobs(seed=3)
    volume = sv.SpineVolume(image, tf=BAND, mode="unshaded")
    reference = sv.SpineVolume(image, tf=BAND, mode="unshaded", skip="off")
    first, again, expected = _pictures([volume, volume, reference], image, (25.0, 15.0))
    assert expected.max() > 40
    assert np.abs(first - expected).max() <= 2 and np.abs(again - expected).max() <= 2


def test_a_transfer_function_change_recomputes_bricks_not_voxels():
    image = _blobs(seed=4)
    volume = sv.SpineVolume(image, tf=BAND, mode="unshaded")
    before = volume._bricks.codes.copy()
    assert before.shape == tuple(-(-n // 8) for n in image.dimensions[::-1])
    volume.set(tf="ct-bone")
    reference = sv.SpineVolume(image, tf="ct-bone", mode="unshaded", skip="off")
    assert not np.array_equal(before, volume._bricks.codes)
    got, expected = _pictures([volume, reference], image, (-30.0, 25.0))
    assert expected.max() > 40
    assert np.abs(got - expected).max() <= 2


def test_a_change_that_leaves_every_brick_as_it_was_derives_nothing():
    image = _blobs(seed=5)
    volume = sv.SpineVolume(image, tf=BAND, mode="unshaded")
    codes = volume._bricks.codes
    brighter = sv.TransferFunction(
        [(-1000, WHITE, 0.0), (-700, WHITE, 0.0), (-300, WHITE, 0.3), (300, WHITE, 0.9), (700, WHITE, 0.0)],
        units="HU",
    )
    volume.set(tf=brighter)  # the same visible range, other opacities
    assert volume._bricks.codes is codes
    volume.set(tf="ct-bone")
    assert volume._bricks.codes is not codes
