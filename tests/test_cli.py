"""The spinevtk command: the series table, the demo, and one-line errors with a non-zero status."""

from __future__ import annotations

from spinevtk.cli import main
from spinevtk.data import write_dicom_series


def test_info_prints_the_series_table(tmp_path, small_phantom, capsys):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, localizer=True)
    assert main(["info", str(tmp_path), "--read"]) == 0
    out = capsys.readouterr().out
    assert "localizer (scout)" in out and "yes" in out
    assert "dimensions (96, 96, 12)" in out and "spacing    (1.5, 1.5, 3.0) mm" in out


def test_demo_reads_back_segments_and_renders_the_phantom(tmp_path, capsys):
    picture = tmp_path / "demo.png"
    assert main(["demo", "--size", "12x96x96", "--png", str(picture)]) == 0
    out = capsys.readouterr().out
    assert "largest HU difference to the phantom: 0; origin offset: 0 mm" in out
    assert "Dice 0.9" in out
    import pyvista as pv

    assert pv.read(picture).dimensions[:2] == (800, 800)


def test_bad_input_is_one_line_and_status_2(tmp_path, capsys):
    assert main(["info", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"spinevtk: error: {tmp_path / 'missing'}: no such file or folder"]
    assert main(["demo", "--size", "big"]) == 2


def test_make_phantom_dicom_script_writes_a_readable_hard_series(tmp_path):
    import importlib.util
    from pathlib import Path

    import spinevtk as sv

    script = Path(__file__).resolve().parents[1] / "data_scripts" / "make_phantom_dicom.py"
    spec = importlib.util.spec_from_file_location("make_phantom_dicom", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main([str(tmp_path), "--size", "8x48x48", "--tilt", "10", "--shuffle", "--capture"]) == 0
    series = sv.list_series(tmp_path, progress=False)
    volume = next(s for s in series if s.is_volume)
    assert volume.n_images == 8 and abs(volume.tilt_degrees - 10) < 0.01
    assert module.main([str(tmp_path), "--size", "8x4x48"]) == 2  # too small: a message, not a traceback


def test_view_without_a_display_says_so(monkeypatch, capsys):
    import sys

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        return
    assert main(["view"]) == 2
    assert "needs a display" in capsys.readouterr().err


def test_render_takes_the_series_from_the_table(tmp_path, small_phantom, capsys):
    import pytest
    import pyvista as pv

    import spinevtk as sv

    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "exam", localizer=True)
    table = sv.list_series(tmp_path / "exam", progress=False)
    volume = next(i for i, s in enumerate(table) if s.is_volume)
    localizer = next(i for i, s in enumerate(table) if not s.is_volume)
    picture = tmp_path / "series.png"
    assert (
        main(
            ["render", str(tmp_path / "exam"), "--series", str(volume), "-o", str(picture), "--size", "64x48"]
        )
        == 0
    )
    assert pv.read(picture).dimensions[:2] == (64, 48)
    assert (
        main(["render", str(tmp_path / "exam"), "--series", str(localizer), "-o", str(tmp_path / "no.png")])
        == 2
    )
    assert "is not a volume: localizer" in capsys.readouterr().err
    assert not (tmp_path / "no.png").exists()
    assert main(["info", str(tmp_path / "exam"), "--read", "--series", table[volume].series_uid]) == 0
    assert "(as requested)" in capsys.readouterr().out
    with pytest.raises(sv.ParameterError, match="needs a DICOM path"):
        sv.viewer.load_image(None, series=1)


def test_bad_render_and_bench_arguments_are_one_line_errors(tmp_path, capsys):
    cases = [
        (["bench", "--frames", "0", "--out", str(tmp_path / "r")], "--frames must be at least 1"),
        (["bench", "--window", "0", "--out", str(tmp_path / "r")], "--window must be 16..8192"),
        (["render", "-o", str(tmp_path)], "is a folder; -o takes the PNG file"),
        (["render", "-o", str(tmp_path / "x.png"), "--size", "100000x100000"], "each side 16..8192"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], argv
    assert not (tmp_path / "r").exists() and not (tmp_path / "x.png").exists()


def _command_line(*argv):
    """The installed ``spinevtk`` script beside this interpreter, else ``python -m spinevtk.cli``."""
    import sys
    from pathlib import Path

    script = Path(sys.executable).with_name("spinevtk")
    return [str(script)] if script.exists() else [sys.executable, "-m", "spinevtk.cli"]


def test_render_without_a_display_prints_nothing_but_its_own_line(tmp_path, small_phantom):
    """No "bad X server connection" from VTK: off-screen goes straight to EGL, VTK's log stays quiet."""
    import os
    import subprocess

    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "exam")
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW")
    }
    picture = tmp_path / "out.png"
    done = subprocess.run(
        _command_line() + ["render", str(tmp_path / "exam"), "-o", str(picture), "--size", "64x64"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout
    assert done.stdout == f"wrote {picture} (phong, 64x64)\n"
    assert picture.stat().st_size > 0


def test_vtk_messages_go_to_logging_and_reach_stderr_only_with_debug(capfd):
    import logging

    from vtkmodules.vtkIOImage import vtkPNGReader

    from spinevtk.render.vtk_output import LOGGER, route_vtk_messages

    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    keep = Keep()
    LOGGER.addHandler(keep)
    try:
        route_vtk_messages(debug=False)
        reader = vtkPNGReader()
        reader.SetFileName("/nonexistent/spinevtk.png")
        reader.Update()
        assert any(r.levelno == logging.ERROR and "spinevtk.png" in r.getMessage() for r in records)
        assert "spinevtk.png" not in capfd.readouterr().err
        route_vtk_messages(debug=True)
        reader.Modified()
        reader.Update()
        assert "vtk: ERROR:" in capfd.readouterr().err
    finally:
        LOGGER.removeHandler(keep)
        route_vtk_messages(debug=False)


def _lps_bounds(image):
    """(min, max) LPS mm of the image's voxel boxes (centres +- half a voxel), direction included."""
    import numpy as np

    nx, ny, nz = image.dimensions
    corners = np.array(
        [[i, j, k] for i in (-0.5, nx - 0.5) for j in (-0.5, ny - 0.5) for k in (-0.5, nz - 0.5)]
    )
    world = np.asarray(image.origin) + (corners * image.spacing) @ np.asarray(image.direction_matrix).T
    return world.min(axis=0), world.max(axis=0)


def test_segment_writes_the_mask_and_its_surface_in_patient_mm(tmp_path, small_phantom, capsys):
    import numpy as np
    import pyvista as pv

    import spinevtk as sv

    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "exam", localizer=True, shuffle_names=True)
    out, mesh = tmp_path / "out" / "spine.nii.gz", tmp_path / "out" / "spine.stl"
    assert main(["segment", str(tmp_path / "exam"), "-o", str(out), "--mesh", str(mesh)]) == 0
    printed = capsys.readouterr().out
    ct = sv.read_dicom(tmp_path / "exam")
    expected = sv.segment_spine(ct)
    assert f"{expected.voxels} voxels (spine method" in printed and expected.voxels > 1000
    mask = sv.read_image(out)
    np.testing.assert_array_equal(mask.active_scalars, expected.mask.active_scalars)
    np.testing.assert_allclose(mask.origin, ct.origin, atol=1e-4)
    np.testing.assert_allclose(mask.spacing, ct.spacing, atol=1e-4)
    surface = pv.read(mesh)
    assert surface.n_cells > 100
    low, high = _lps_bounds(ct)
    bounds = np.asarray(surface.bounds).reshape(3, 2)
    assert np.all(bounds[:, 0] >= low - 1e-3) and np.all(bounds[:, 1] <= high + 1e-3)
    # the surface sits on the mask's voxels in patient mm (not in voxel indices): same centre
    nx, ny, nz = ct.dimensions
    k, j, i = np.nonzero(expected.array)
    centre = (
        np.asarray(ct.origin)
        + (np.column_stack([i, j, k]).mean(axis=0) * ct.spacing) @ np.asarray(ct.direction_matrix).T
    )
    assert np.abs(np.asarray(surface.center) - centre).max() < 2 * max(ct.spacing)
    # a DICOM SEG from the same command references the series it read
    seg_path = tmp_path / "out" / "spine.dcm"
    assert main(["segment", str(tmp_path / "exam"), "-o", str(seg_path), "--method", "bone"]) == 0
    import highdicom as hd

    dcm = hd.seg.segread(seg_path)
    assert dcm.ReferencedSeriesSequence[0].SeriesInstanceUID == sv.get_metadata(ct)["SeriesInstanceUID"]


def test_segment_bad_outputs_are_one_line_errors(tmp_path, small_phantom, capsys):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "exam")
    import spinevtk as sv

    sv.write_image(image, tmp_path / "ct.nii.gz")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    exam = str(tmp_path / "exam")
    cases = [
        (["segment", exam, "-o", str(tmp_path / "m.png")], "m.png: unknown image file extension"),
        (
            ["segment", exam, "-o", str(tmp_path / "m.nrrd"), "--mesh", str(tmp_path / "m.xyz")],
            "m.xyz: unknown mesh file extension",
        ),
        (["segment", exam, "-o", str(blocker / "m.nii.gz"), "--method", "bone"], "m.nii.gz: cannot write"),
        (["segment", exam, "-o", str(tmp_path / "m.nrrd"), "--method", "magic"], "method must be one of"),
        (["segment", str(tmp_path / "ct.nii.gz"), "-o", str(tmp_path / "m.dcm")], "needs DICOM input"),
        (["segment", str(tmp_path / "missing.nii"), "-o", str(tmp_path / "m.nrrd")], "no such file"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ct.nii.gz", "exam", "file"]
