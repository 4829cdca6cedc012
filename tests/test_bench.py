"""spinevtk bench: one small run, and the figures it reports are the ones that could be wrong."""

from __future__ import annotations

import json

import pytest

from spinevtk.bench.report import run
from spinevtk.cli import main


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    figures = run(None, (12, 96, 96), out, frames=1, window=64, quick=True, progress=False)
    return out, figures


def test_report_files_and_json_agree(report):
    out, figures = report
    assert {p.name for p in out.iterdir()} >= {
        "report.md",
        "figures.json",
        "resampling.png",
        "segmentation.png",
    }
    assert json.loads((out / "figures.json").read_text())["table_i"] == pytest.approx(figures["table_i"])
    text = (out / "report.md").read_text()
    assert "The paper's Table I beside spinevtk" in text and "| volume loading | 0.25 s |" in text


def test_peers_read_the_same_values_and_masks(report):
    _, figures = report
    readers = figures["load"]["readers"]
    assert set(readers) >= {"spinevtk.read_dicom", "plain pydicom loop"}
    assert all(r["max_hu_difference"] == 0 for r in readers.values())
    methods = {m["method"]: m for m in figures["segmentation"]["methods"]}
    assert methods["paper"]["same"] and methods["bone"]["same"]  # identical to their plain pipelines
    assert methods["spine"]["same"] is None and methods["spine"]["peer"] == "plain paper pipeline"
    assert methods["spine"]["ref"] == methods["paper"]["ref"]
    bone = next(m for m in figures["segmentation"]["methods"] if m["method"] == "bone")
    assert bone["dice"] > 0.9


def test_resampling_errors_rank_as_they_should(report):
    _, figures = report
    rows = {(r["case"], r["reader"]): r for r in figures["resampling"]}
    assert rows[("tilt", "spinevtk shear (raw grid)")]["rms_hu"] < 1e-6  # the raw grid: exact
    ignored = rows[("tilt", "orthogonal grid, tilt ignored")]["rms_hu"]
    assert ignored > 3 * rows[("tilt", "spinevtk resample")]["rms_hu"]
    assert rows[("irregular", "spinevtk resample")]["rms_hu"] < 1


def test_render_peers_draw_the_same_picture(report):
    _, figures = report
    peers = figures["render"]["peers"]
    assert peers["spinevtk phong, skip=auto"]["psnr_vs_stock_db"] > 40
    assert peers["spinevtk phong, skip=auto"]["psnr_vs_stock_db"] == pytest.approx(
        peers["spinevtk phong, skip=off"]["psnr_vs_stock_db"]
    )
    assert set(figures["render"]["modes"]) >= {"phong", "toon", "pbr", "mip"}
    assert figures["render"]["memory"]["peak_mb"] > figures["render"]["memory"]["baseline_mb"]


def test_readme_section_is_replaced(report, tmp_path):
    out, _ = report
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- bench:start -->\nstale figures\n<!-- bench:end -->\noutro\n")
    from spinevtk.cli import _update_readme

    _update_readme(readme, out)
    text = readme.read_text()
    assert text.startswith("intro\n<!-- bench:start -->\n") and text.endswith("<!-- bench:end -->\noutro\n")
    assert "stale figures" not in text and "### The paper's Table I" in text
    assert f"]({out.as_posix()}/segmentation.png)" in text
    readme.write_text("no markers")
    assert (
        main(
            [
                "bench",
                "--size",
                "4x32x32",
                "--quick",
                "--quiet",
                "--frames",
                "1",
                "--window",
                "32",
                "--out",
                str(tmp_path / "r"),
                "--readme",
                str(readme),
            ]
        )
        == 2
    )


def test_viewer_interaction_is_measured(report):
    _, figures = report
    v = figures["viewer"]
    # PSNR over the drawn pixels only (no longer padded by the background): at this 64-pixel
    # window the moving frame had 16 x 16 rays at the fixed sampling 4, 12.6 dB (23.9 dB at 128
    # pixels); a black frame scores 5.3 dB. How close the moving frame is at full size is the
    # README's 800-pixel figure. The moving sampling is held to a frame rate (viewer/detail.py):
    # a window this small reaches it with more rays than 16 x 16, so the moving frames are either
    # faster than the still ones or already at the target rate.
    from spinevtk.viewer.detail import INTERACTIVE_FPS

    assert v["interactive_fps"] > v["still_fps"] or v["interactive_fps"] >= INTERACTIVE_FPS
    assert v["psnr_interactive_vs_still_db"] > 10


def test_the_load_peers_read_only_the_chosen_series_of_a_real_folder(tmp_path, small_phantom):
    """A localizer and a secondary capture beside the series used to break the peers, which
    read whole folders (``spinevtk bench PATH`` crashed on an ordinary exam)."""
    import numpy as np

    from spinevtk.bench import load
    from spinevtk.data import write_dicom_series

    image, _ = small_phantom
    write_dicom_series(image, tmp_path / "exam", localizer=True, secondary_capture=True, shuffle_names=True)
    files = load.series_files(tmp_path / "exam")
    assert len(files) == image.dimensions[2]
    figures = load.measure(tmp_path / "exam", runs=1)
    assert figures["shape"] == [12, 96, 96]
    assert all(f["max_hu_difference"] == 0 for f in figures["readers"].values())
    nx, ny, nz = image.dimensions
    expected = np.clip(np.asarray(image.active_scalars).reshape(nz, ny, nx), -1024, 3071)
    assert np.array_equal(load.read_pydicom_loop(files), expected)  # slice order kept
