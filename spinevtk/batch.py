"""``run_batch``: read, segment and render many studies at once on a Dask cluster, resumably.

Each study becomes one task: read the volume (a folder's files or a DICOMweb study), segment the
spine, render the views off-screen in the worker process, write the mask and a metrics JSON, and
optionally store the views back into the study as Secondary Capture (STOW-RS). A study's results
are written into a temporary folder renamed to ``OUT/<StudyInstanceUID>`` at the end, so that
folder exists only when the study is complete; a rerun skips those and retries the failed ones.
``OUT/manifest.jsonl`` records every study's outcome (rewritten atomically after each one), and
every source given that yields no study (a folder of unreadable files, a server that is down) as
failed with the reason: no source asked for vanishes without a trace.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from ._files import atomic_path
from .errors import ParameterError, SpinevtkError

__all__ = [
    "run_batch",
    "find_studies",
    "source_failure",
    "process_study",
    "BatchResult",
    "StudyJob",
    "MANIFEST",
]

MANIFEST = "manifest.jsonl"
METRICS = "metrics.json"
DEFAULT_VIEWS = ("anterior", "left")


@dataclass
class StudyJob:
    """One study to process: where it is and, for folders, its files."""

    key: str  # the output folder's name: the StudyInstanceUID where there is one
    source: str  # the folder(s) or the DICOMweb root it was found in
    study_uid: str
    files: list[str] = field(default_factory=list)  # empty for DICOMweb studies
    patient_id: str = ""
    credentials: object = None  # a DICOMweb source's Credentials (their repr hides the secrets)


@dataclass
class BatchResult:
    """What :func:`run_batch` did: one record per study (``status`` ok, error or skipped)."""

    out: Path
    records: list[dict]
    workers: int
    seconds: float
    scheduler: str = ""  # the Dask scheduler's address
    worker_addresses: list[str] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)  # as given, each in the summary

    @property
    def done(self) -> list[dict]:
        return [r for r in self.records if r["status"] == "ok"]

    @property
    def errors(self) -> list[dict]:
        return [r for r in self.records if r["status"] == "error"]

    @property
    def skipped(self) -> list[dict]:
        return [r for r in self.records if r["status"] == "skipped"]

    @property
    def studies_per_minute(self) -> float:
        """Studies processed (ok or error, not skipped) per minute of wall time."""
        processed = len(self.done) + len(self.errors)
        return 60.0 * processed / self.seconds if self.seconds > 0 else 0.0

    def table(self) -> str:
        """The summary: one line per study, then the totals."""
        rows = [("study", "status", "seconds", "mask voxels", "warnings / error")]
        for r in self.records:
            detail = r.get("error") or "; ".join(r.get("warnings", []))[:100]
            seconds = f"{r['seconds']['total']:.2f}" if "seconds" in r else "-"
            rows.append((r["study"], r["status"], seconds, str(r.get("mask_voxels", "-")), detail))
        widths = [max(len(row[i]) for row in rows) for i in range(4)]
        lines = [
            "  ".join(cell.ljust(width) for cell, width in zip(row[:4], widths)) + "  " + row[4]
            for row in rows
        ]
        lines.append(
            f"{len(self.done)} done, {len(self.errors)} failed, {len(self.skipped)} skipped (done before); "
            f"{self.workers} workers, {self.seconds:.1f} s, {self.studies_per_minute:.1f} studies per minute"
        )
        for source in self.sources:
            lines.append(f"source {source}: {self._source_summary(source)}")
        return "\n".join(line.rstrip() for line in lines)

    def _source_summary(self, source: str) -> str:
        mine = [r for r in self.records if r.get("source") == source]
        failure = next((r for r in mine if r.get("kind") == "source"), None)
        if failure is not None:
            return f"failed: {failure['error']}"
        counts = {status: sum(r["status"] == status for r in mine) for status in ("ok", "error", "skipped")}
        return (
            f"{len(mine)} stud{'y' if len(mine) == 1 else 'ies'}: {counts['ok']} done, "
            f"{counts['error']} failed, {counts['skipped']} skipped"
        )


def find_studies(sources, cache_dir=None, progress=None, failures=None, **connection) -> list[StudyJob]:
    """Every study of ``sources``: folders (grouped by StudyInstanceUID) or DICOMweb roots (QIDO-RS).

    A study found in several folders is one job with the files of all of them.

    Parameters
    ----------
    sources : str, os.PathLike, DicomwebServer or a sequence of them
        Folders and DICOMweb roots.
    cache_dir : str or os.PathLike, optional
        Cache of DICOMweb instances.
    progress : bool or None
        A progress bar while reading headers.
    failures : list, optional
        Where a source that holds no study (or cannot be read) is appended as an error record
        (``status`` "error", ``kind`` "source", the reason). Without it the first such source raises.
    **connection
        ``auth``, ``token``, ``headers``, ``verify`` for DICOMweb roots
        (:class:`spinevtk.pacs.DicomwebServer`).

    Raises
    ------
    SpinevtkError
        Without ``failures``: a source that holds no study or cannot be read.
    """
    if isinstance(sources, (str, os.PathLike)) or hasattr(sources, "url"):
        sources = [sources]
    jobs: dict[str, StudyJob] = {}
    for source in sources:
        try:
            found = _studies_of(source, cache_dir, progress, connection)
        except SpinevtkError as exc:
            if failures is None:
                raise
            failures.append(source_failure(source, str(exc)))
            continue
        for job in found:
            known = jobs.setdefault(job.key, job)
            if known is not job:
                known.files.extend(job.files)
    for job in jobs.values():
        job.files = list(dict.fromkeys(job.files))  # a file listed under two sources once
    return [jobs[k] for k in sorted(jobs)]


def source_failure(source, reason: str) -> dict:
    """The record of a source given to the batch that yields no study: kept in the summary and the
    manifest, so that no source the user asked for vanishes without a trace."""
    from .io.dicomweb import public_name

    name = public_name(source)
    return {
        "study": name,
        "kind": "source",
        "source": name,
        "status": "error",
        "error": reason.splitlines()[0],
    }


def _studies_of(source, cache_dir, progress, connection) -> list[StudyJob]:
    from .errors import DicomError
    from .io.dicomweb import DicomwebServer, is_dicomweb_url
    from .io.series import list_series

    jobs: dict[str, StudyJob] = {}
    if is_dicomweb_url(source):
        server = (
            source
            if isinstance(source, DicomwebServer)
            else DicomwebServer(source, cache_dir=cache_dir, **connection)
        )
        for study in server.studies():
            uid = study["StudyInstanceUID"]
            patient = str(study.get("PatientID", ""))
            jobs.setdefault(
                uid, StudyJob(uid, server.url, uid, patient_id=patient, credentials=server.credentials)
            )
        if not jobs:
            raise DicomError("no DICOM study found: the server lists none", server.url)
        return list(jobs.values())
    series = list_series(source, progress=progress)
    for info in series:
        uid = info.study_uid or ""
        key = uid or "nostudy-" + hashlib.sha1(str(Path(source).resolve()).encode()).hexdigest()[:12]
        job = jobs.setdefault(key, StudyJob(key, str(source), uid, patient_id=info.patient_id or ""))
        job.files.extend(info.files)
    if not jobs:
        raise DicomError(_no_study_reason(series.skipped), source)
    return list(jobs.values())


def _no_study_reason(skipped) -> str:
    """'no DICOM study found: 3 files unreadable (first: x0.dcm: ...)', and the files not DICOM."""
    unreadable = [f for f in skipped if f.is_dicom]
    other = len(skipped) - len(unreadable)
    parts = []
    if unreadable:
        first = unreadable[0]
        parts.append(f"{len(unreadable)} file(s) unreadable (first: {Path(first.path).name}: {first.reason})")
    if other:
        parts.append(f"{other} file(s) not DICOM")
    return "no DICOM study found: " + ", ".join(parts)


def _settings(views, size, mode, method, store, cache_dir) -> dict:
    from .render.offscreen import VIEWS

    views = tuple(views)
    if not views or any(v not in VIEWS for v in views):
        raise ParameterError(f"views must be names among {sorted(VIEWS)}, got {list(views)!r}")
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ParameterError(f"size must be (width, height) in pixels, got {size!r}") from None
    if width < 1 or height < 1:
        raise ParameterError(f"size must be (width, height) in pixels, got {size!r}")
    return {
        "views": views,
        "size": (width, height),
        "mode": mode,
        "method": method,
        "store": store,
        "cache_dir": None if cache_dir is None else str(cache_dir),
    }


def process_study(job: StudyJob, out, settings: dict) -> dict:
    """Read, segment, render and write one study (runs in a worker); returns its record.

    Errors are caught and returned as the record (``status`` "error" and the one-line message),
    so that one failing study never stops the others.
    """
    out = Path(out)
    started, cpu_started = time.perf_counter(), time.process_time()
    work = Path(tempfile.mkdtemp(prefix=f".{job.key}.", suffix=".part", dir=out))
    record = {
        "study": job.key,
        "StudyInstanceUID": job.study_uid,
        "PatientID": job.patient_id,
        "source": job.source,
        "worker_pid": os.getpid(),
    }
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            record.update(_process(job, work, settings))
        record["warnings"] = [str(w.message) for w in caught]
        record["seconds"]["total"] = time.perf_counter() - started
        # this process's CPU: the wall time less the waits for a core
        record["seconds"]["cpu"] = time.process_time() - cpu_started
        record["status"] = "ok"
        with atomic_path(work / METRICS) as tmp:
            Path(tmp).write_text(json.dumps(record, indent=2))
        try:
            os.rename(work, out / job.key)  # the commit: the folder exists only complete
        except OSError:
            if not (out / job.key / METRICS).exists():
                raise
            shutil.rmtree(work, ignore_errors=True)  # another attempt of this task finished first
        return record
    except Exception as exc:  # noqa: BLE001 - one study's failure is its record, never the batch's
        shutil.rmtree(work, ignore_errors=True)
        message = str(exc) if isinstance(exc, SpinevtkError) else f"{type(exc).__name__}: {exc}"
        record.update(
            status="error",
            error=message.splitlines()[0] if message else type(exc).__name__,
            seconds={"total": time.perf_counter() - started},
        )
        if not isinstance(exc, SpinevtkError):
            record["traceback"] = traceback.format_exc(limit=6)
        return record


def _process(job: StudyJob, work: Path, settings: dict) -> dict:
    from .io.reader import get_metadata, read_dicom
    from .render.offscreen import render_png
    from .render.vtk_output import choose_offscreen_window, route_vtk_messages
    from .segment import segment_spine

    choose_offscreen_window()
    route_vtk_messages(False)
    seconds = {}
    tick = time.perf_counter()
    if job.files:
        image = read_dicom(job.files, study=job.study_uid or None, progress=False, workers=1)
    else:
        from .io.dicomweb import DicomwebServer

        connection = _connection(job.credentials or settings.get("credentials"))
        server = DicomwebServer(job.source, cache_dir=settings["cache_dir"], **connection)
        image = read_dicom(server, study=job.study_uid, progress=False, workers=1)
    metadata = get_metadata(image)
    seconds["read"] = time.perf_counter() - tick
    tick = time.perf_counter()
    segmentation = segment_spine(image, method=settings["method"])
    seconds["segment"] = time.perf_counter() - tick
    tick = time.perf_counter()
    views = {}
    for view in settings["views"]:
        views[view] = render_png(
            image,
            work / f"{view}.png",
            mode=settings["mode"],
            mask=segmentation.mask,
            view=view,
            size=settings["size"],
        )
    seconds["render"] = time.perf_counter() - tick
    tick = time.perf_counter()
    segmentation.save(work / "mask.mha")
    seconds["write"] = time.perf_counter() - tick
    if settings.get("report"):  # the spine report (issue 27): levels, measurements, one HTML page
        from .render.spine_report import spine_report
        from .segment import label_vertebrae

        tick = time.perf_counter()
        levels = label_vertebrae(image, segmentation)
        spine_report(image, work / "report.html", levels=levels, source=job.key)
        seconds["report"] = time.perf_counter() - tick
    record = {
        "series": metadata.get("series"),
        "SeriesInstanceUID": metadata.get("SeriesInstanceUID"),
        "voxels": int(image.n_points),
        "dimensions": list(image.dimensions),
        "mask_voxels": int(segmentation.voxels),
        "views": list(views),
        "seconds": seconds,
    }
    if settings["store"]:
        tick = time.perf_counter()
        record["stored"] = _store(views, job, metadata, settings)
        seconds["store"] = time.perf_counter() - tick
    return record


def _store(views: dict, job: StudyJob, metadata: dict, settings: dict) -> dict:
    import pydicom

    from .io.dicomweb import DicomwebServer
    from .pacs.capture import views_to_secondary_capture

    server = DicomwebServer(
        settings["store"], cache_dir=settings["cache_dir"], **_connection(settings.get("credentials"))
    )
    files = job.files or server.fetch(job.study_uid, metadata.get("SeriesInstanceUID")).copy()
    reference = None
    for name in files:  # the first image of the series that was read gives the patient and study
        ds = pydicom.dcmread(name, stop_before_pixels=True, force=True)
        if str(ds.get("SeriesInstanceUID", "")) == metadata.get("SeriesInstanceUID"):
            reference = ds
            break
    if reference is None:
        raise SpinevtkError(
            f"no source image of series {metadata.get('SeriesInstanceUID')} to refer the views to"
        )
    images = views_to_secondary_capture(views, reference)
    server.store(images, str(reference.StudyInstanceUID))
    return {
        "url": server.url,
        "SeriesInstanceUID": str(images[0].SeriesInstanceUID),
        "SOPInstanceUIDs": [str(i.SOPInstanceUID) for i in images],
    }


def _connection(credentials) -> dict:
    """The DicomwebServer keywords of ``credentials`` (None: the defaults)."""
    if credentials is None:
        return {}
    given = {
        "auth": credentials.auth,
        "token": credentials.token,
        "headers": credentials.headers,
        "verify": credentials.verify,
    }
    return {k: v for k, v in given.items() if v is not None}


def read_manifest(out) -> dict[str, dict]:
    """The last record of each study in ``OUT/manifest.jsonl`` ({} when there is none)."""
    path = Path(out) / MANIFEST
    records: dict[str, dict] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue  # only a torn copy could hold one; the file is replaced whole
            records[record["study"]] = record
    return records


def _write_manifest(out: Path, records: dict[str, dict]) -> None:
    with atomic_path(out / MANIFEST) as tmp:
        Path(tmp).write_text("".join(json.dumps(r) + "\n" for r in records.values()))


def _remove_partial(out: Path) -> None:
    """Remove the temporary folders of studies whose worker died mid-study."""
    for stale in out.glob(".*.part"):
        shutil.rmtree(stale, ignore_errors=True) if stale.is_dir() else stale.unlink(missing_ok=True)


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def run_batch(
    sources,
    out,
    *,
    views=DEFAULT_VIEWS,
    scheduler=None,
    workers=None,
    store=None,
    size=(256, 256),
    mode="phong",
    method="spine",
    cache_dir=None,
    progress=None,
    report=False,
    auth=None,
    token=None,
    headers=None,
    verify=None,
) -> BatchResult:
    """Process every study of ``sources`` on a Dask cluster; skip those done before.

    Parameters
    ----------
    sources : str, os.PathLike, DicomwebServer or a sequence of them
        Folders (every study in them) and DICOMweb roots (every study on the server).
    out : str or os.PathLike
        Output folder: ``<study>/`` (views as PNG, ``mask.mha``, ``metrics.json``) and
        ``manifest.jsonl``.
    views : sequence of str
        Camera views rendered per study (:data:`spinevtk.render.offscreen.VIEWS`).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); None starts a LocalCluster
        of ``workers`` single-threaded processes.
    workers : int, optional
        Workers of the LocalCluster (default: the cores this process may use).
    store : str, optional
        A DICOMweb root: the views go back into each study as a Secondary Capture series (STOW-RS).
    size : (int, int)
        Width and height of the views in pixels.
    mode, method : str
        Rendering mode and segmentation method.
    cache_dir : str or os.PathLike, optional
        Cache of DICOMweb instances (default :func:`spinevtk.pacs.default_cache_dir`).
    progress : bool or None
        A progress bar; None shows it only on a terminal.
    report : bool
        Also write each study's spine report, ``<study>/report.html`` (levels, the straightened
        spine, the per-level measurements: :func:`spinevtk.render.spine_report.spine_report`).
    auth, token, headers, verify
        Credentials and certificate checking for the DICOMweb roots (sources and ``store``), as
        :class:`spinevtk.pacs.DicomwebServer`; they travel to the workers in an object whose
        ``repr`` hides them, and never into the manifest or the metrics.

    Returns
    -------
    BatchResult
        A record per study, failed ones with their error, and one per source that yields no study
        (``kind`` "source", status "error", the reason); ``.table()`` is the summary, with a line
        per source given.
    """
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SpinevtkError("spinevtk batch needs dask.distributed: pip install 'spinevtk[batch]'") from None
    from ._progress import show_progress
    from .io.credentials import Credentials
    from .io.dicomweb import connection_arguments, public_name

    connection = connection_arguments(auth, token, headers, verify)
    settings = _settings(views, size, mode, method, store, cache_dir)
    settings["report"] = bool(report)
    settings["credentials"] = Credentials(**connection) if connection else None
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ParameterError(f"workers must be a positive integer, got {workers!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _remove_partial(out)
    sources = (
        [sources] if isinstance(sources, (str, os.PathLike)) or hasattr(sources, "url") else list(sources)
    )
    source_names = [public_name(source) for source in sources]
    failures: list[dict] = []
    jobs = find_studies(sources, cache_dir=cache_dir, progress=progress, failures=failures, **connection)
    manifest = read_manifest(out)
    for key in [k for k, r in manifest.items() if r.get("kind") == "source" and r["source"] in source_names]:
        del manifest[key]  # looked at again just now: failed again (below) or found
    for failure in failures:
        manifest[failure["study"]] = failure
    _write_manifest(out, manifest)
    records: list[dict] = list(failures)
    todo = []
    for job in jobs:
        if (out / job.key / METRICS).exists():
            records.append(
                {**manifest.get(job.key, {"study": job.key}), "study": job.key, "status": "skipped"}
            )
        else:
            todo.append(job)
    started = time.perf_counter()
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers or _cores(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
    else:
        cluster = None
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            info = client.scheduler_info()
            n_workers, address = len(info["workers"]), info["address"]
            worker_addresses = sorted(info["workers"])
            futures = {
                client.submit(process_study, job, str(out), settings, key=f"study-{job.key}", pure=False): job
                for job in todo
            }
            bar = None
            if show_progress(progress) and todo:
                from tqdm.auto import tqdm

                bar = tqdm(total=len(todo), desc="studies", unit="study")
            for future in as_completed(futures):
                job = futures[future]
                try:
                    record = future.result()
                except Exception as exc:  # noqa: BLE001 - a task the cluster gave up on (its worker kept dying)
                    record = {
                        "study": job.key,
                        "StudyInstanceUID": job.study_uid,
                        "source": job.source,
                        "status": "error",
                        "error": f"{type(exc).__name__}: {exc}".splitlines()[0],
                    }
                manifest[job.key] = record
                _write_manifest(out, manifest)
                records.append(record)
                if bar is not None:
                    bar.update()
            if bar is not None:
                bar.close()
    finally:
        if cluster is not None:
            cluster.close()
    _remove_partial(out)
    order = {job.key: i for i, job in enumerate(jobs)}
    records.sort(key=lambda r: order.get(r["study"], len(order)))
    return BatchResult(
        out, records, n_workers, time.perf_counter() - started, address, worker_addresses, source_names
    )
