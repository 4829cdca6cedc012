"""Render benchmark: spinevtk beside VTK's stock GPU and fixed-point CPU mappers, modes, memory.

    python benchmarks/bench_render.py [--dicom FOLDER] [--size 40x512x512] [--window 512] [--frames 5]

Every renderer draws the same image, transfer function ("ct-bone"), view, sample distance and
light (a headlight).
Frame times are medians over ``--frames`` renders with the camera turning 2 degrees between
frames; PSNR, over the pixels either picture draws, is against the stock GPU mapper. Speed
against error on one converged reference is spinevtk.bench.pareto (bench_render_pareto.py).
Peak memory is measured in a fresh process: load, segment and render one frame.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pyvista as pv
import vtk

import spinevtk as sv
from spinevtk.render import set_view


def _image(args):
    if args.dicom:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return sv.read_dicom(args.dicom, progress=False), Path(args.dicom).name
    shape = tuple(int(v) for v in args.size.split("x"))
    return sv.data.spine_phantom(shape=shape, seed=0)[0], f"phantom {args.size}"


def peer_actor(image, kind: str, step_mm: float, tf: str = "ct-bone"):
    """VTK's own renderer of ``image`` ("gpu": the stock GPU mapper, "cpu": the fixed-point CPU
    mapper) with a spinevtk transfer-function preset (ct-bone by default), Phong light and
    sample distance."""
    colour, opacity = sv.TransferFunction.preset(tf).to_vtk(image)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(colour)
    prop.SetScalarOpacity(opacity)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOn()
    prop.SetAmbient(0.2), prop.SetDiffuse(0.8), prop.SetSpecular(0.3), prop.SetSpecularPower(20)
    prop.SetScalarOpacityUnitDistance(min(image.spacing))
    mapper = (
        vtk.vtkOpenGLGPUVolumeRayCastMapper() if kind == "gpu" else vtk.vtkFixedPointVolumeRayCastMapper()
    )
    mapper.SetInputData(image)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetSampleDistance(step_mm)
    if kind != "gpu":
        mapper.SetImageSampleDistance(1.0)
    actor = vtk.vtkVolume()
    actor.SetMapper(mapper)
    actor.SetProperty(prop)
    return actor


class Bench:
    def __init__(self, image, window, frames):
        self.image, self.window, self.frames = image, window, frames
        self.step_mm = 0.5 * min(image.spacing)
        self.mask = sv.segment_spine(image).mask  # for the modes that colour the segmentation

    def _plotter(self):
        # one headlight: under PyVista's light kit VTK's own Phong maps the gradient to the eye
        # with the texture matrix, which bends normals by the volume's aspect ratio; spinevtk
        # corrects that, so only under a headlight do the peers draw the same picture
        plotter = pv.Plotter(off_screen=True, window_size=(self.window, self.window), lighting="none")
        plotter.add_light(pv.Light(light_type="headlight"))
        plotter.set_background("black")
        return plotter

    def _time(self, plotter, actor) -> tuple[float, np.ndarray]:
        plotter.renderer.AddVolume(actor)
        set_view(plotter.renderer, actor.GetBounds(), "anterior")
        plotter.camera_set = True
        started = time.perf_counter()
        first = plotter.screenshot(None, return_img=True).astype(float)
        self.first_frame_s = time.perf_counter() - started  # upload, shader build and one frame
        camera = plotter.renderer.GetActiveCamera()
        camera.Azimuth(2.0)
        plotter.ren_win.Render()  # reduced image sample distances build their shader variant here
        times = []
        for _ in range(self.frames):
            camera.Azimuth(2.0)
            started = time.perf_counter()
            plotter.ren_win.Render()
            times.append(time.perf_counter() - started)
        plotter.close()
        return statistics.median(times), first

    def stock(self, kind: str):
        return self._time(self._plotter(), peer_actor(self.image, kind, self.step_mm))

    def spinevtk(self, mode="phong", skip="auto", **params):
        volume = sv.SpineVolume(self.image, tf="ct-bone", mode=mode, skip=skip, mask=self.mask, **params)
        result = self._time(self._plotter(), volume.actor)
        volume.check()
        return result


PEER_ROUNDS = 3  # the four peers are timed this many times, interleaved; medians of the rounds


def psnr(a, b) -> float:
    """PSNR in dB over the pixels either picture draws (not black in both): the empty background
    would otherwise pad every figure with perfect pixels."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    drawn = (a.reshape(-1, a.shape[-1]) if a.ndim > 1 else a[:, None]).max(axis=-1) > 0
    drawn |= (b.reshape(-1, b.shape[-1]) if b.ndim > 1 else b[:, None]).max(axis=-1) > 0
    if not drawn.any():
        return float("inf")
    difference = (a.reshape(drawn.size, -1) - b.reshape(drawn.size, -1))[drawn]
    mse = float(np.mean(difference**2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


_MEMORY_CHILD = """
import json, warnings
from pathlib import Path
def hwm():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
import spinevtk as sv, pyvista as pv
base = hwm()
warnings.simplefilter("ignore")
image = LOAD
seg = sv.segment_spine(image)
if RENDERER == "render_png":
    sv.render_png(image, None, mode="phong", tf="ct-bone", mask=seg.mask, size=(WINDOW, WINDOW))
else:
    viewer = sv.Viewer(image, mask=seg.mask, tf="ct-bone", mode="phong", off_screen=True, window_size=(WINDOW, WINDOW))
    viewer.pixels()
print(json.dumps({"baseline_mb": base, "peak_mb": hwm()}))
"""


def peak_memory(args) -> dict:
    """Load, segment and render one frame, each way, in a fresh process that imports only spinevtk.

    "peak_mb": the off-screen API (``render_png``, a bare VTK window); "viewer_peak_mb": the
    interactive viewer (a PyVista plotter with its layers).
    """
    load = (
        f"sv.read_dicom({args.dicom!r}, progress=False)"
        if args.dicom
        else f"sv.data.spine_phantom(shape={tuple(int(v) for v in args.size.split('x'))}, seed=0)[0]"
    )
    figures = {}
    for renderer, key in (("render_png", "peak_mb"), ("viewer", "viewer_peak_mb")):
        code = (
            _MEMORY_CHILD.replace("LOAD", load)
            .replace("WINDOW", str(args.window))
            .replace("RENDERER", repr(renderer))
        )
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        result = json.loads(out.stdout.strip().splitlines()[-1])
        figures["baseline_mb"], figures[key] = result["baseline_mb"], result["peak_mb"]
    return figures


def gl_renderer() -> str:
    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.Render()
    info = window.ReportCapabilities()
    window.Finalize()
    for line in info.splitlines():
        if "renderer string" in line.lower():
            return line.split(":", 1)[1].strip()
    return "unknown"


def measure(
    image,
    name: str,
    window: int = 512,
    frames: int = 5,
    quick: bool = False,
    memory_args=None,
    progress=None,
    rounds: int | None = None,
) -> dict:
    """Every render figure: peers, modes (still and interactive), speed against error, memory."""
    from .._progress import progress_bar

    bench = Bench(image, window, frames)
    figures: dict = {
        "data": name,
        "dimensions": list(image.dimensions),
        "window": window,
        "frames": frames,
        "step_mm": bench.step_mm,
        "gl_renderer": gl_renderer(),
    }
    peers = {
        "VTK GPU mapper (stock)": lambda: bench.stock("gpu"),
        "VTK fixed-point CPU mapper": lambda: bench.stock("cpu"),
        "spinevtk phong, skip=off": lambda: bench.spinevtk(skip="off"),
        "spinevtk phong, skip=auto": lambda: bench.spinevtk(skip="auto"),
    }
    rounds = rounds or (1 if quick else PEER_ROUNDS)
    timed: dict = {label: [] for label in peers}
    for _ in range(rounds):  # interleaved rounds: a slow spell of the machine hits every peer
        for label, render in peers.items():
            seconds, pixels = render()
            timed[label].append((seconds, pixels))
            if label == "spinevtk phong, skip=auto":
                figures["first_frame_s"] = bench.first_frame_s
    figures["peer_rounds"] = rounds
    results = {label: (statistics.median(s for s, _ in runs), runs[-1][1]) for label, runs in timed.items()}
    stock_s, stock_px = results["VTK GPU mapper (stock)"]
    fixed_s = results["VTK fixed-point CPU mapper"][0]
    figures["peers"] = {}
    for label, (seconds, pixels) in results.items():
        figures["peers"][label] = {
            "frame_s": seconds,
            "fps": 1 / seconds,
            "speedup_vs_stock": stock_s / seconds,
            "speedup_vs_fixed_point": fixed_s / seconds,
            "psnr_vs_stock_db": psnr(pixels, stock_px),
        }
    from ..viewer import INTERACTIVE_QUALITY

    figures["modes"] = {}
    figures["interactive_quality"] = dict(INTERACTIVE_QUALITY)  # what the viewer uses while moving
    for mode in progress_bar(sv.modes(), "render modes", progress):
        still, _ = bench.spinevtk(mode=mode)
        moving, _ = bench.spinevtk(mode=mode, **INTERACTIVE_QUALITY)
        figures["modes"][mode] = {"frame_s": still, "fps": 1 / still, "interactive_fps": 1 / moving}
    for f in figures["modes"].values():  # against Phong timed in this same loop
        f["ratio_to_phong"] = f["frame_s"] / figures["modes"]["phong"]["frame_s"]
    if memory_args is not None:
        figures["memory"] = peak_memory(memory_args)
    return figures


def tables(figures: dict) -> str:
    lines = [
        f"{'renderer':32s} {'frame s':>8s} {'fps':>7s} {'vs stock':>9s} {'vs fixed':>9s} {'PSNR vs stock':>14s}"
    ]
    for label, f in figures["peers"].items():
        lines.append(
            f"{label:32s} {f['frame_s']:8.3f} {f['fps']:7.2f} {f['speedup_vs_stock']:9.2f} "
            f"{f['speedup_vs_fixed_point']:9.2f} {f['psnr_vs_stock_db']:14.1f}"
        )
    lines += [
        "",
        f"{'mode (skip=auto)':20s} {'frame s':>8s} {'fps':>7s} {'vs phong':>9s} {'interactive fps':>16s}",
    ]
    for mode, f in figures["modes"].items():
        lines.append(
            f"{mode:20s} {f['frame_s']:8.3f} {f['fps']:7.2f} {f['ratio_to_phong']:9.2f} "
            f"{f['interactive_fps']:16.2f}"
        )
    if "memory" in figures:
        m = figures["memory"]
        lines += [
            "",
            f"peak RSS for load + segment + render one frame: {m['peak_mb']:.0f} MB with render_png, "
            f"{m['viewer_peak_mb']:.0f} MB in the viewer (interpreter with spinevtk imported: "
            f"{m['baseline_mb']:.0f} MB)",
        ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dicom", help="a DICOM folder instead of the phantom")
    parser.add_argument("--size", default="40x512x512")
    parser.add_argument("--window", type=int, default=512)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="one round of peers")
    parser.add_argument(
        "--rounds", type=int, help=f"interleaved rounds of the peers (default {PEER_ROUNDS}, 1 with --quick)"
    )
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args(argv)
    image, name = _image(args)
    figures = measure(
        image,
        name,
        args.window,
        args.frames,
        args.quick,
        memory_args=args,
        progress=False,
        rounds=args.rounds,
    )
    print(
        f"render benchmark: {name} {image.dimensions}, {args.window}x{args.window} window, "
        f"step {figures['step_mm']:.3g} mm, median of {args.frames} frames; GL: {figures['gl_renderer']}"
    )
    print(tables(figures))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
