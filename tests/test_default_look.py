"""The default look on real CT: with no options the bones show through transparent soft tissue,
and the spine in colour where its levels are given (issue 28).

The reference's column and the CT's bone and body are projected into the picture with the camera
matrices render_png uses (set_view on the volume's bounds), so each pixel is known to look at
soft tissue alone, at the column's cortical bone, or at neither.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage
from vtkmodules.vtkRenderingCore import vtkRenderer, vtkRenderWindow

import spinevtk as sv
from spinevtk.render import default_look, set_view

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real"
SIZE = (200, 200)
SCANS = ("ts_abdomen", "ts_lumbar", "ts_neck")
BONE_HU = 150  # ct-bone is transparent below it
CORTICAL_HU = 300  # a ray through this much bone of the column must be drawn


def _real_ct(name: str):
    """(the CT, its reference level map on the CT's grid as an ImageData)."""
    folder = REAL / name
    if not folder.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{folder} is absent, and CI must run the real-CT tests")
        pytest.skip(f"{folder} is absent (the real CTs live in ../shared)")
    if name == "ts_abdomen":
        image = sv.read_dicom(folder / "dicom")
        levels = image.copy()
        levels.point_data.clear()
        levels.point_data["levels"] = np.load(folder / "reference_spine.npz")["labels"].reshape(-1)
        levels.set_active_scalars("levels")
    else:
        image = sv.read_image(folder / "ct.nii.gz")
        levels = sv.read_image(folder / "levels.nii.gz")
    assert tuple(levels.dimensions) == tuple(image.dimensions)
    return image, levels


def _footprint(image, points: np.ndarray) -> np.ndarray:
    """The pixels of render_png's anterior picture that ``points`` (patient mm) project to."""
    window = vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(*SIZE)
    renderer = vtkRenderer()
    window.AddRenderer(renderer)
    set_view(renderer, sv.SpineVolume(image).actor.GetBounds(), "anterior")
    width, height = SIZE
    matrix = renderer.GetActiveCamera().GetCompositeProjectionTransformMatrix(width / height, -1, 1)
    matrix = np.array([[matrix.GetElement(i, j) for j in range(4)] for i in range(4)])
    window.Finalize()
    projected = np.c_[points, np.ones(len(points))] @ matrix.T
    ndc = projected[:, :2] / projected[:, 3:]
    columns = np.floor((ndc[:, 0] + 1) / 2 * width).astype(int)
    rows = height - 1 - np.floor((ndc[:, 1] + 1) / 2 * height).astype(int)  # the PNG's rows go down
    inside = (rows >= 0) & (rows < height) & (columns >= 0) & (columns < width)
    footprint = np.zeros((height, width), bool)
    footprint[rows[inside], columns[inside]] = True
    return footprint


@pytest.fixture(scope="module", params=SCANS)
def scan(request):
    """A real CT, its levels, and which pixels look at soft tissue alone or at the column's bone."""
    image, levels = _real_ct(request.param)
    hu = np.asarray(image.active_scalars)
    labels = np.asarray(levels.active_scalars)
    points = np.asarray(image.points)
    # every pixel a voxel of bone (>= 150 HU) projects to, widened by 3 pixels, is not soft tissue
    bone = ndimage.binary_dilation(_footprint(image, points[hu >= BONE_HU]), iterations=3)
    body = ndimage.binary_erosion(_footprint(image, points[hu > -200]), iterations=2)
    column = ndimage.binary_erosion(
        _footprint(image, points[(labels > 0) & (hu >= CORTICAL_HU)]), iterations=1
    )
    soft_tissue_alone = body & ~bone
    assert soft_tissue_alone.sum() > 0.1 * body.sum()  # enough rays miss every bone
    assert column.sum() > 500
    return request.param, image, levels, soft_tissue_alone, column


def test_the_default_look_is_ct_bone_phong_and_spine_color_over_a_mask():
    assert default_look() == ("phong", "ct-bone", "light kit", (0.0, 0.0, 0.0), {})
    levels = np.zeros(8, np.uint8)
    levels[3] = 20  # a level map (L1): spine_color colours each level
    assert default_look(mask=levels) == (
        "spine_color",
        "ct-bone",
        "light kit",
        (0.0, 0.0, 0.0),
        {"levels": 1.0},
    )
    assert default_look(mask=levels > 0).parameters == {}  # a 0/1 mask: one spine colour
    assert default_look("mip").preset == "ct-bone"


def test_defaults_show_the_column_through_transparent_soft_tissue(scan, tmp_path):
    name, image, _, soft_tissue_alone, column = scan
    picture = sv.render_png(image, tmp_path / f"{name}.png", size=SIZE).astype(int)
    brightness = picture.max(axis=2)
    # rays through soft tissue alone reach the black background: exactly 0
    assert (brightness[soft_tissue_alone] == 0).mean() == 1.0
    # rays through the column's cortical bone are drawn, and brightly on the whole
    assert (brightness[column] > 5).mean() >= 0.97
    assert brightness[column].mean() >= 60
    # the paper's normalized preset, the default before: the soft tissue hides the background
    old = sv.render_png(image, None, size=SIZE, tf="spine").astype(int).max(axis=2)
    assert (old[soft_tissue_alone] == 0).mean() < 0.05


def test_given_levels_the_column_is_drawn_in_colour(scan):
    name, image, levels, soft_tissue_alone, column = scan
    plain = sv.render_png(image, None, size=SIZE).astype(int)
    coloured = sv.render_png(image, None, size=SIZE, mask=levels).astype(int)
    saturation = coloured.max(axis=2) - coloured.min(axis=2)
    plain_saturation = plain.max(axis=2) - plain.min(axis=2)
    assert saturation[column].mean() >= 1.5 * plain_saturation[column].mean()
    assert saturation[column].mean() >= 25
    assert (coloured.max(axis=2)[soft_tissue_alone] == 0).mean() == 1.0
    assert (coloured.max(axis=2)[column] > 5).mean() >= 0.95


def test_add_volume_starts_from_the_same_look():
    import pyvista as pv

    image, truth = sv.data.spine_phantom(shape=(20, 64, 64), seed=0)
    plotter = pv.Plotter(off_screen=True, window_size=(32, 32))
    try:
        plain = sv.add_volume(plotter, image)
        assert plain.mode.name == "phong" and plain.transfer_function == sv.TransferFunction.preset("ct-bone")
        masked = sv.add_volume(plotter, image, mask=truth)
        assert masked.mode.name == "spine_color"
        assert sv.add_volume(plotter, image, tf="spine", mode="toon").mode.name == "toon"
    finally:
        plotter.close()


def test_an_empty_mask_is_drawn_as_bones_not_in_spine_colour():
    # a scan with no spine (a head CT) gets an empty mask: nothing to colour, so the plain
    # shaded bones, not spine_color's heavier shader; a mask that marks voxels gets the colour
    image, truth = sv.data.spine_phantom(shape=(12, 48, 48), seed=4)
    empty = image.copy()
    empty.point_data.clear()
    empty.point_data["mask"] = np.zeros(image.n_points, dtype=np.uint8)
    assert default_look(None, empty).mode == "phong"
    assert default_look(None, truth).mode == "spine_color"
    assert default_look(None, None).mode == "phong"
    assert default_look("toon", empty).mode == "toon"  # a mode asked for is kept
