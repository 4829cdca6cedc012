"""Load benchmark: spinevtk.read_dicom beside SimpleITK and a plain pydicom loop, over the floor of reading the bytes.

Times are medians of interleaved runs in this one process (warm file cache); peak memory is
measured in a fresh process per reader, as the rise of the peak RSS over the RSS after imports.

    python benchmarks/bench_load.py [FOLDER] [--runs 7]
    python benchmarks/bench_load.py FOLDER --workers 1,2     # compressed series: decoding on every core

FOLDER defaults to ../shared/data/dicom/philips_exam/S2020 (140 x 512 x 512).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

# the real 140-slice series beside a source checkout (../shared), if there
DEFAULT = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "dicom" / "philips_exam" / "S2020"


def series_files(path) -> list[str]:
    """The files of the series ``read_dicom`` takes from ``path``, in slice order.

    Every reader gets these files: a localizer, a secondary capture, a DICOMDIR or a subfolder
    beside the series would otherwise break the peers, which read whole folders.
    """
    from ..io import list_series
    from ..io.reader import _choose

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        info, _ = _choose(list_series(path, progress=False), None, path)
    frames = [f for f in info.frames if f.position is not None and f.orientation is not None]
    if not frames:
        return sorted(info.files)
    row, column = np.asarray(frames[0].orientation[:3]), np.asarray(frames[0].orientation[3:])
    normal = np.cross(row, column)
    ordered = sorted(frames, key=lambda f: float(np.dot(f.position, normal)))
    return list(dict.fromkeys(f.path for f in ordered))


def read_spinevtk(files):
    import spinevtk as sv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # the peers stack a tilted series as it is: so does spinevtk here (values as SimpleITK's)
        image = sv.read_dicom(files, progress=False, tilt="shear")
    nx, ny, nz = image.dimensions
    return np.asarray(image.active_scalars).reshape(nz, ny, nx)


def read_simpleitk(files):
    import SimpleITK as sitk

    if len(files) == 1:  # one multi-frame file
        image = sitk.ReadImage(files[0])
    else:
        reader = sitk.ImageSeriesReader()
        reader.SetFileNames(list(files))
        image = reader.Execute()
    return _Kept(sitk.GetArrayViewFromImage(image), image)


class _Kept(np.ndarray):
    """A view that keeps the object owning its memory alive (SimpleITK's array views do not)."""

    def __new__(cls, view, owner):
        kept = view.view(cls)
        kept.owner = owner
        return kept


def read_pydicom_loop(files):
    import pydicom

    slices = []
    for path in files:
        try:
            ds = pydicom.dcmread(path)
        except pydicom.errors.InvalidDicomError:
            continue
        if "PixelData" not in ds:
            continue
        hu = ds.pixel_array.astype(np.int16) * int(ds.RescaleSlope) + int(ds.RescaleIntercept)
        slices.append((float(ds.ImagePositionPatient[2]), hu))
    slices.sort(key=lambda item: item[0])
    return np.stack([hu for _, hu in slices])


def read_bytes(files):
    """The floor: every file's bytes read into one buffer, nothing parsed."""
    from pathlib import Path as _Path

    sizes = [_Path(p).stat().st_size for p in files]
    buffer = np.empty(sum(sizes), dtype=np.uint8)
    offset = 0
    for path, size in zip(files, sizes):
        with open(path, "rb") as fp:
            offset += fp.readinto(memoryview(buffer)[offset : offset + size])
    return buffer


READERS = {
    "spinevtk.read_dicom": read_spinevtk,
    "SimpleITK ImageSeriesReader": read_simpleitk,
    "plain pydicom loop": read_pydicom_loop,
}
# not a reader (no volume to compare): the floor every reader's time is measured against
FLOOR = "read the files' bytes"
_TIMED = {**READERS, FLOOR: read_bytes}


def high_water_mb() -> float:
    """Peak resident memory of this process so far (VmHWM; ru_maxrss can carry the parent's)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def peak_memory(name: str, files) -> dict:
    """Run one reader in a fresh interpreter; return its baseline and peak RSS in MB."""
    code = (
        "import json\n"
        "import spinevtk.bench.load as b\n"
        "import spinevtk, pydicom\n"
        "try:\n    import SimpleITK  # the same libraries loaded for every reader: a common baseline\n"
        "except ImportError:\n    pass\n"
        "base = b.high_water_mb()\n"
        "v = b._TIMED[%r](%r)\n"
        "peak = b.high_water_mb()\n"
        "print(json.dumps({'baseline_mb': base, 'peak_mb': peak, 'volume_mb': v.nbytes / 2**20}))"
    ) % (name, [str(f) for f in files])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(folder, runs: int = 7, readers=None) -> dict:
    """Median times (interleaved runs, warm cache), peak memory and HU agreement per reader."""
    readers = {name: READERS[name] for name in (readers or READERS) if _available(name)}
    files = series_files(folder)
    volumes = {name: np.array(reader(files)) for name, reader in readers.items()}  # warm-up, copies
    timed = {**readers, FLOOR: read_bytes}
    times: dict[str, list[float]] = {name: [] for name in timed}
    for _ in range(runs):
        for name, reader in timed.items():
            started = time.perf_counter()
            reader(files)
            times[name].append(time.perf_counter() - started)
    peer = (
        "SimpleITK ImageSeriesReader" if "SimpleITK ImageSeriesReader" in readers else "spinevtk.read_dicom"
    )
    reference, peer_median = volumes[peer], statistics.median(times[peer])
    figures = {
        "folder": str(folder),
        "files": len(files),
        "shape": list(reference.shape),
        "runs": runs,
        "reference": peer,
        "readers": {},
    }
    for name in readers:
        median = statistics.median(times[name])
        memory = peak_memory(name, files)
        figures["readers"][name] = {
            "median_s": median,
            "ratio_to_reference": median / peer_median,
            **memory,
            "rise_mb": memory["peak_mb"] - memory["baseline_mb"],
            "rise_per_volume": (memory["peak_mb"] - memory["baseline_mb"]) / memory["volume_mb"],
            # None where the shapes differ (spinevtk resamples an irregular stack; the peers do not)
            "max_hu_difference": (
                int(np.abs(volumes[name].astype(np.int64) - reference).max())
                if volumes[name].shape == reference.shape
                else None
            ),
        }
    floor = statistics.median(times[FLOOR])
    memory = peak_memory(FLOOR, files)
    figures["floor"] = {
        "name": FLOOR,
        "median_s": floor,
        "ratio_to_reference": floor / peer_median,
        **memory,
        "rise_mb": memory["peak_mb"] - memory["baseline_mb"],
        "rise_per_volume": (memory["peak_mb"] - memory["baseline_mb"]) / memory["volume_mb"],
    }
    for f in figures["readers"].values():
        f["ratio_to_floor"] = f["median_s"] / floor
    return figures


def measure_workers(folder, counts, runs: int = 5) -> dict:
    """read_dicom with each ``workers`` count, interleaved runs: median wall and CPU seconds.

    CPU seconds are this process's and its finished children's (the decoding workers), so that
    a machine busy with other work shows as wall time well above CPU time / workers.
    """
    import os

    import spinevtk as sv

    files = series_files(folder)
    timings: dict[int, list[tuple[float, float]]] = {n: [] for n in counts}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reference = np.array(sv.read_dicom(files, progress=False, tilt="shear", workers=1).active_scalars)
        for _ in range(runs):
            for n in counts:
                before, started = os.times(), time.perf_counter()
                image = sv.read_dicom(files, progress=False, tilt="shear", workers=n)
                wall, after = time.perf_counter() - started, os.times()
                cpu = sum(
                    getattr(after, k) - getattr(before, k)
                    for k in ("user", "system", "children_user", "children_system")
                )
                timings[n].append((wall, cpu))
                if not np.array_equal(np.asarray(image.active_scalars), reference):
                    raise AssertionError(f"workers={n} changed the volume")
    control = parallel_control(max(counts)) if max(counts) > 1 else None
    return {
        "folder": str(folder),
        "files": len(files),
        "runs": runs,
        "control_speed_up": control,
        "workers": {
            n: {
                "median_s": statistics.median(w for w, _ in t),
                "median_cpu_s": statistics.median(c for _, c in t),
            }
            for n, t in timings.items()
        },
    }


def _spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i
    return total


def parallel_control(processes: int, n: int = 3_000_000) -> float:
    """What the cores give right now: the speed-up of ``processes`` pure-Python CPU-bound tasks
    run in as many forked processes against one after another (about ``processes`` on idle
    cores; near 1 where other work holds them)."""
    import multiprocessing

    started = time.perf_counter()
    for _ in range(processes):
        _spin(n)
    serial = time.perf_counter() - started
    with multiprocessing.get_context("fork").Pool(processes) as pool:
        pool.map(_spin, [1000] * processes)  # the workers exist before the clock starts
        started = time.perf_counter()
        pool.map(_spin, [n] * processes)
        parallel = time.perf_counter() - started
    return serial / parallel


def workers_table(figures: dict) -> str:
    one = figures["workers"][min(figures["workers"])]["median_s"]
    lines = [f"{'workers':>7s} {'median s':>9s} {'speed-up':>9s} {'CPU s':>7s}"]
    for n, f in figures["workers"].items():
        lines.append(f"{n:7d} {f['median_s']:9.3f} {one / f['median_s']:9.2f} {f['median_cpu_s']:7.3f}")
    if figures.get("control_speed_up"):
        lines.append(
            f"control: {max(figures['workers'])} CPU-bound Python tasks in as many processes ran "
            f"{figures['control_speed_up']:.2f} times as fast as one after another (what the cores give now)"
        )
    return "\n".join(lines)


def table(figures: dict) -> str:
    lines = [
        f"{'reader':30s} {'median s':>9s} {'vs ' + figures['reference'].split()[0]:>13s} {'vs bytes':>9s} "
        f"{'peak MB':>8s} {'rise MB':>8s} {'rise/volume':>11s} {'max |HU diff|':>13s}"
    ]
    rows = list(figures["readers"].items()) + ([(FLOOR, figures["floor"])] if "floor" in figures else [])
    floor = figures.get("floor", {}).get("median_s")
    for name, f in rows:
        against = f"{f['median_s'] / floor:9.2f}" if floor else f"{'-':>9s}"
        difference = f.get("max_hu_difference")
        lines.append(
            f"{name:30s} {f['median_s']:9.3f} {f['ratio_to_reference']:13.2f} {against} {f['peak_mb']:8.0f} "
            f"{f['rise_mb']:8.0f} {f['rise_per_volume']:11.2f} {'-' if difference is None else difference:>13}"
        )
    return "\n".join(lines)


def _available(name: str) -> bool:
    if name.startswith("SimpleITK"):
        try:
            import SimpleITK  # noqa: F401
        except ImportError:
            return False
    return True


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", default=str(DEFAULT))
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--json", help="also write the figures to this file")
    parser.add_argument(
        "--workers",
        help="only time read_dicom with these worker counts, e.g. 1,2 "
        "(decoding of compressed series on several cores)",
    )
    args = parser.parse_args(argv)
    folder = Path(args.folder)
    if not folder.exists():
        print(f"bench_load: {folder} does not exist", file=sys.stderr)
        return 2
    if args.workers:
        counts = [int(v) for v in args.workers.split(",")]
        figures = measure_workers(folder, counts, args.runs)
        print(
            f"read_dicom by worker count: {folder} ({figures['files']} files), {args.runs} interleaved runs, "
            f"{_cores()} cores"
        )
        print(workers_table(figures))
        if args.json:
            Path(args.json).write_text(json.dumps(figures, indent=2))
        return 0
    figures = measure(folder, args.runs)
    print(
        f"load benchmark: {folder} {tuple(figures['shape'])}, {args.runs} runs, "
        f"{platform.processor() or platform.machine()}, {_cores()} cores, Python {platform.python_version()}"
    )
    print(table(figures))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


if __name__ == "__main__":
    sys.exit(main())
