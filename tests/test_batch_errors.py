"""spinevtk batch: which errors pass and which are reported, the settings the workers get, and
what a rerun redoes (issue 29). The error paths run process_study and find_studies in this
process; the settings and the rerun run on a one-worker Dask LocalCluster (separate processes,
so the settings cross a pickle as in production)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pydicom
import pytest
from conftest import local_cluster

import spinevtk as sv
import spinevtk.batch as batch
from spinevtk.errors import DicomError
from spinevtk.render.offscreen import render_png

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")


def _job(key="1.2.826.0.1.29"):
    return batch.StudyJob(key=key, source="/nowhere", study_uid=key, files=["/nowhere/a.dcm"])


def _settings():
    return batch._settings(("left",), (32, 32), "phong", "spine", None, None)


def _leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.endswith(".part"))


# process_study: one study's failure is its record ----------------------------------------------


def test_a_spinevtk_error_is_the_records_first_line_without_a_traceback(tmp_path, monkeypatch):
    def fails(job, work, settings):
        (work / "half.png").write_bytes(b"x")  # something written before the failure
        raise DicomError("no series is a volume\nsecond line")

    monkeypatch.setattr(batch, "_process", fails)
    record = batch.process_study(_job(), tmp_path, _settings())
    assert record["status"] == "error" and record["error"] == "no series is a volume"
    assert "traceback" not in record and record["seconds"]["total"] >= 0
    assert _leftovers(tmp_path) == [] and not (tmp_path / _job().key).exists()


def test_another_exception_is_reported_by_its_type_with_a_traceback(tmp_path, monkeypatch):
    def fails(job, work, settings):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(batch, "_process", fails)
    record = batch.process_study(_job(), tmp_path, _settings())
    assert record["error"] == "ZeroDivisionError: division by zero"
    assert "ZeroDivisionError" in record["traceback"] and _leftovers(tmp_path) == []


def test_an_interrupt_is_not_a_studys_failure(tmp_path, monkeypatch):
    def interrupted(job, work, settings):
        raise KeyboardInterrupt

    monkeypatch.setattr(batch, "_process", interrupted)
    with pytest.raises(KeyboardInterrupt):
        batch.process_study(_job(), tmp_path, _settings())


def _quick(job, work, settings):
    (work / "left.png").write_bytes(b"png")
    return {"mask_voxels": 7, "seconds": {"read": 0.0}}


def test_a_study_another_attempt_finished_first_is_ok_and_leaves_nothing_behind(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "_process", _quick)
    done = tmp_path / _job().key
    done.mkdir()
    (done / batch.METRICS).write_text(json.dumps({"study": _job().key, "mask_voxels": 5}))
    record = batch.process_study(_job(), tmp_path, _settings())
    assert record["status"] == "ok" and record["mask_voxels"] == 7
    assert json.loads((done / batch.METRICS).read_text())["mask_voxels"] == 5  # the first attempt's stays
    assert _leftovers(tmp_path) == []


def test_a_study_folder_in_the_way_without_metrics_is_an_error(tmp_path, monkeypatch):
    """A folder named like the study but incomplete (no metrics.json) cannot be replaced: the
    rename's error is the study's record, not a silent success."""
    monkeypatch.setattr(batch, "_process", _quick)
    blocking = tmp_path / _job().key
    blocking.mkdir()
    (blocking / "other.txt").write_text("not ours")
    record = batch.process_study(_job(), tmp_path, _settings())
    assert record["status"] == "error" and record["error"].startswith("OSError: "), record["error"]
    assert "Directory not empty" in record["error"] or "File exists" in record["error"], record["error"]
    assert _leftovers(tmp_path) == [] and (blocking / "other.txt").exists()


def test_a_complete_study_is_renamed_into_place_with_its_metrics(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "_process", _quick)
    record = batch.process_study(_job(), tmp_path, _settings())
    metrics = json.loads((tmp_path / _job().key / batch.METRICS).read_text())
    assert record["status"] == "ok" and metrics["status"] == "ok" and metrics["mask_voxels"] == 7
    assert (tmp_path / _job().key / "left.png").read_bytes() == b"png" and _leftovers(tmp_path) == []


# find_studies and the manifest -------------------------------------------------------------------


def test_a_source_without_a_study_is_recorded_or_raised_and_a_bug_is_never_swallowed(tmp_path, monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("no DICOM here")
    failures = []
    assert batch.find_studies([empty], progress=False, failures=failures) == []
    assert len(failures) == 1 and failures[0]["status"] == "error" and failures[0]["kind"] == "source"
    assert failures[0]["error"] == f"{empty}: no DICOM study found: 1 file(s) not DICOM"
    with pytest.raises(sv.SpinevtkError, match="no DICOM study found"):
        batch.find_studies([empty], progress=False)

    def buggy(*args):
        raise AttributeError("a bug, not a bad source")

    monkeypatch.setattr(batch, "_studies_of", buggy)
    with pytest.raises(AttributeError):
        batch.find_studies([empty], progress=False, failures=[])


def test_a_torn_manifest_line_is_skipped_and_the_last_record_of_a_study_wins(tmp_path):
    lines = [
        json.dumps({"study": "1.2.3", "status": "error", "error": "first try"}),
        '{"study": "1.2.4", "sta',  # a torn line
        json.dumps({"study": "1.2.3", "status": "ok"}),
    ]
    (tmp_path / batch.MANIFEST).write_text("\n".join(lines) + "\n")
    assert batch.read_manifest(tmp_path) == {"1.2.3": {"study": "1.2.3", "status": "ok"}}


# on a cluster: the settings and the rerun --------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    yield from local_cluster(1)


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """Three studies of 8 slices of 64 x 64 (6 mm pixels) under one folder; the third truncated."""
    root = tmp_path_factory.mktemp("studies")
    image, _ = sv.data.spine_phantom(shape=(8, 64, 64), seed=0, spacing=(6.0, 6.0, 5.0))
    uids = []
    for n in range(3):
        files = sv.data.write_dicom_series(image, root / "src" / f"study{n}", seed=29000 + n)
        uids.append(str(pydicom.dcmread(files[0], stop_before_pixels=True).StudyInstanceUID))
    return root, uids


def test_the_workers_render_and_segment_with_the_settings_given(tmp_path, cluster, studies):
    root, uids = studies
    out = tmp_path / "out"
    result = batch.run_batch(
        [root / "src" / "study0"],
        out,
        scheduler=cluster.scheduler_address,
        views=("left", "posterior"),
        size=(40, 28),
        mode="mip",
        method="bone",
        progress=False,
    )
    assert [r["status"] for r in result.records] == ["ok"], result.table()
    record = json.loads((out / uids[0] / batch.METRICS).read_text())
    assert record["views"] == ["left", "posterior"]
    seconds = record["seconds"]
    steps = [seconds[k] for k in ("read", "segment", "render", "write")]
    assert all(0.0 <= s <= seconds["total"] for s in steps) and sum(steps) <= seconds["total"] + 1e-6
    assert 0.0 < seconds["cpu"] <= seconds["total"] * (os.cpu_count() or 1)  # the worker process's CPU time
    assert "1 done, 0 failed, 0 skipped" in result.table()
    image = sv.read_dicom(root / "src" / "study0", progress=False)
    assert record["mask_voxels"] == sv.segment_spine(image, method="bone").voxels
    assert record["mask_voxels"] != sv.segment_spine(image, method="spine").voxels  # the method shows
    mask = sv.segment_spine(image, method="bone").mask
    for view in ("left", "posterior"):
        worker = _png(out / uids[0] / f"{view}.png")
        assert worker.shape == (28, 40, 3)
        here = render_png(image, tmp_path / f"{view}.png", mode="mip", mask=mask, view=view, size=(40, 28))
        phong = render_png(
            image, tmp_path / f"p{view}.png", mode="phong", mask=mask, view=view, size=(40, 28)
        )
        assert np.abs(worker.astype(int) - here.astype(int)).max() <= 2
        assert np.abs(worker.astype(int) - phong.astype(int)).max() > 20


def _png(path) -> np.ndarray:
    """RGB (rows from the top, as render_png returns them) of a PNG file."""
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    width, height, _ = reader.GetOutput().GetDimensions()
    pixels = vtk_to_numpy(reader.GetOutput().GetPointData().GetScalars()).reshape(height, width, -1)
    return pixels[::-1, :, :3]


def test_a_rerun_redoes_exactly_the_study_that_changed(tmp_path, cluster, studies):
    """Run 1: study 2 is truncated (an error), 0 and 1 done. Then study 2 is repaired and study 0
    moved to another folder: the rerun redoes study 2 alone; 0 and 1 are known by their
    StudyInstanceUID and skipped, their results untouched."""
    root, uids = studies
    src = tmp_path / "src"
    shutil.copytree(root / "src", src)
    last = sorted((src / "study2").iterdir())[-1]
    whole = last.read_bytes()
    last.write_bytes(whole[:-3000])
    out = tmp_path / "out"
    first = batch.run_batch(
        [src], out, scheduler=cluster.scheduler_address, views=("left",), size=(32, 32), progress=False
    )
    status = {r["study"]: r["status"] for r in first.records}
    assert status == {uids[0]: "ok", uids[1]: "ok", uids[2]: "error"}, first.table()
    before = {uid: os.stat(out / uid / batch.METRICS).st_mtime_ns for uid in uids[:2]}

    last.write_bytes(whole)  # study 2 repaired
    (src / "moved").mkdir()
    shutil.move(src / "study0", src / "moved" / "study0")  # study 0 elsewhere, same UID
    again = batch.run_batch(
        [src], out, scheduler=cluster.scheduler_address, views=("left",), size=(32, 32), progress=False
    )
    status = {r["study"]: r["status"] for r in again.records}
    assert status == {uids[0]: "skipped", uids[1]: "skipped", uids[2]: "ok"}, again.table()
    assert {uid: os.stat(out / uid / batch.METRICS).st_mtime_ns for uid in uids[:2]} == before
    manifest = batch.read_manifest(out)
    assert manifest[uids[2]]["status"] == "ok" and manifest[uids[0]]["status"] == "ok"
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(uids)

    # done means metrics.json in the study's folder, not the folder alone: an empty one is redone
    shutil.rmtree(out / uids[1])
    (out / uids[1]).mkdir()
    third = batch.run_batch(
        [src], out, scheduler=cluster.scheduler_address, views=("left",), size=(32, 32), progress=False
    )
    status = {r["study"]: r["status"] for r in third.records}
    assert status == {uids[0]: "skipped", uids[1]: "ok", uids[2]: "skipped"}, third.table()
    assert (out / uids[1] / batch.METRICS).exists() and (out / uids[1] / "left.png").exists()
