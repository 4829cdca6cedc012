"""The whole column on every real CT: spine mask and vertebra levels, every case in one table.

For each shared real CT with a reference (neck, lumbar myelogram, abdomen), each shared DICOM exam
(head phantoms: no spine, so an empty mask and no name is right) and each variant the tests build
(:mod:`spinevtk.bench.variants`: crops to each part of the column, flipped and prone storage, other
spacings, noise, a pedicle screw with streaks, a stented contrast aorta), it prints: spine Dice,
precision and recall of the column as the pipeline gives it (``segment_spine``'s mask less the
discs' own voxels, with the marrow each level encloses: ``label_vertebrae``'s ``spine``) against
the reference ("Dice against the
TotalSegmentator reference"); the aorta's share in the mask (stent case); the reference levels
in view, how many are named right
(our level of that name has Dice >= 0.70 with it), the wrong names (a named level whose voxels are
mostly another level or not spine, or a name given where no anchor is in view); the median Dice
of each reference level with the level that holds most of it (named or not); the seconds of
``segment_spine`` plus ``label_vertebrae``, beside the plain paper pipeline on the same volume
(eqs. 2-5 with whole-volume scipy/scikit-image calls, the segmentation benchmark's time goal).
A change that helps one case and hurts another is not progress: read the whole table.

Run from the repository root::

    .venv/bin/python benchmarks/bench_column.py [--runs 1] [--only neck]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

from .segment import plain_paper
from .variants import dicom_cases, shared_cases, variant_cases

NAMED_RIGHT_DICE = 0.70
"""Our level of the reference level's name must reach this Dice with it to count as named right."""


def _dice(a, b):
    total = np.count_nonzero(a) + np.count_nonzero(b)
    return 2.0 * np.count_nonzero(a & b) / total if total else 1.0


def score(case, seg, levels):
    """The figures of one case (see the module doc)."""
    from ..segment.levels.anchors import CODES

    by_code = {v: k for k, v in CODES.items()}
    # the column as the pipeline gives it: segment_spine's mask less the discs' own voxels, which
    # label_vertebrae finds (their planes are its levels' borders), with the marrow each level
    # encloses; segment_spine's own where absent
    spine_image = levels.spine if getattr(levels, "spine", None) is not None else seg.mask
    nx, ny, nz = spine_image.dimensions
    mask = np.asarray(spine_image.active_scalars).reshape(nz, ny, nx) > 0
    ours = levels.array
    row = {
        "case": case.label,
        "expect_names": case.expect_names,
        "mask_ml": float(np.count_nonzero(mask) * np.prod(case.image.spacing) / 1000.0),
    }
    named = {v: n for v, n in levels.names.items() if n is not None}
    row["names"] = [levels.names[v] or str(v) for v in sorted(levels.names, key=_top_down(levels))]
    row["warnings"] = list(levels.warnings)
    if case.aorta is not None:
        row["aorta_in_mask"] = float(
            np.count_nonzero(mask & case.aorta) / max(1, np.count_nonzero(case.aorta))
        )
    if case.reference is None:
        row["wrong_names"] = len(named)
        return row
    ref = case.reference
    spine = ref > 0
    inter = np.count_nonzero(mask & spine)
    row["dice"] = _dice(mask, spine)
    row["precision"] = inter / max(1, np.count_nonzero(mask))
    row["recall"] = inter / max(1, np.count_nonzero(spine))
    in_view = case.levels_in_view()
    row["reference_levels"] = [by_code.get(v, str(v)) for v in in_view]
    right, per_level = [], {}
    lookup = {n: v for v, n in named.items()}
    for v in in_view:
        name = by_code.get(v)
        truth = ref == v
        overlap = np.bincount(ours[truth], minlength=1)
        overlap[0] = 0
        holder = int(np.argmax(overlap)) if overlap.any() else 0
        per_level[name] = _dice(ours == holder, truth) if holder else 0.0
        if name in lookup and _dice(ours == lookup[name], truth) >= NAMED_RIGHT_DICE:
            right.append(name)
    row["named_right"] = right
    row["level_dice"] = per_level
    wrong = []
    for v, name in named.items():
        theirs = np.bincount(ref[ours == v], minlength=1)
        majority = int(np.argmax(theirs))
        if by_code.get(majority) != name:
            wrong.append(f"{name} (mostly {by_code.get(majority, 'not spine')})")
    if not case.expect_names:
        wrong += [f"{n} (no anchor in view)" for n in named.values() if not any(n in w for w in wrong)]
    row["wrong"] = wrong
    row["wrong_names"] = len(wrong)
    return row


def _top_down(levels):
    def key(v):
        return -levels.centroids[levels._key(v)][2]

    return key


def measure(runs=1, only=None, progress=None):
    """One row per case: figures (:func:`score`), seconds, and the paper pipeline's seconds."""
    import spinevtk as sv

    shared = shared_cases()
    cases = shared + dicom_cases() + variant_cases(shared)
    if only:
        cases = [c for c in cases if only in c.label]
    rows = []
    for case in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            times, seg, levels = [], None, None
            for _ in range(runs):
                start = time.perf_counter()
                seg = sv.segment_spine(case.image)
                levels = sv.label_vertebrae(case.image, seg)
                times.append(time.perf_counter() - start)
            paper = []
            for _ in range(runs):
                start = time.perf_counter()
                plain_paper(case.hu)
                paper.append(time.perf_counter() - start)
        row = score(case, seg, levels)
        row["seconds"] = statistics.median(times)
        row["paper_seconds"] = statistics.median(paper)
        row["shape"] = tuple(int(n) for n in case.image.dimensions)
        row["warnings"] = list(levels.warnings)
        rows.append(row)
        if progress:
            progress(row)
    return rows


def summary(rows):
    """The goals of the column issue over every case with a reference."""
    with_ref = [r for r in rows if "dice" in r]
    levels = sum(len(r["reference_levels"]) for r in with_ref)
    right = sum(len(r["named_right"]) for r in with_ref)
    dices = [d for r in with_ref for d in r["level_dice"].values()]
    # where an anchor is in view (the crops without one must name nothing, and do not count)
    anchored = [r for r in with_ref if r.get("expect_names", True)]
    anchored_levels = sum(len(r["reference_levels"]) for r in anchored)
    anchored_right = sum(len(r["named_right"]) for r in anchored)
    largest = max(with_ref, key=lambda r: r["shape"][0] * r["shape"][1], default=None)
    return {
        "cases": len(rows),
        "min_dice": min((r["dice"] for r in with_ref), default=float("nan")),
        "wrong_names": sum(r["wrong_names"] for r in rows),
        "named_right": f"{right} of {levels}",
        "named_right_share": right / levels if levels else float("nan"),
        "named_right_anchored": f"{anchored_right} of {anchored_levels}",
        "named_right_anchored_share": anchored_right / anchored_levels if anchored_levels else float("nan"),
        "largest": largest,
        "median_level_dice": statistics.median(dices) if dices else float("nan"),
        "slower_than_paper": sum(r["seconds"] > r["paper_seconds"] for r in rows),
    }


def print_rows(rows):
    print(
        "| case | Dice | P | R | levels found (top down) | named right | wrong names | "
        "median level Dice | s | paper s |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        if "dice" in r:
            dice = f"{r['dice']:.3f} | {r['precision']:.2f} | {r['recall']:.2f}"
            right = f"{len(r['named_right'])} of {len(r['reference_levels'])}"
            level = statistics.median(r["level_dice"].values()) if r["level_dice"] else float("nan")
            level = f"{level:.2f}"
        else:
            dice = f"no reference ({r['mask_ml']:.0f} mL masked) | - | -"
            right, level = "-", "-"
        wrong = ", ".join(r.get("wrong", [])) or str(r["wrong_names"])
        found = ", ".join(r["names"]) or "-"
        if "aorta_in_mask" in r:
            found += f" (aorta in mask {100 * r['aorta_in_mask']:.1f}%)"
        print(
            f"| {r['case']} | {dice} | {found} | {right} | {wrong} | {level} | "
            f"{r['seconds']:.2f} | {r['paper_seconds']:.2f} |"
        )
    s = summary(rows)
    print()
    print(
        f"Over {s['cases']} cases: lowest spine Dice {s['min_dice']:.3f} (goal >= 0.85); wrong names "
        f"{s['wrong_names']} (goal 0); reference levels named right {s['named_right']} "
        f"({100 * s['named_right_share']:.0f}%, goal >= 90%); median per-level Dice "
        f"{s['median_level_dice']:.2f} (goal >= 0.80); cases slower than the paper pipeline "
        f"{s['slower_than_paper']}."
    )
    print(
        f"Where an anchor is in view (the crops without one left out): {s['named_right_anchored']} "
        f"named right ({100 * s['named_right_anchored_share']:.0f}%)."
    )
    if s["largest"] is not None:
        big = s["largest"]
        print(
            f"The largest in-plane spine CT ({big['case']}, {big['shape'][0]} x {big['shape'][1]}): "
            f"{big['seconds']:.2f} s against the paper pipeline's {big['paper_seconds']:.2f} s "
            f"({big['seconds'] / big['paper_seconds']:.2f}x; goal <= 1)."
        )
    print()
    print("Per-level Dice (reference level: Dice of the level holding most of it):")
    for r in rows:
        if r.get("level_dice"):
            cells = ", ".join(f"{k} {v:.2f}" for k, v in r["level_dice"].items())
            print(f"- {r['case']}: {cells}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1, help="runs per median (default 1)")
    parser.add_argument("--only", help="only the cases whose label contains this")
    args = parser.parse_args(argv)
    rows = measure(args.runs, args.only)
    print_rows(rows)
    return 0
