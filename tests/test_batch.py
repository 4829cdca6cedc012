"""spinevtk batch on a real Dask LocalCluster: many tiny studies, broken ones, a killed worker, reruns.

The studies are 8 slices of 64 x 64 (a whole phantom body at 6 mm pixels) rendered at 48 x 48,
so that 200 of them run in CI on 2 cores.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import dask_missing, local_cluster, skip_unless_available

import spinevtk as sv

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

SMALL = dict(views=("anterior",), size=(48, 48), progress=False)
BROKEN = {  # how a study is broken -> what its error must say
    "truncated": "truncated",
    "gap": "slices in a row",
    "no geometry": "no series is a volume",
}


@pytest.fixture(scope="module")
def cluster():
    yield from local_cluster(2)


@pytest.fixture(scope="module")
def phantom():
    return sv.data.spine_phantom(shape=(8, 64, 64), seed=0, spacing=(6.0, 6.0, 5.0))


def _write_study(image, folder: Path, seed: int, broken: str | None = None) -> Path:
    files = sv.data.write_dicom_series(
        image,
        folder,
        seed=seed,
        drop_slices=(2, 3, 4, 5) if broken == "gap" else (),
        no_geometry=range(8) if broken == "no geometry" else (),
    )
    if broken == "truncated":
        data = files[-1].read_bytes()
        files[-1].write_bytes(data[:-3000])
    return folder


def _study_uid(folder: Path) -> str:
    import pydicom

    return str(pydicom.dcmread(next(folder.iterdir()), stop_before_pixels=True).StudyInstanceUID)


def _write_studies(root: Path, image, count: int, n_broken: int) -> dict[str, str | None]:
    """``count`` studies under ``root``; returns {StudyInstanceUID: how it is broken, or None}."""
    kinds = list(BROKEN)
    studies = {}
    for n in range(count):
        broken = kinds[n % len(kinds)] if n < n_broken else None
        folder = _write_study(image, root / f"study{n:03d}", seed=20000 + n, broken=broken)
        studies[_study_uid(folder)] = broken
    return studies


def _manifest_lines(out: Path) -> list[dict]:
    path = out / "manifest.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def test_200_studies_10_broken_and_a_worker_killed_mid_run(tmp_path, cluster, phantom, robustness):
    from dask.distributed import Client

    image, _ = phantom
    studies = _write_studies(tmp_path / "src", image, 200, 10)
    assert len(studies) == 200
    out = tmp_path / "out"
    with Client(cluster) as client:
        pids_before = client.run(os.getpid)
    killed = {}

    def kill_a_worker_mid_run():
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and len(_manifest_lines(out)) < 40:
            time.sleep(0.02)
        victim = sorted(pids_before.values())[0]
        killed.update(pid=victim, after=len(_manifest_lines(out)))
        os.kill(victim, signal.SIGKILL)

    killer = threading.Thread(target=kill_a_worker_mid_run)
    killer.start()
    result = sv.batch.run_batch([tmp_path / "src"], out, scheduler=cluster.scheduler_address, **SMALL)
    killer.join()
    assert 40 <= killed["after"] < 200  # the worker died with studies still to do

    assert len(result.done) == 190 and len(result.errors) == 10 and not result.skipped
    for record in result.errors:
        assert BROKEN[studies[record["study"]]] in record["error"], record
    assert {r["study"] for r in result.done} == {uid for uid, broken in studies.items() if broken is None}
    assert killed["pid"] in {r["worker_pid"] for r in result.done}  # it had done studies before it died
    with Client(cluster) as client:
        assert len(client.run(os.getpid)) == 2  # the nanny started a new worker in its place
    manifest = _manifest_lines(out)
    assert sorted(r["study"] for r in manifest) == sorted(studies)
    assert {r["status"] for r in manifest if studies[r["study"]]} == {"error"}
    assert not list(out.glob(".*"))  # nothing half-written left by the killed worker
    for record in result.done:
        folder = out / record["study"]
        assert sorted(p.name for p in folder.iterdir()) == ["anterior.png", "mask.mha", "metrics.json"]
        assert record["voxels"] == 8 * 64 * 64 and record["mask_voxels"] > 0
        assert set(record["seconds"]) == {"read", "segment", "render", "write", "total", "cpu"}

    # the mask written by a worker is the one segment_spine makes here
    uid = result.done[0]["study"]
    folder = next(p for p in (tmp_path / "src").iterdir() if _study_uid(p) == uid)
    here = sv.segment_spine(sv.read_dicom(folder))
    written = sv.read_image(out / uid / "mask.mha")
    np.testing.assert_array_equal(np.asarray(written.active_scalars), np.asarray(here.mask.active_scalars))
    assert json.loads((out / uid / "metrics.json").read_text())["mask_voxels"] == here.voxels

    # a rerun redoes nothing that was done: the 190 are skipped untouched, the 10 tried again
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/*")}
    again = sv.batch.run_batch([tmp_path / "src"], out, scheduler=cluster.scheduler_address, **SMALL)
    assert (len(again.skipped), len(again.errors), len(again.done)) == (190, 10, 0)
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/*")} == before
    assert "0 done, 10 failed, 190 skipped" in again.table()
    robustness["batch workers killed mid-run"] += 1
    robustness["broken batch studies"] += 10


def test_an_interrupted_batch_resumes_where_it_stopped(tmp_path, cluster, phantom):
    """The batch process itself is killed; the rerun does exactly the studies it had not finished."""
    image, _ = phantom
    studies = _write_studies(tmp_path / "src", image, 40, 0)
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "spinevtk.cli",
        "batch",
        str(tmp_path / "src"),
        "--out",
        str(out),
        "--scheduler",
        cluster.scheduler_address,
        "--views",
        "anterior",
        "--size",
        "48x48",
    ]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(_manifest_lines(out)) < 10 and process.poll() is None:
        time.sleep(0.02)
    process.kill()
    process.communicate()
    finished = _settled(out)  # tasks already running on the cluster may still finish their folder
    assert 10 <= len(finished) < 40
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/*")}
    again = sv.batch.run_batch([tmp_path / "src"], out, scheduler=cluster.scheduler_address, **SMALL)
    assert {r["study"] for r in again.skipped} == finished
    assert {r["study"] for r in again.done} == set(studies) - finished and not again.errors
    assert all(p.stat().st_mtime_ns == mtime for p, mtime in before.items())


def _settled(out: Path, quiet_s: float = 1.0, timeout_s: float = 60.0) -> set[str]:
    """The finished studies once no study folder is being written and none has appeared for ``quiet_s``."""
    deadline = time.monotonic() + timeout_s
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        finished = {p.name for p in out.iterdir() if (p / "metrics.json").exists()}
        if finished != last or list(out.glob(".*.part")):
            last, since = finished, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return finished
        time.sleep(0.05)
    raise AssertionError(f"studies still being written into {out} after {timeout_s} s")


def test_batch_from_dicomweb_stores_the_views_back(tmp_path, phantom):
    from spinevtk.pacs.orthanc import OrthancServer, orthanc_missing

    skip_unless_available(orthanc_missing() or dask_missing())
    import pydicom

    image, _ = phantom
    with OrthancServer() as pacs:
        uids = []
        for n in range(3):
            folder = _write_study(image, tmp_path / f"s{n}", seed=30000 + n)
            pacs.upload(sorted(folder.iterdir()))
            uids.append(_study_uid(folder))
        result = sv.batch.run_batch(
            [pacs.dicomweb_url],
            tmp_path / "out",
            views=("anterior", "left"),
            size=(48, 48),
            workers=1,
            store=pacs.dicomweb_url,
            cache_dir=tmp_path / "cache",
            progress=False,
        )
        assert sorted(r["study"] for r in result.done) == sorted(uids) and not result.errors
        # the LocalCluster run_batch started: its scheduler and worker on 127.0.0.1 only
        assert result.scheduler.startswith("tcp://127.0.0.1:") and result.workers == 1
        assert [a.split(":")[1] for a in result.worker_addresses] == ["//127.0.0.1"]
        server = sv.pacs.DicomwebServer(pacs.dicomweb_url, cache_dir=tmp_path / "cache2")
        for record in result.done:
            assert record["seconds"]["store"] > 0
            series = server.series(record["study"])
            stored = [s for s in series if s["SeriesInstanceUID"] == record["stored"]["SeriesInstanceUID"]]
            assert len(series) == 2 and stored[0]["NumberOfSeriesRelatedInstances"] == 2
            for name in server.fetch(record["study"], stored[0]["SeriesInstanceUID"]):
                ds = pydicom.dcmread(name)
                view = ds.ImageComments.split(", ")[1].split()[0]
                assert ds.StudyInstanceUID == record["study"] and ds.PatientID == record["PatientID"]
                np.testing.assert_array_equal(
                    ds.pixel_array, _read_png(tmp_path / "out" / record["study"] / f"{view}.png")
                )


def _read_png(path: Path) -> np.ndarray:
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGReader

    reader = vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    width, height, _ = data.GetDimensions()
    return vtk_to_numpy(data.GetPointData().GetScalars()).reshape(height, width, -1)[::-1]


def test_cli_batch_reports_a_failing_study_and_goes_on(tmp_path, phantom):
    skip_unless_available(dask_missing())
    image, _ = phantom
    _write_study(image, tmp_path / "src" / "good", seed=40000)
    _write_study(image, tmp_path / "src" / "bad", seed=40001, broken="no geometry")
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "spinevtk.cli",
            "batch",
            str(tmp_path / "src"),
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "1",
            "--views",
            "left",
            "--size",
            "32x32",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 1, run.stderr
    assert "1 done, 1 failed, 0 skipped" in run.stdout and "no series is a volume" in run.stdout
    assert (tmp_path / "out" / _study_uid(tmp_path / "src" / "good") / "left.png").exists()


def test_bad_views_fail_before_any_work(tmp_path):
    skip_unless_available(dask_missing())
    with pytest.raises(sv.ParameterError, match="views"):
        sv.batch.run_batch([tmp_path], tmp_path / "out", views=("front",))
    assert not (tmp_path / "out").exists()


def _batch_cli(sources, out: Path, scheduler: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "spinevtk.cli", "batch", *map(str, sources), "--out", str(out)]
    command += ["--scheduler", scheduler, "--views", "anterior", "--size", "32x32"]
    return subprocess.run(command, capture_output=True, text=True, timeout=300)


def test_every_source_is_done_failed_or_skipped_and_a_rerun_retries_the_failed(
    tmp_path, cluster, phantom, robustness
):
    image, _ = phantom
    good = [_write_study(image, tmp_path / f"good{n}", seed=50000 + n) for n in range(2)]
    broken = tmp_path / "broken"
    broken.mkdir()
    for n in range(3):  # DICOM by their preamble, nothing readable after it
        (broken / f"x{n}.dcm").write_bytes(b"\0" * 128 + b"DICM" + b"\xff" * 40)
    missing = tmp_path / "nothing-here"
    out = tmp_path / "out"
    run = _batch_cli([*good, broken, missing], out, cluster.scheduler_address)
    assert run.returncode == 1, run.stderr
    assert "2 done, 2 failed, 0 skipped" in run.stdout
    lines = {line.split(": ", 1)[0]: line for line in run.stdout.splitlines() if line.startswith("source ")}
    assert lines[f"source {broken}"].startswith(
        f"source {broken}: failed: {broken}: no DICOM study found: 3 file(s) unreadable (first: x0.dcm: "
    )
    assert lines[f"source {missing}"] == f"source {missing}: failed: {missing}: no such file or folder"
    for folder in good:
        assert lines[f"source {folder}"] == f"source {folder}: 1 study: 1 done, 0 failed, 0 skipped"
    manifest = {r["source"]: r for r in _manifest_lines(out)}
    assert manifest[str(broken)]["status"] == "error" and manifest[str(broken)]["kind"] == "source"
    assert "3 file(s) unreadable" in manifest[str(broken)]["error"]
    assert manifest[str(missing)]["status"] == "error"
    assert {manifest[str(folder)]["status"] for folder in good} == {"ok"}

    # the broken folder mended: the rerun does it, skips the two done, and still says the missing one
    for path in broken.iterdir():
        path.unlink()
    _write_study(image, broken, seed=50009)
    again = _batch_cli([*good, broken, missing], out, cluster.scheduler_address)
    assert again.returncode == 1 and "1 done, 1 failed, 2 skipped" in again.stdout, again.stdout
    assert f"source {broken}: 1 study: 1 done, 0 failed, 0 skipped" in again.stdout
    manifest = _manifest_lines(out)
    assert len(manifest) == 4 and sum(r.get("kind") == "source" for r in manifest) == 1
    assert {r["status"] for r in manifest if r["source"] == str(broken)} == {"ok"}
    last = _batch_cli([*good, broken], out, cluster.scheduler_address)
    assert last.returncode == 0 and "0 done, 0 failed, 3 skipped" in last.stdout, last.stdout
    robustness["batch sources without a study"] += 2
