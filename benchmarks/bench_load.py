"""Load benchmark: spinevtk.read_dicom beside SimpleITK and a plain pydicom loop.

Times are medians of interleaved runs in this one process (warm file cache); peak memory is
measured in a fresh process per reader, as the rise of the peak RSS over the RSS after imports.

    python benchmarks/bench_load.py [FOLDER] [--runs 7]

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

DEFAULT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "dicom" / "philips_exam" / "S2020"


def read_spinevtk(folder):
    import spinevtk as sv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        image = sv.read_dicom(folder, progress=False)
    nx, ny, nz = image.dimensions
    return np.asarray(image.active_scalars).reshape(nz, ny, nx)


def read_simpleitk(folder):
    import SimpleITK as sitk

    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(sitk.ImageSeriesReader.GetGDCMSeriesFileNames(str(folder)))
    image = reader.Execute()
    return _Kept(sitk.GetArrayViewFromImage(image), image)


class _Kept(np.ndarray):
    """A view that keeps the object owning its memory alive (SimpleITK's array views do not)."""

    def __new__(cls, view, owner):
        kept = view.view(cls)
        kept.owner = owner
        return kept


def read_pydicom_loop(folder):
    import pydicom

    slices = []
    for path in sorted(Path(folder).iterdir()):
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


READERS = {"spinevtk.read_dicom": read_spinevtk, "SimpleITK ImageSeriesReader": read_simpleitk,
           "plain pydicom loop": read_pydicom_loop}


def high_water_mb() -> float:
    """Peak resident memory of this process so far (VmHWM; ru_maxrss can carry the parent's)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def peak_memory(name: str, folder) -> dict:
    """Run one reader in a fresh interpreter; return its baseline and peak RSS in MB."""
    code = (
        "import sys, json; sys.path.insert(0, %r)\n"
        "import bench_load as b\n"
        "import spinevtk, SimpleITK, pydicom\n"
        "base = b.high_water_mb()\n"
        "v = b.READERS[%r](%r)\n"
        "peak = b.high_water_mb()\n"
        "print(json.dumps({'baseline_mb': base, 'peak_mb': peak, 'volume_mb': v.nbytes / 2**20}))"
    ) % (str(Path(__file__).parent), name, str(folder))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", default=str(DEFAULT))
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    folder = Path(args.folder)
    if not folder.exists():
        print(f"bench_load: {folder} does not exist", file=sys.stderr)
        return 2
    volumes = {name: np.array(reader(folder)) for name, reader in READERS.items()}  # warm-up, copies
    times: dict[str, list[float]] = {name: [] for name in READERS}
    for _ in range(args.runs):
        for name, reader in READERS.items():
            started = time.perf_counter()
            reader(folder)
            times[name].append(time.perf_counter() - started)
    reference = volumes["SimpleITK ImageSeriesReader"]
    sitk_median = statistics.median(times["SimpleITK ImageSeriesReader"])
    print(f"load benchmark: {folder} {reference.shape}, {args.runs} runs, "
          f"{platform.processor() or platform.machine()}, {_cores()} cores, Python {platform.python_version()}")
    print(f"{'reader':30s} {'median s':>9s} {'vs SimpleITK':>12s} {'peak MB':>8s} {'rise MB':>8s} "
          f"{'rise/volume':>11s} {'max |HU diff|':>13s}")
    figures = {}
    for name in READERS:
        median = statistics.median(times[name])
        memory = peak_memory(name, folder)
        rise = memory["peak_mb"] - memory["baseline_mb"]
        diff = int(np.abs(volumes[name].astype(np.int64) - reference).max())
        figures[name] = {"median_s": median, "ratio_to_simpleitk": median / sitk_median, **memory,
                         "rise_mb": rise, "max_hu_difference": diff}
        print(f"{name:30s} {median:9.3f} {median / sitk_median:12.2f} {memory['peak_mb']:8.0f} {rise:8.0f} "
              f"{rise / memory['volume_mb']:11.2f} {diff:13d}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


if __name__ == "__main__":
    sys.exit(main())
