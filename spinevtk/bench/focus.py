"""The focus setting beside the full render: ``skip="mask"`` samples only inside the spine.

    python benchmarks/bench_render_focus.py [--scene real|head|phantom] [--tf spine,ct-bone] [--frames 3]

For each scene and preset, three renderers draw the same view (Phong, step 0.5 voxel, one
headlight, the anterior view, 512 x 512): VTK's stock GPU mapper and spinevtk (``skip="auto"``),
both the full picture, and spinevtk's focus (``skip="mask"`` with the spine segmentation of
:func:`spinevtk.segment_spine`: bricks holding no voxel of it are leapt over, samples outside it
inside the other bricks are skipped). The frames are timed in interleaved rounds (the median of
each renderer's frames); the focus picture's error is stated against spinevtk's full picture
(PSNR over the pixels either draws) together with the share of the full picture's pixels it
still draws.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings

import numpy as np

__all__ = ["measure", "tables", "main"]

RENDERERS = ("VTK GPU mapper (stock)", "spinevtk, full (skip=auto)", "spinevtk, focus (skip=mask)")


def _window(actor, size: int):
    import pyvista as pv

    from ..render import set_view

    plotter = pv.Plotter(off_screen=True, window_size=(size, size), lighting="none")
    plotter.add_light(pv.Light(light_type="headlight"))
    plotter.set_background("black")
    plotter.renderer.AddVolume(actor)
    set_view(plotter.renderer, actor.GetBounds(), "anterior")
    plotter.camera_set = True
    return plotter


def measure(image, mask, tf: str, window: int = 512, frames: int = 3, rounds: int = 3) -> list[dict]:
    """One row per renderer: median frame, the pixels drawn, and the picture for comparison."""
    import spinevtk as sv

    from .render import peer_actor

    step = 0.5
    actors = {
        RENDERERS[0]: peer_actor(image, "gpu", step * min(image.spacing), tf),
        RENDERERS[1]: sv.SpineVolume(image, tf=tf, mode="phong", step_size=step, max_steps=100000).actor,
        RENDERERS[2]: sv.SpineVolume(
            image, tf=tf, mode="phong", step_size=step, max_steps=100000, skip="mask", mask=mask
        ).actor,
    }
    plotters = {name: _window(actor, window) for name, actor in actors.items()}
    pictures = {
        name: p.screenshot(None, return_img=True)[..., :3].astype(float) for name, p in plotters.items()
    }
    times = {name: [] for name in actors}
    for _ in range(rounds):
        for name, plotter in plotters.items():
            camera = plotter.renderer.GetActiveCamera()
            for _ in range(frames):
                camera.Azimuth(2.0)
                started = time.perf_counter()
                plotter.ren_win.Render()
                times[name].append(time.perf_counter() - started)
                camera.Azimuth(-2.0)  # back to the compared view
    for plotter in plotters.values():
        plotter.close()
    return [
        {"renderer": name, "frame_s": statistics.median(times[name]), "pixels": pictures[name]}
        for name in actors
    ]


def tables(label: str, tf: str, rows: list[dict], mask_share: float) -> str:
    from .pareto import psnr_drawn

    stock, full, focus = (next(r for r in rows if r["renderer"] == name) for name in RENDERERS)
    drawn_full = full["pixels"].max(-1) > 0
    drawn_focus = focus["pixels"].max(-1) > 0
    lines = [
        f"{label}, preset {tf}: the mask holds {100 * mask_share:.1f}% of the voxels",
        "",
        "| renderer | frame s | fps | vs stock GPU (fps ratio) | PSNR vs stock dB | "
        "PSNR vs spinevtk full dB |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['renderer']} | {r['frame_s']:.3f} | {1 / r['frame_s']:.2f} | "
            f"{stock['frame_s'] / r['frame_s']:.2f} | {psnr_drawn(r['pixels'], stock['pixels']):.1f} | "
            f"{psnr_drawn(r['pixels'], full['pixels']):.1f} |"
        )
    lines += [
        "",
        f"The focus draws {drawn_focus.sum()} of the full picture's {drawn_full.sum()} pixels "
        f"({100 * drawn_focus.sum() / max(drawn_full.sum(), 1):.0f}%); inside them the focus picture is "
        f"{_psnr_where(focus['pixels'], full['pixels'], drawn_focus):.1f} dB from the full one.",
    ]
    return "\n".join(lines)


def _psnr_where(a, b, where) -> float:
    if not where.any():
        return float("inf")
    mse = float(np.mean((a[where] - b[where]) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", choices=("real", "head", "phantom"), default="real")
    parser.add_argument("--tf", default="spine,ct-bone")
    parser.add_argument("--window", type=int, default=512)
    parser.add_argument("--frames", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    import spinevtk as sv

    from .pareto import scene

    warnings.simplefilter("ignore", sv.SpinevtkWarning)
    image, label = scene(args.scene)
    if image is None:
        print(f"{label}: skipped")
        return 0
    mask = sv.segment_spine(image).mask
    share = float(np.asarray(mask.active_scalars).astype(bool).mean())
    print(
        f"focus against the full render, {args.window}x{args.window} window, step 0.5 voxel, "
        f"median of {args.rounds} rounds of {args.frames} frames\n"
    )
    for tf in args.tf.split(","):
        rows = measure(image, mask, tf, args.window, args.frames, args.rounds)
        print(tables(label, tf, rows, share) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
