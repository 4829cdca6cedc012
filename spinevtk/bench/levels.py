"""Vertebra-level benchmark: the time of :func:`~spinevtk.label_vertebrae` beside the spine
segmentation it builds on (goal: at most the segmentation's own time again), and the Dice of each
level against the reference level of the same name.

Cases: the shared real abdomen CT (Dice against TotalSegmentator's levels) as it is (3 mm) and
interpolated to 0.75 mm in-plane (a clinical grid, 112 x 404 x 488), when ../shared is there; the
levels phantom (:func:`~spinevtk.data.spine_levels_phantom`, 2 mm) with five, six and four lumbar
vertebrae. Run from the repository root::

    .venv/bin/python benchmarks/bench_levels.py [--runs 5]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi

from .segment import median_time
from .variants import image

REAL_CT = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real" / "ts_abdomen"


def cases():
    """(label, image, reference labels (nz, ny, nx), reference names by value)."""
    import spinevtk as sv
    from spinevtk.data import spine_levels_phantom
    from spinevtk.segment.levels.anchors import CODES

    out = []
    if REAL_CT.exists():
        img = sv.read_dicom(REAL_CT / "dicom")
        ref = np.load(REAL_CT / "reference_spine.npz")
        nx, ny, nz = img.dimensions
        hu = np.asarray(img.active_scalars).reshape(nz, ny, nx)
        names = {i: str(n) for i, n in enumerate(ref["names"]) if i > 0}
        out.append(("real CT, 3 mm", image(hu, (3.0, 3.0, 3.0)), ref["labels"], names))
        fine = np.rint(ndi.zoom(hu.astype(np.float32), (1, 4, 4), order=1)).astype(np.int16)
        out.append(
            (
                "real CT at 0.75 mm in-plane",
                image(fine, (0.75, 0.75, 3.0)),
                ndi.zoom(ref["labels"], (1, 4, 4), order=0),
                names,
            )
        )
    by_code = {v: k for k, v in CODES.items()}
    for lumbar in (5, 6, 4):
        img, truth = spine_levels_phantom(lumbar=lumbar)
        nx, ny, nz = truth.dimensions
        t = np.asarray(truth["level"]).reshape(nz, ny, nx)
        out.append(
            (f"levels phantom, {lumbar} lumbar", img, t, {v: by_code[v] for v in np.unique(t) if v > 0})
        )
    return out


def measure(runs=5):
    """One row per case: times, ratio, names, Dice per level."""
    import spinevtk as sv

    rows = []
    for label, img, reference, names in cases():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t_seg, seg = median_time(lambda: sv.segment_spine(img), runs)
            t_lev, levels = median_time(lambda: sv.label_vertebrae(img, seg), runs)
        ours = sorted(levels.names.values(), key=lambda n: n or "")
        scores = {}
        if ours == sorted(names.values()):
            for value, name in names.items():
                scores[name] = sv.dice(levels.mask(name), reference == value)
        else:  # named otherwise by design (transitional anatomy, no anchor): level by level from the bottom
            mine = sorted(levels.names, key=lambda v: levels.centroids[levels._key(v)][2])
            theirs = sorted(names, key=lambda v: np.nonzero(reference == v)[0].mean())
            for a, b in zip(mine, theirs):
                key = names[b] if levels.names[a] == names[b] else f"{names[b]} (ours {levels.names[a]})"
                scores[key] = sv.dice(levels.array == a, reference == b)
        rows.append(
            {
                "case": label,
                "segment_s": t_seg,
                "levels_s": t_lev,
                "ratio": t_lev / t_seg,
                "levels": levels.label_names(),
                "reference": list(names.values()),
                "dice": scores,
                "warnings": levels.warnings,
                "names_right": ours == sorted(names.values()),
            }
        )
    return rows


def print_rows(rows):
    print(
        "| case | segment_spine s | label_vertebrae s | ratio (goal <= 1) | levels found (top down) | warnings |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        warned = "; ".join(w.split(":", 1)[1].split(";")[0].strip() for w in r["warnings"]) or "-"
        print(
            f"| {r['case']} | {r['segment_s']:.3f} | {r['levels_s']:.3f} | {r['ratio']:.2f} | "
            f"{', '.join(r['levels'])} | {warned} |"
        )
    print()
    print("Dice per level against the reference level of the same name (real CT: against TotalSegmentator):")
    print()
    for r in rows:
        cells = ", ".join(f"{name} {d:.3f}" for name, d in r["dice"].items())
        print(f"- {r['case']}: {cells}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="runs per median (default 5)")
    args = parser.parse_args(argv)
    print_rows(measure(args.runs))
    return 0
