"""Straightening and per-level measurements on the shared real CTs.

1. ``sv.straighten`` seconds (median of --runs) on each real CT and on the abdomen resampled to 0.75 mm
   in-plane (the goal: <= 1 s at 0.75 mm in-plane).
2. Every measure of ``sv.measure_spine`` from spinevtk's own levels (``sv.label_vertebrae``) beside the
   same measure from the reference label map, per level named the same in both, and the differences
   (goal: heights within 2 mm, cancellous HU within 10 HU).

    python benchmarks/bench_straighten.py [--runs 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

import spinevtk as sv
from spinevtk.bench.variants import resampled, shared_cases
from spinevtk.segment.levels.anchors import CODES

NAMES = {v: k for k, v in CODES.items()}
KEYS = ("body_height_anterior_mm", "body_height_middle_mm", "body_height_posterior_mm", "cancellous_hu")


def _median_time(fn, runs):
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def _fmt(x, digits=1):
    return "-" if x is None else f"{x:.{digits}f}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    cases = shared_cases()
    if not cases:
        print("no shared real CTs (../shared/data/real): nothing to measure")
        return 1
    abdomen = [c for c in cases if c.label == "ts_abdomen"]
    timed = (
        list(cases) + [resampled(abdomen[0], (0.75, 0.75, 3.0), "abdomen: 0.75 mm in-plane")]
        if abdomen
        else cases
    )
    print("| case | voxels | straightened grid | straighten s (median) |")
    print("| --- | --- | --- | --- |")
    for case in timed:
        seconds, cpr = _median_time(lambda: sv.straighten(case.image, case.reference), args.runs)
        print(
            f"| {case.label} | {'x'.join(map(str, case.image.dimensions))} @ "
            f"{'/'.join(f'{s:g}' for s in case.image.spacing)} mm | "
            f"{'x'.join(map(str, cpr.image.dimensions))} | {seconds:.3f} |"
        )
    print()
    print(
        "| case | level | ant. ref / ours | mid. ref / ours | post. ref / ours | HU ref / ours "
        "| grade ref / ours | canal mm2 ref / ours |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    diffs = {k: [] for k in KEYS}
    angles = []
    for case in cases:
        t = time.perf_counter()
        ref = sv.measure_spine(case.image, case.reference, names=NAMES)
        t_ref = time.perf_counter() - t
        t = time.perf_counter()
        levels = sv.label_vertebrae(case.image)
        ours = sv.measure_spine(case.image, levels)
        t_ours = time.perf_counter() - t
        mine = {r["level"]: r for r in ours.table}
        for row in ref.table:
            other = mine.get(row["level"])
            cells = []
            for k in KEYS + ("genant_grade", "canal_area_mm2"):
                a, b = row[k], None if other is None else other[k]
                cells.append(
                    f"{_fmt(a, 0 if k == 'genant_grade' else 1)} / {_fmt(b, 0 if k == 'genant_grade' else 1)}"
                )
                if k in diffs and a is not None and b is not None:
                    diffs[k].append(abs(a - b))
            print(f"| {case.label} | {row['level']} | " + " | ".join(cells) + " |")
        for name in ("cobb", "lordosis", "kyphosis"):
            a, b = getattr(ref, name), getattr(ours, name)
            angles.append(
                f"{case.label} {name}: reference {_fmt(a and a.degrees)} deg"
                f" ({a.upper + ' - ' + a.lower if a else 'not in view'}), ours {_fmt(b and b.degrees)} deg"
                f" ({b.upper + ' - ' + b.lower if b else 'not in view'})"
            )
        unnamed = [r["level"] for r in ours.table if r["level"] not in {x["level"] for x in ref.table}]
        angles.append(
            f"{case.label}: measure_spine {t_ref:.2f} s from the reference map, {t_ours:.2f} s label_vertebrae + "
            f"measure_spine; our levels not in the reference: {', '.join(unnamed) or 'none'}"
        )
    print()
    for line in angles:
        print(line)
    print()
    for k, values in diffs.items():
        if values:
            v = np.array(values)
            goal = 10.0 if k == "cancellous_hu" else 2.0
            print(
                f"{k}: |ours - reference| median {np.median(v):.2f}, max {v.max():.2f} over {len(v)} levels; "
                f"within {goal:g}: {int((v <= goal).sum())} of {len(v)}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
