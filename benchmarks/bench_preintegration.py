"""Pre-integration where it is meant to help: a thin band of the transfer function on a sharp edge.

    python benchmarks/bench_preintegration.py [--window 128]

A sphere of 1500 HU in -1000 HU (Gaussian edge, sigma 1 voxel; 40^3, int16) under a band that is
opaque only between 250 and 350 HU, i.e. a shell about a tenth of a voxel thick: unshaded
spinevtk at each step with and without pre-integration, PSNR (over the drawn pixels) against
spinevtk at 0.05 voxel without it, and the median frame time of each.
"""

import argparse
import statistics
import sys
import time

import numpy as np
import pyvista as pv
from scipy import ndimage

import spinevtk as sv
from spinevtk.bench.pareto import psnr_drawn
from spinevtk.render import set_view

BAND = sv.TransferFunction(
    [
        (-1024, (0.2, 0.2, 0.2), 0.0),
        (250, (1.0, 0.9, 0.7), 0.0),
        (300, (1.0, 0.6, 0.3), 0.8),
        (350, (0.9, 0.9, 1.0), 0.0),
        (3071, (1, 1, 1), 0.0),
    ],
    units="HU",
)


def sphere(n=40, radius=12.0):
    image = pv.ImageData(dimensions=(n, n, n), origin=(-(n - 1) / 2,) * 3)
    r = np.linalg.norm(image.points, axis=1)
    values = ndimage.gaussian_filter(np.where(r < radius, 1500.0, -1000.0).reshape(n, n, n), 1.0)
    image.point_data["HU"] = values.reshape(-1).astype(np.int16)
    return image


def render(image, window, frames, **kwargs):
    plotter = pv.Plotter(off_screen=True, window_size=(window, window))
    plotter.set_background("black")
    volume = sv.SpineVolume(image, tf=BAND, mode="unshaded", max_steps=100000, **kwargs)
    plotter.renderer.AddVolume(volume.actor)
    set_view(plotter.renderer, volume.actor.GetBounds(), "anterior")
    plotter.camera_set = True
    pixels = plotter.screenshot(None, return_img=True)[..., :3].astype(float)
    times = []
    for _ in range(frames):
        started = time.perf_counter()
        plotter.ren_win.Render()
        times.append(time.perf_counter() - started)
    volume.check()
    plotter.close()
    return pixels, statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--window", type=int, default=128)
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args(argv)
    image = sphere()
    reference, _ = render(image, args.window, 1, step_size=0.05)
    print(
        f"thin band (250..350 HU) on a sharp sphere, {args.window}x{args.window}, unshaded; "
        "reference: step 0.05 voxel, point samples"
    )
    print(
        f"{'step voxels':>11s} {'plain dB':>9s} {'pre-integrated dB':>18s} {'plain ms':>9s} {'pre-integrated ms':>18s}"
    )
    for step in (0.5, 1.0, 2.0, 4.0):
        plain, plain_s = render(image, args.window, args.frames, step_size=step)
        pre, pre_s = render(image, args.window, args.frames, step_size=step, preintegrate=True)
        print(
            f"{step:11g} {psnr_drawn(plain, reference):9.1f} {psnr_drawn(pre, reference):18.1f} "
            f"{plain_s * 1e3:9.1f} {pre_s * 1e3:18.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
