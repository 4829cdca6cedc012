"""Levels on the screen: spine_color with levels=1 paints each vertebra in its palette colour, the
names are written beside the levels, and the label map is saved with its names."""

from __future__ import annotations

import numpy as np
import pytest
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401
from vtkmodules.vtkRenderingCore import vtkCoordinate, vtkRenderer, vtkRenderWindow

import spinevtk as sv
from spinevtk.data import spine_levels_phantom
from spinevtk.render.offscreen import set_view
from spinevtk.segment.levels.result import level_colours

SIZE = (300, 420)


@pytest.fixture(scope="module")
def phantom_levels():
    img, truth = spine_levels_phantom(spacing=(3.0, 3.0, 3.0))
    return img, sv.label_vertebrae(img)


def screen_positions(img, points, view="anterior", zoom=1.6):
    """Pixel (row, column) of patient points under render_png's camera for ``view``."""
    window = vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(*SIZE)
    renderer = vtkRenderer()
    window.AddRenderer(renderer)
    set_view(renderer, img.bounds, view, zoom)
    out = []
    for p in points:
        c = vtkCoordinate()
        c.SetCoordinateSystemToWorld()
        c.SetValue(*p)
        x, y = c.GetComputedDoubleDisplayValue(renderer)
        out.append((int(round(SIZE[1] - 1 - y)), int(round(x))))
    window.Finalize()
    return out


def direction(rgb):
    v = np.asarray(rgb, float)
    return v / max(np.linalg.norm(v), 1e-9)


def test_each_level_in_its_own_colour(phantom_levels):
    img, levels = phantom_levels
    kwargs = dict(mode="spine_color", mask=levels, view="anterior", size=SIZE, tf="ct-bone", zoom=1.6)
    coloured = sv.render_png(img, None, levels=1, **kwargs).astype(float)
    plain = sv.render_png(img, None, levels=0, **kwargs).astype(float)
    colours = level_colours(levels.names)
    names = [n for n in ["L1", "L2", "L3", "L4", "L5"]]
    where = screen_positions(img, [levels.centroids[n] for n in names])
    seen = []
    for name, (row, col) in zip(names, where):
        patch = coloured[row - 2 : row + 3, col - 2 : col + 3].reshape(-1, 3).mean(axis=0)
        base = plain[row - 2 : row + 3, col - 2 : col + 3].reshape(-1, 3).mean(axis=0)
        assert patch.max() > 40, (name, patch)  # the body is drawn there
        want = direction(colours[levels.value(name)])
        assert direction(patch) @ want > 0.97, (name, patch, want)
        # without levels the same pixels have the one spine colour (orange)
        assert direction(base) @ direction((1.0, 0.62, 0.25)) > 0.97, (name, base)
        seen.append(direction(patch))
    # neighbouring levels differ
    for a, b in zip(seen[:-1], seen[1:]):
        assert a @ b < 0.95


def test_names_are_written_beside_the_levels(phantom_levels):
    img, levels = phantom_levels
    kwargs = dict(
        mode="spine_color", mask=levels, levels=1, view="anterior", size=SIZE, tf="ct-bone", zoom=1.6
    )
    with_names = sv.render_png(img, None, labels=levels, **kwargs).astype(int)
    without = sv.render_png(img, None, **kwargs).astype(int)
    changed = np.abs(with_names - without).sum(axis=2) > 60
    ((row, col),) = screen_positions(img, [levels.centroids["L3"]])
    # the text is to the screen's right of L3's centre, on its row, not on the vertebra itself
    band = changed[row - 6 : row + 7]
    columns = np.flatnonzero(band.any(axis=0))
    assert columns.size > 10 and columns.min() > col + 10, (col, columns[:5])
    assert not changed[row - 2 : row + 3, col - 2 : col + 3].any()
    # one label per level: as many text rows as levels
    rows = np.flatnonzero(changed.any(axis=1))
    groups = np.split(rows, np.flatnonzero(np.diff(rows) > 2) + 1)
    assert len(groups) == len(levels.names), [g[[0, -1]] for g in groups]


@pytest.mark.parametrize("suffix", [".nii.gz", ".nrrd"])
def test_label_map_saved_with_its_names(phantom_levels, tmp_path, suffix):
    img, levels = phantom_levels
    path = levels.save(tmp_path / f"levels{suffix}")
    back = sv.read_image(path)
    nx, ny, nz = back.dimensions
    np.testing.assert_array_equal(np.asarray(back.active_scalars).reshape(nz, ny, nx), levels.array)
    np.testing.assert_allclose(back.origin, img.origin, atol=1e-4)
    table = (tmp_path / "levels.ctbl").read_text().splitlines()
    rows = {int(line.split()[0]): line.split()[1] for line in table if not line.startswith("#")}
    assert rows == {v: n for v, n in levels.names.items()}
    assert not list(tmp_path.glob("*.part"))


def test_label_map_as_dicom_seg_with_one_segment_per_level(tmp_path):
    pydicom = pytest.importorskip("pydicom")
    pytest.importorskip("highdicom")
    img, truth = spine_levels_phantom(spacing=(4.0, 4.0, 4.0))
    folder = sv.data.write_dicom_series(img, tmp_path / "ct")
    loaded = sv.read_dicom(folder)
    levels = sv.label_vertebrae(loaded)
    path = levels.save(tmp_path / "levels.dcm", source=folder)
    seg = pydicom.dcmread(path)
    labels = sorted(s.SegmentLabel for s in seg.SegmentSequence)
    assert labels == sorted(levels.names.values())


def test_segment_command_writes_the_levels(tmp_path, capsys):
    from spinevtk.cli import main

    img, truth = spine_levels_phantom(spacing=(4.0, 4.0, 4.0))
    sv.data.write_dicom_series(img, tmp_path / "exam")
    out = tmp_path / "levels.nrrd"
    assert main(["segment", str(tmp_path / "exam"), "-o", str(out), "--levels"]) == 0
    printed = capsys.readouterr().out
    expected = sv.label_vertebrae(sv.read_dicom(tmp_path / "exam"))
    assert f"wrote {out}: {', '.join(expected.label_names())}" in printed
    back = sv.read_image(out)
    np.testing.assert_array_equal(np.asarray(back.active_scalars), np.asarray(expected.image["level"]))
    assert "L3" in (tmp_path / "levels.ctbl").read_text()


def test_viewer_reads_out_the_level_under_the_mouse(phantom_levels):
    from spinevtk.viewer import Viewer
    from spinevtk.viewer.scene import describe_voxel

    img, levels = phantom_levels
    viewer = Viewer(img, mask=levels, mode="spine_color", view="anterior", window_size=SIZE, off_screen=True)
    try:
        assert viewer.volume.get("levels") == 1.0  # a level map: each vertebra in its colour
        voxel = viewer.probe(levels.centroids["L3"])
        assert voxel["level"] == "L3" and voxel["label"] == levels.value("L3")
        assert "L3" in describe_voxel(voxel)
        assert levels.name_at(levels.centroids["L3"]) == "L3"
        assert levels.name_at(np.asarray(levels.centroids["L3"]) + (0.0, -60.0, 0.0)) is None
        outside = viewer.probe(np.asarray(levels.centroids["L3"]) + (0.0, -60.0, 0.0))  # in front of the body
        assert outside["level"] is None and "label" not in describe_voxel(outside)
        # the pixel over L4's body: the readout names L4 (the first visible sample is L4's front)
        viewer.set_view("anterior", zoom=1.6)
        viewer.pixels()
        ((row, col),) = screen_positions(img, [levels.centroids["L4"]])
        read = viewer.readout_at(col, SIZE[1] - 1 - row)
        assert read is not None and read["level"] == "L4", read
        viewer.set(mode="phong")
        viewer.set(mode="spine_color")
        assert viewer.volume.get("levels") == 1.0
    finally:
        viewer.plotter.close()


def test_render_command_writes_the_level_names(tmp_path, capsys):
    from spinevtk.cli import main

    img, truth = spine_levels_phantom(spacing=(4.0, 4.0, 4.0))
    sv.data.write_dicom_series(img, tmp_path / "exam")
    plain, named = tmp_path / "plain.png", tmp_path / "named.png"
    common = ["render", str(tmp_path / "exam"), "--mode", "spine_color", "--size", "300x420"]
    assert main(common + ["-o", str(plain)]) == 0
    assert main(common + ["-o", str(named), "--levels"]) == 0
    import pyvista as pv

    a = np.asarray(pv.read(str(plain)).active_scalars, int)
    b = np.asarray(pv.read(str(named)).active_scalars, int)
    assert a.shape == b.shape
    # names and per-level colours change many pixels; the plain picture has only the one spine colour
    assert np.count_nonzero(np.abs(a - b).sum(axis=1) > 60) > 500
