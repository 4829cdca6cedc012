"""Fluid interaction: the viewer driven from a script, frame rate while moving and the still frame.

python benchmarks/bench_viewer.py [--size 40x512x512] [--window 800] [--frames 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

from .render import psnr


def measure(image, mask, window: int = 800, frames: int = 10) -> dict:
    """Median frame times while the camera turns, with and without the interaction's level of detail."""
    from ..viewer import Viewer

    viewer = Viewer(image, mask=mask, off_screen=True, window_size=(window, window))
    try:
        viewer.pixels()
        still_s = _turn(viewer, frames)
        style = viewer.plotter.iren.interactor.GetInteractorStyle()
        style.InvokeEvent("StartInteractionEvent")  # as a mouse press does
        moving_s = _turn(viewer, frames)
        moving = viewer.pixels().astype(float)
        released = time.perf_counter()
        style.InvokeEvent("EndInteractionEvent")  # the viewer draws its full-quality frame now
        back_s = time.perf_counter() - released
        still = viewer.pixels().astype(float)  # the same camera, full quality
        return {
            "window": window,
            "still_fps": 1 / still_s,
            "interactive_fps": 1 / moving_s,
            "still_after_release_s": back_s,
            "interactive_quality": dict(viewer.interactive_quality),
            "psnr_interactive_vs_still_db": psnr(moving, still),
        }
    finally:
        viewer.plotter.close()


def _turn(viewer, frames: int) -> float:
    camera, times = viewer.plotter.renderer.GetActiveCamera(), []
    camera.Azimuth(2.0)
    viewer.plotter.ren_win.Render()  # a first frame at this quality builds its shader variant
    for _ in range(frames):
        camera.Azimuth(2.0)
        started = time.perf_counter()
        viewer.plotter.ren_win.Render()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def measure_in_fresh_process(size, window: int, frames: int, path=None) -> dict:
    """:func:`measure` in its own interpreter, so that earlier GL contexts cannot slow it."""
    import json
    import subprocess
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "viewer.json"
        command = [
            sys.executable,
            "-m",
            "spinevtk.bench.viewer",
            "--size",
            "x".join(map(str, size)),
            "--window",
            str(window),
            "--frames",
            str(frames),
            "--json",
            str(out),
        ]
        if path is not None:
            command += ["--dicom", str(path)]
        subprocess.run(command, check=True, capture_output=True, text=True)
        return json.loads(out.read_text())


def main(argv=None) -> int:
    import spinevtk as sv
    from spinevtk.viewer.detail import INTERACTIVE_FPS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="40x512x512")
    parser.add_argument("--dicom", help="a DICOM folder instead of the phantom")
    parser.add_argument("--window", type=int, default=800)
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--json", help="write the figures here instead of printing them")
    args = parser.parse_args(argv)
    shape = tuple(int(v) for v in args.size.split("x"))
    if args.dicom:
        image = sv.read_dicom(args.dicom, progress=False)
    else:  # an adult's 384 mm field, as spinevtk bench uses
        image, _ = sv.data.spine_phantom(
            shape=shape, seed=0, spacing=(384.0 / shape[2], 384.0 / shape[1], 3.0)
        )
    figures = measure(image, sv.segment_spine(image).mask, args.window, args.frames)
    if args.json:
        import json
        from pathlib import Path

        Path(args.json).write_text(json.dumps(figures))
        return 0
    source = args.dicom or f"the phantom {args.size}"
    print(
        f"viewer on {source}, {args.window}x{args.window}, the default look: still "
        f"{figures['still_fps']:.1f} fps, while moving {figures['interactive_fps']:.1f} fps "
        f"(reached {figures['interactive_quality']}, held to {INTERACTIVE_FPS:g} fps), the full-quality frame "
        f"{figures['still_after_release_s']:.2f} s after the release; interactive frame against the still "
        f"one: {figures['psnr_interactive_vs_still_db']:.1f} dB; load average {os.getloadavg()[0]:.1f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
