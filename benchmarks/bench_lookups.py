"""Skipping where nothing can be skipped: grayscale (every brick may show) on the head CT S2020 and
the real CT at 0.75 mm, the stock GPU mapper beside spinevtk with skipping off and on, Phong,
step 0.5 voxel, interleaved rounds, median frame; the two spinevtk pictures compared pixel for
pixel and against the stock mapper's.

    python benchmarks/bench_lookups.py [--window 256] [--rounds 3] [--tf grayscale]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

import numpy as np

from spinevtk.bench.pareto import _actor, _Timer, psnr_drawn, scene

PEERS = {
    "stock GPU mapper": ("VTK GPU mapper (stock)", "auto"),
    "spinevtk, skip off": ("spinevtk", "off"),
    "spinevtk, skipping": ("spinevtk", "auto"),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--window", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--tf", default="grayscale")
    args = parser.parse_args(argv)
    for name in ("head", "real"):
        image, label = scene(name)
        if image is None:
            print(f"{label}: skipped")
            continue
        timer = _Timer(image, args.window, 3)
        times = {peer: [] for peer in PEERS}
        pixels = {}
        for _ in range(args.rounds):
            for peer, (renderer, skip) in PEERS.items():
                setting = {"step": 0.5, "image_sample_distance": 1.0, "preintegrate": False, "skip": skip}
                actor, _ = _actor(image, renderer, setting, tf=args.tf)
                result = timer.run(actor)
                times[peer].append(result["frame_s"])
                pixels[peer] = result["pixels"]
        median = {peer: statistics.median(v) for peer, v in times.items()}
        stock = median["stock GPU mapper"]
        cells = ", ".join(f"{peer} {s:.3f} s ({stock / s:.2f}x the stock fps)" for peer, s in median.items())
        same = np.array_equal(pixels["spinevtk, skipping"], pixels["spinevtk, skip off"])
        close = psnr_drawn(pixels["spinevtk, skipping"], pixels["stock GPU mapper"])
        print(
            f"{label}, {args.tf}, {args.window}x{args.window}: {cells}; skipping's picture "
            f"{'identical to' if same else 'DIFFERENT from'} skip off's, {close:.1f} dB from the stock "
            f"mapper's; load average {os.getloadavg()[0]:.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
