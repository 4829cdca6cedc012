"""DICOMweb read beside the folder read of the same series (a private Orthanc on 127.0.0.1).

Three ways to the same volume, timed in interleaved rounds (medians): ``read_dicom`` on the
folder; over DICOMweb with an empty cache (QIDO-RS, WADO-RS of every instance, then the reader);
over DICOMweb with the cache filled (QIDO-RS only, then the reader). The voxels and geometry of
each are compared with the folder read.

    python benchmarks/bench_dicomweb.py [FOLDER] [--runs 5] [--workers 8]

FOLDER defaults to ../shared/data/dicom/philips_exam/S2020 (140 x 512 x 512); without it, a
140-slice phantom series is written.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from .load import DEFAULT


def _series(folder: Path):
    import spinevtk as sv

    volumes = [s for s in sv.list_series(folder, progress=False) if s.is_volume]
    return max(volumes, key=lambda s: s.n_voxels)


def measure(folder: Path, runs: int, workers: int) -> dict:
    import spinevtk as sv
    from spinevtk.pacs import DicomwebServer
    from spinevtk.pacs.orthanc import OrthancServer

    info = _series(folder)
    with (
        OrthancServer() as pacs,
        tempfile.TemporaryDirectory(prefix="spinevtk-bench-dicomweb-") as cache,
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("ignore")
        pacs.upload(info.files)
        reference = sv.read_dicom(info.files, progress=False)
        times = {"folder": [], "dicomweb, empty cache": [], "dicomweb, cache filled": []}
        checks = {}
        for _ in range(runs):
            shutil.rmtree(cache, ignore_errors=True)
            for name in times:
                server = DicomwebServer(pacs.dicomweb_url, cache_dir=cache, workers=workers)
                started = time.perf_counter()
                if name == "folder":
                    image = sv.read_dicom(info.files, progress=False)
                else:
                    image = sv.read_dicom(
                        server, study=info.study_uid, series=info.series_uid, progress=False
                    )
                times[name].append(time.perf_counter() - started)
                checks[name] = _identical(image, reference)
    medians = {name: statistics.median(v) for name, v in times.items()}
    return {
        "series": info.label,
        "images": info.n_images,
        "shape": [info.n_images, info.rows, info.columns],
        "runs": runs,
        "workers": workers,
        "seconds": times,
        "median_s": medians,
        "identical": checks,
        "load_average": os.getloadavg()[0],
    }


def _identical(image, reference) -> bool:
    return (
        image.dimensions == reference.dimensions
        and image.origin == reference.origin
        and image.spacing == reference.spacing
        and np.array_equal(image.direction_matrix, reference.direction_matrix)
        and image.active_scalars.dtype == reference.active_scalars.dtype
        and np.array_equal(image.active_scalars, reference.active_scalars)
    )


def table(figures: dict) -> str:
    base = figures["median_s"]["folder"]
    lines = ["| read | median s | vs folder | identical voxels and geometry |", "| --- | --- | --- | --- |"]
    for name, seconds in figures["median_s"].items():
        lines.append(
            f"| {name} | {seconds:.3f} | {seconds / base:.1f} | {'yes' if figures['identical'][name] else 'NO'} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", default=str(DEFAULT))
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--workers", type=int, default=8, help="instances fetched at once (default 8)")
    args = parser.parse_args(argv)
    folder = Path(args.folder)
    with tempfile.TemporaryDirectory(prefix="spinevtk-bench-phantom-") as tmp:
        if not folder.exists():
            import spinevtk as sv

            print(f"bench_dicomweb: {folder} is absent; a 140-slice phantom series instead", file=sys.stderr)
            image, _ = sv.data.spine_phantom(shape=(140, 512, 512), seed=0)
            sv.data.write_dicom_series(image, Path(tmp) / "phantom")
            folder = Path(tmp) / "phantom"
        figures = measure(folder, args.runs, args.workers)
    print(
        f"DICOMweb read: {figures['series']} {tuple(figures['shape'])} from a private Orthanc on 127.0.0.1, "
        f"{args.runs} interleaved runs, {args.workers} fetches at once, load average {figures['load_average']:.1f}"
    )
    print(table(figures))
    return 0 if all(figures["identical"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
