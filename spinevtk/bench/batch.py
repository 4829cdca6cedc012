"""Batch throughput: studies per minute of ``run_batch`` with 1 and 2 Dask workers, side by side.

Both LocalClusters are started (and warmed up: VTK and the renderer loaded in every worker)
before any timing; the rounds alternate between them so that a slow spell of the machine
falls on both. Every round writes into a fresh output folder (nothing is skipped).

    python benchmarks/bench_batch.py [--studies 24] [--rounds 3] [--workers 1,2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path


def write_studies(root: Path, count: int, shape=(32, 160, 160), spacing=(2.4, 2.4, 4.0)) -> Path:
    """``count`` phantom studies (one series each, distinct UIDs) under ``root``."""
    import spinevtk as sv

    image, _ = sv.data.spine_phantom(shape=shape, seed=0, spacing=spacing)
    for n in range(count):
        sv.data.write_dicom_series(image, root / f"study{n:03d}", seed=50000 + n)
    return root


def measure(studies: int, rounds: int, counts, views=("anterior", "left"), size=(256, 256)) -> dict:
    from dask.distributed import LocalCluster

    from ..batch import run_batch

    with tempfile.TemporaryDirectory(prefix="spinevtk-bench-batch-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tmp = Path(tmp)
        source = write_studies(tmp / "src", studies)
        warm = write_studies(tmp / "warm", max(counts))
        clusters = {
            n: LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
            )
            for n in counts
        }
        try:
            for n, cluster in clusters.items():
                run_batch(
                    [warm],
                    tmp / f"warm-out-{n}",
                    views=views,
                    size=size,
                    scheduler=cluster.scheduler_address,
                    progress=False,
                )
            seconds = {n: [] for n in counts}
            cpu = {n: [] for n in counts}
            load = [os.getloadavg()[0]]
            for r in range(rounds):
                for n, cluster in clusters.items():
                    result = run_batch(
                        [source],
                        tmp / f"out-{n}-{r}",
                        views=views,
                        size=size,
                        scheduler=cluster.scheduler_address,
                        progress=False,
                    )
                    if len(result.done) != studies:
                        raise RuntimeError(f"{len(result.errors)} studies failed: {result.errors[:1]}")
                    seconds[n].append(result.seconds)
                    cpu[n].append(sum(r["seconds"]["cpu"] for r in result.done) / studies)
                    load.append(os.getloadavg()[0])
        finally:
            for cluster in clusters.values():
                cluster.close()
    medians = {n: statistics.median(v) for n, v in seconds.items()}
    return {
        "studies": studies,
        "rounds": rounds,
        "seconds": seconds,
        "median_s": medians,
        "studies_per_minute": {n: 60 * studies / s for n, s in medians.items()},
        "cpu_s_per_study": {n: statistics.median(v) for n, v in cpu.items()},
        "load_average": load,
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
    }


def table(figures: dict) -> str:
    counts = sorted(figures["median_s"])
    base = figures["studies_per_minute"][counts[0]]
    lines = [
        "| workers | median s | studies per minute | vs 1 worker | worker CPU s per study | rounds (s) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for n in counts:
        rate = figures["studies_per_minute"][n]
        runs = ", ".join(f"{s:.1f}" for s in figures["seconds"][n])
        lines.append(
            f"| {n} | {figures['median_s'][n]:.2f} | {rate:.1f} | {rate / base:.2f} | "
            f"{figures['cpu_s_per_study'][n]:.2f} | {runs} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studies", type=int, default=24)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", default="1,2", help="worker counts to compare (default 1,2)")
    args = parser.parse_args(argv)
    import logging

    logging.getLogger("distributed").setLevel(logging.WARNING)
    counts = [int(v) for v in args.workers.split(",")]
    started = time.perf_counter()
    figures = measure(args.studies, args.rounds, counts)
    print(
        f"batch throughput: {args.studies} phantom studies (32 x 160 x 160, 2 views at 256 x 256), "
        f"{args.rounds} interleaved rounds, {figures['cores']} cores, load average "
        f"{min(figures['load_average']):.1f}-{max(figures['load_average']):.1f}"
    )
    print(table(figures))
    print(f"({time.perf_counter() - started:.0f} s in all)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
