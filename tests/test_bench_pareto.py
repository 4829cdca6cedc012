"""Speed against error on one converged reference, the Pareto fronts and the goal read off them,
and the cost-as-volumes-grow child: figures checked against values worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

import spinevtk as sv
from spinevtk.bench import pareto, scaling


def _point(renderer, fps, psnr, step=1.0, **extra):
    return {
        "renderer": renderer,
        "fps": fps,
        "psnr_db": psnr,
        "step": step,
        "image_sample_distance": 1.0,
        "preintegrate": False,
        "skip": "auto",
        **extra,
    }


def test_pareto_front_keeps_only_points_nothing_beats_on_both_axes():
    points = [
        _point("a", 10, 30),
        _point("a", 5, 35),
        _point("a", 4, 33),
        _point("a", 20, 20),
        _point("a", 1, 40),
        _point("a", 20, 25),
    ]
    front = pareto.pareto_front(points)
    assert [(p["fps"], p["psnr_db"]) for p in front] == [(20, 25), (10, 30), (5, 35), (1, 40)]


def test_goal_takes_the_fastest_spinevtk_setting_at_least_as_close():
    points = [
        _point("VTK GPU mapper (stock)", 2.0, 34.0, step=0.5),
        _point("VTK GPU mapper (stock)", 0.5, 41.0),
        _point("spinevtk", 9.0, 33.9),
        _point("spinevtk", 6.0, 36.0),
        _point("spinevtk", 3.0, 38.0),
    ]
    rows = {r["peer_fps"]: r for r in pareto.goal(points)}
    assert rows[2.0]["spinevtk_fps"] == 6.0 and rows[2.0]["ratio"] == pytest.approx(
        3.0
    )  # 33.9 dB is not enough
    assert rows[0.5]["spinevtk"] is None and rows[0.5]["ratio"] is None  # nobody reaches 41 dB


def test_psnr_and_ssim_count_only_the_drawn_pixels():
    a = np.zeros((64, 64, 3))
    a[16:48, 16:48] = 100.0
    b = a.copy()
    b[16:48, 16:48] += 10.0
    assert pareto.psnr_drawn(a, b) == pytest.approx(
        10 * np.log10(255.0**2 / 100.0)
    )  # 28.13, background left out
    assert pareto.psnr_drawn(a, a) == float("inf") and pareto.ssim_drawn(a, a) == pytest.approx(1.0)
    noisy = a + np.random.default_rng(0).normal(0, 20, a.shape) * (a > 0)
    assert pareto.ssim_drawn(a, noisy) < 0.9


@pytest.fixture(scope="module")
def quick_scene():
    image, _ = sv.data.spine_phantom(shape=(12, 96, 96), seed=3, spacing=(1.5, 1.5, 3.0))
    return pareto.measure(image, "small phantom", window=64, frames=1, full="quick", progress=False)


def test_the_reference_has_converged_and_finer_steps_come_closer(quick_scene):
    reference = quick_scene["reference"]
    assert reference["step_voxels"] == pareto.REFERENCE_STEP
    assert reference["psnr_of_twice_the_step_db"] > 40  # 0.1 voxel is already within 40 dB of 0.05
    ours = {(p["step"], p["preintegrate"]): p for p in quick_scene["points"] if p["renderer"] == "spinevtk"}
    assert ours[(0.25, False)]["psnr_db"] > ours[(2.0, False)]["psnr_db"] + 5
    assert ours[(0.25, False)]["ssim"] > ours[(2.0, False)]["ssim"]
    stock = next(p for p in quick_scene["points"] if p["renderer"] == "VTK GPU mapper (stock)")
    fixed = next(p for p in quick_scene["points"] if p["renderer"] == "VTK fixed-point CPU mapper")
    assert stock["psnr_db"] > fixed["psnr_db"] + 5  # the fixed-point mapper draws another picture
    assert {r["peer"] for r in quick_scene["goal"]} == {stock["renderer"], fixed["renderer"]}


def test_tables_mark_the_fronts(quick_scene):
    text = pareto.tables(quick_scene)
    assert "| spinevtk, step 0.25, 1/1 rays |" in text and "fastest spinevtk at least as close" in text
    assert text.count("| yes |") >= 3  # every renderer has a front of one point at least


def test_a_scaling_child_reports_rendering_memory_beyond_the_volume():
    row = scaling._child(40, "spinevtk", window=32, frames=1)
    assert "error" not in row, row
    # the int16 texture (20 MB) and the GL context's buffers at least, above the volume itself
    assert row["rise_mb"] >= 30
    assert row["first_frame_s"] >= row["frame_s"] > 0 and row["tf_change_s"] > 0


def test_ssim_of_a_few_drawn_pixels_uses_a_box_that_holds_its_window():
    a = np.zeros((32, 32, 3))
    a[10:12, 10:12] = 200.0
    b = a.copy()
    b[10, 10] = 100.0
    value = pareto.ssim_drawn(a, b)
    assert 0.0 < value < 1.0 and pareto.ssim_drawn(a, a) == pytest.approx(1.0)
    assert np.isnan(pareto.ssim_drawn(a[9:11, 9:11], b[9:11, 9:11]))  # no 3 x 3 window fits


def test_bench_refuses_bad_scaling_slice_counts_by_name(tmp_path, capsys):
    from spinevtk.cli import main

    for bad in ("40,x", "0,160"):
        assert main(["bench", "--quick", "--quiet", "--out", str(tmp_path / "r"), "--scaling", bad]) == 2
        assert "--scaling" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # refused before anything was written
