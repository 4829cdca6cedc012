"""Segmentation benchmark: time and Dice of each method beside the plain scipy/scikit-image pipeline.

For each volume (the phantom at the paper's 40 x 512 x 512, and the real S2020 head-phantom CT
when ../shared is there) and each method, it prints the median time of ``segment_spine`` over
several runs, the median time of the plain pipeline doing the same steps with whole-volume
scipy/scikit-image calls (for "spine", which has no plain twin, the plain paper pipeline: its
time goal), the speed ratio, whether the two masks are identical, and the Dice against the
phantom's truth (mask voxels for S2020, which has no truth). A second table trades options
against accuracy on the phantom. A third, when ../shared holds the real abdomen CT with its
reference, gives Dice, precision and recall against TotalSegmentator for each method and for
the spine method with each of its steps switched off, on the CT as it is and resampled to
0.75 mm in-plane (a clinical grid), with the plain paper pipeline's time beside.

Run from the repository root::

    .venv/bin/python benchmarks/bench_segment.py [--runs 7] [--ref-runs 3] [--no-s2020]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi
from skimage.filters import threshold_otsu

from spinevtk import normalize, read_dicom
from spinevtk.data import spine_phantom
from spinevtk.errors import SpinevtkWarning
from spinevtk.segment import AIR_HU, BONE_FLOOR_HU, dice, segment_spine
from spinevtk.segment._input import _Volume
from spinevtk.segment.spine import Steps, spine_mask

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
S2020 = SHARED / "dicom" / "philips_exam" / "S2020"
REAL_CT = SHARED / "real" / "ts_abdomen"
GOALS = {"paper": 0.15, "bone": 0.30}  # seconds, at 40 x 512 x 512 (issue 3)
ABLATION = [("spine (every step)", Steps())] + [
    (f"spine without {name.replace('_', ' ')}", Steps(**{name: False}))
    for name in (
        "symmetry",
        "body_prior",
        "follow_bone",
        "vessels",
        "split_joints",
        "fill_across",
        "sacral_fill",
        "trim_rim",
        "refine",
    )
]


# --------------------------------------------------------------------------------------------
# The plain pipelines
# --------------------------------------------------------------------------------------------
def plain_paper(hu):
    """Eqs. 2-5 with whole-volume calls (V >= tau is V > skimage's t; padded closing)."""
    v = normalize(hu)
    labels, _ = ndi.label(v > threshold_otsu(v.reshape(-1)))
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    opened = ndi.binary_opening(labels == np.argmax(sizes), np.ones((3, 3, 3), bool))
    return ndi.binary_closing(np.pad(opened, 1), np.ones((3, 3, 3), bool))[1:-1, 1:-1, 1:-1]


def plain_bone(img):
    """method="bone" as its docstring says, with whole-volume scipy calls."""
    nx, ny, nz = img.dimensions
    hu = np.asarray(img.active_scalars).reshape(nz, ny, nx)
    spacing, origin = np.array(img.spacing), np.array(img.origin)
    matrix = np.asarray(img.direction_matrix)

    def world(xyz):
        return origin + (np.asarray(xyz, float) * spacing) @ matrix.T

    element = np.ones(tuple(3 if s <= 1.5 and n >= 3 else 1 for s, n in zip(spacing[::-1], hu.shape)), bool)
    rim = np.ones((1,) + element.shape[1:], bool)
    low = hu >= BONE_FLOOR_HU
    dense = threshold_otsu(hu[low]) + 1
    core = ndi.binary_erosion(low, rim) | ((hu >= dense) & low)
    opened = ndi.binary_opening(core, element)
    labels, n = ndi.label(opened)
    ids = np.arange(1, n + 1)

    step = max(1, min(int(round(3.0 / min(spacing[:2]))), min(ny, nx) // 32))
    coarse, _ = ndi.label(hu[:, ::step, ::step] > AIR_HU)
    sizes = np.bincount(coarse.ravel())
    sizes[0] = 0
    body = coarse == np.argmax(sizes)
    body = np.stack([ndi.binary_fill_holes(s) for s in body])
    bz, by, bx = np.nonzero(body)
    mid = world([[bx.mean() * step, by.mean() * step, bz.mean()]])[0]

    def box_ranges(lo, hi):
        corners = world([np.where(np.array(b, bool), hi, lo) for b in np.ndindex(2, 2, 2)])
        return (
            np.ptp(corners[:, 0]),
            corners[:, 0].min(),
            corners[:, 0].max(),
            corners[:, 1].min(),
            corners[:, 1].max(),
        )

    width = box_ranges(
        [bx.min() * step, by.min() * step, bz.min()], [bx.max() * step, by.max() * step, bz.max()]
    )[0]
    centres = np.array(ndi.center_of_mass(opened, labels, ids))[:, ::-1]  # (x, y, z)
    boxes = [
        box_ranges([s.start for s in b][::-1], [s.stop - 1 for s in b][::-1])
        for b in ndi.find_objects(labels)
    ]
    cell = np.clip(np.rint(centres / (step, step, 1)).astype(int), 0, np.array(body.shape[::-1]) - 1)
    in_body = body[cell[:, 2], cell[:, 1], cell[:, 0]]
    flat = np.array([(w > 0.5 * width) and (y1 - y0 < w / 7) for w, _, _, y0, y1 in boxes])
    inside = in_body & ~flat
    wc = world(centres)
    column = np.array(
        [ok and x0 <= mid[0] <= x1 and c[1] >= mid[1] for ok, (_, x0, x1, _, _), c in zip(inside, boxes, wc)]
    )
    if not column.any():  # no midline bone: the largest one in the body
        pool = inside if inside.any() else np.ones(n, bool)
        column[ids[pool][np.argmax(np.bincount(labels.ravel())[1:][pool])] - 1] = True
    x_lo = min(b[1] for b, c in zip(boxes, column) if c)
    x_hi = max(b[2] for b, c in zip(boxes, column) if c)
    y_lo = min(b[3] for b, c in zip(boxes, column) if c)
    y_hi = max(b[4] for b, c in zip(boxes, column) if c)
    near = inside & (wc[:, 0] >= x_lo) & (wc[:, 0] <= x_hi) & (wc[:, 1] >= y_lo) & (wc[:, 1] <= y_hi)
    selected = np.isin(labels, ids[column | near])
    pad = [(k // 2, k // 2) for k in element.shape]
    closed = ndi.binary_closing(np.pad(selected, pad), element)
    closed = closed[tuple(slice(p, m - p) for (p, _), m in zip(pad, closed.shape))]
    return ndi.binary_fill_holes(closed)


# --------------------------------------------------------------------------------------------
# Measuring
# --------------------------------------------------------------------------------------------
def median_time(fn, runs):
    times, result = [], None
    for _ in range(runs):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def measure(name, img, truth, runs, ref_runs):
    """Rows of each method beside its plain pipeline ("spine": beside the plain paper pipeline)."""
    rows = []
    nx, ny, nz = img.dimensions
    hu = np.asarray(img.active_scalars).reshape(nz, ny, nx)
    size = f"{nz}x{ny}x{nx}"
    paper_ref = None
    for method, plain in (
        ("paper", lambda: plain_paper(hu)),
        ("bone", lambda: plain_bone(img)),
        ("spine", None),
    ):
        fast, seg = median_time(lambda: segment_spine(img, method), runs)
        if plain is None:
            ref, same = paper_ref, None
        else:
            ref, expected = median_time(plain, ref_runs)
            same = bool(np.array_equal(seg.array.astype(bool), expected))
        paper_ref = ref if method == "paper" else paper_ref
        rows.append(
            {
                "data": name,
                "method": method,
                "size": size,
                "time": fast,
                "ref": ref,
                "peer": "plain paper pipeline" if plain is None else f"plain {method} pipeline",
                "ratio": ref / fast,
                "same": same,
                "dice": dice(seg.mask, truth) if truth is not None else None,
                "voxels": seg.voxels,
                "goal": GOALS.get(method) if name == "phantom" else None,
                "warnings": len(seg.warnings),
            }
        )
    return rows


def real_ct(runs, ref_runs):
    """Dice, precision, recall against TotalSegmentator on the shared real CT (as it is and at
    0.75 mm in-plane): each method, and the spine method with each step off. None without it."""
    if not REAL_CT.is_dir():
        return None
    import pyvista as pv
    from scipy import ndimage

    img = read_dicom(REAL_CT / "dicom", progress=False)
    truth = np.load(REAL_CT / "reference_spine.npz")["labels"] > 0
    nx, ny, nz = img.dimensions
    hu = np.asarray(img.active_scalars).reshape(nz, ny, nx)
    fine_hu = np.rint(ndimage.zoom(hu.astype(np.float32), (1, 4, 4), order=1)).astype(np.int16)
    fine_truth = ndimage.zoom(truth.astype(np.uint8), (1, 4, 4), order=0) > 0
    fine = pv.ImageData(
        dimensions=fine_hu.shape[::-1], spacing=(0.75, 0.75, img.spacing[2]), origin=img.origin
    )
    fine.point_data["HU"] = fine_hu.reshape(-1)
    cases = []
    for label, image, values, reference in (
        ("real CT, 3 mm", img, hu, truth),
        ("real CT at 0.75 mm in-plane", fine, fine_hu, fine_truth),
    ):
        plain_s, _ = median_time(lambda: plain_paper(values), ref_runs)
        rows = []
        for method in ("paper", "bone", "spine"):
            t, seg = median_time(lambda: segment_spine(image, method), runs)
            rows.append(_scores(f"{method}", t, seg.array.astype(bool), reference))
        volume = _Volume(values, tuple(map(float, image.spacing)), tuple(map(float, image.origin)), np.eye(3))
        for variant, steps in ABLATION[1:]:
            t, (mask, _, _) = median_time(lambda: spine_mask(volume, steps=steps), runs)
            rows.append(
                _scores(variant, t, np.zeros(values.shape, bool) if mask is None else mask, reference)
            )
        cases.append(
            {"data": label, "size": "x".join(map(str, values.shape)), "plain_paper_s": plain_s, "rows": rows}
        )
    return cases


def _scores(label, seconds, mask, truth):
    both = int(np.count_nonzero(mask & truth))
    return {
        "variant": label,
        "median_s": seconds,
        "dice": dice(mask, truth),
        "precision": both / max(1, int(np.count_nonzero(mask))),
        "recall": both / int(np.count_nonzero(truth)),
    }


def tradeoffs(img, truth, runs):
    variants = [
        ("bone (default)", {}),
        ("bone, paper's 3x3x3 element", {"structure": np.ones((3, 3, 3), bool)}),
        ("bone, 26-connectivity", {"connectivity": 3}),
        ("bone, no hole filling", {"fill_holes": False}),
        ("bone, plain 150 HU threshold", {"threshold": BONE_FLOOR_HU}),
        ("bone, plain 400 HU threshold", {"threshold": 400.0}),
        ("paper (default)", {"method": "paper"}),
        ("paper, 26-connectivity", {"method": "paper", "connectivity": 3}),
        ("spine (the default method)", {"method": "spine"}),
    ]
    rows = []
    for label, options in variants:
        options = dict(options)
        method = options.pop("method", "bone")
        t, seg = median_time(lambda: segment_spine(img, method, **options), runs)
        rows.append((label, t, dice(seg.mask, truth), seg.voxels))
    return rows


def print_table(rows):
    print(
        f"{'data':8} {'method':6} {'size':12} {'median s':>9} {'plain s':>8} {'ratio':>6} "
        f"{'identical':>9} {'Dice':>6} {'mask voxels':>11} {'goal s':>7}  peer"
    )
    for r in rows:
        dice_text = f"{r['dice']:.4f}" if r["dice"] is not None else "-"
        goal = "-" if r["goal"] is None else f"{r['goal']:.2f} {'ok' if r['time'] <= r['goal'] else 'MISSED'}"
        same = "-" if r["same"] is None else "yes" if r["same"] else "NO"
        print(
            f"{r['data']:8} {r['method']:6} {r['size']:12} {r['time']:9.3f} {r['ref']:8.3f} {r['ratio']:6.1f} "
            f"{same:>9} {dice_text:>6} {r['voxels']:11d} {goal:>7}  {r['peer']}"
        )


def print_real_ct(cases):
    for case in cases:
        print(
            f"\n{case['data']} ({case['size']}), against TotalSegmentator; the plain paper pipeline takes "
            f"{case['plain_paper_s']:.3f} s here:"
        )
        print(f"{'variant':34} {'median s':>9} {'vs paper':>8} {'Dice':>6} {'precision':>9} {'recall':>6}")
        for r in case["rows"]:
            print(
                f"{r['variant']:34} {r['median_s']:9.3f} {case['plain_paper_s'] / r['median_s']:8.2f} "
                f"{r['dice']:6.3f} {r['precision']:9.3f} {r['recall']:6.3f}"
            )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="runs of segment_spine per median")
    parser.add_argument("--ref-runs", type=int, default=3, help="runs of the plain pipeline per median")
    parser.add_argument(
        "--no-s2020", action="store_true", help="skip the real CTs (S2020 and the abdomen CT)"
    )
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", SpinevtkWarning)

    print(
        f"spinevtk segmentation benchmark; {platform.processor() or platform.machine()}, "
        f"{len(__import__('os').sched_getaffinity(0))} cores; median of {args.runs} runs "
        f"(plain pipeline: {args.ref_runs})"
    )
    img, truth = spine_phantom((40, 512, 512), seed=0)
    rows = measure("phantom", img, truth, args.runs, args.ref_runs)
    if args.no_s2020:
        pass
    elif S2020.is_dir():
        rows += measure("S2020", read_dicom(S2020, progress=False), None, args.runs, args.ref_runs)
    else:
        print(f"(S2020 not found at {S2020}; skipped)")
    print()
    print_table(rows)

    print()
    print("Options against accuracy, phantom 40x512x512 (Dice against the vertebra truth):")
    print(f"{'variant':32} {'median s':>9} {'Dice':>7} {'mask voxels':>11}")
    for label, t, d, voxels in tradeoffs(img, truth, args.runs):
        print(f"{label:32} {t:9.3f} {d:7.4f} {voxels:11d}")
    cases = None if args.no_s2020 else real_ct(args.runs, args.ref_runs)
    if cases:
        print_real_ct(cases)
    elif not args.no_s2020:
        print(f"(the real CT with a reference is not at {REAL_CT}; skipped)")


if __name__ == "__main__":
    main()
