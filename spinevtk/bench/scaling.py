"""Cost as volumes grow: frame time, first frame, transfer-function change and peak memory.

    python benchmarks/bench_render_scaling.py [--slices 40,160,640,1500] [--window 512] [--frames 3]
        [--baseline DIR] [--no-texture-limit]

Volumes of 512 x 512 pixels (0.75 mm) and N slices of 1 mm, made by stacking the 40-slice
phantom, are rendered by spinevtk (phong, skip="auto"), VTK's stock GPU mapper and its
fixed-point CPU mapper at the same step (0.5 voxel), transfer function and view. Each renderer
and size runs in a fresh process, so that the peak memory (VmHWM, reset once the volume is
built) is its own: ``peak_mb`` is the process's whole peak, ``rise_mb`` what rendering added to
the volume alone. The largest size is also drawn through the texture-limit path
(``max_texture_size=1024``: a block-averaged copy), the way a GPU with a smaller 3D texture
limit would draw it.

The transfer-function change is the time from setting another preset (ct-bone to "spine") to the
end of the next frame: for spinevtk that includes the brick codes, for the peers VTK's own table
rebuild. "Beyond the frame" subtracts the faster of two frames drawn after it with the new
preset at the same view: what the change itself costs (``tf_set_s`` is the set call alone, in
the JSON rows).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["measure", "tables", "plot", "main", "RENDERERS"]

RENDERERS = ("spinevtk", "VTK GPU mapper (stock)", "VTK fixed-point CPU mapper")
TEXTURE_LIMIT_RENDERER = "spinevtk, texture limit 1024"

_CHILD = r"""
import json, statistics, sys, time, warnings
from pathlib import Path
import numpy as np
import pyvista as pv
import spinevtk as sv
from spinevtk.bench.render import peer_actor
from spinevtk.render import set_view

def status(key):
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024

warnings.simplefilter("ignore")
SLICES, RENDERER, WINDOW, FRAMES = SLICES_, RENDERER_, WINDOW_, FRAMES_
base, _ = sv.data.spine_phantom(shape=(40, 512, 512), seed=0, spacing=(0.75, 0.75, 1.0))
tile = np.asarray(base.active_scalars).reshape(40, 512, 512)
values = np.concatenate([tile if k % 2 == 0 else tile[::-1] for k in range(-(-SLICES // 40))])[:SLICES]
image = pv.ImageData(dimensions=(512, 512, SLICES), spacing=(0.75, 0.75, 1.0))
image.point_data["HU"] = values.reshape(-1)
del base, tile, values
volume_mb = status("VmRSS")
Path("/proc/self/clear_refs").write_text("5")  # the peak from here on: rendering's own
started = time.perf_counter()
plotter = pv.Plotter(off_screen=True, window_size=(WINDOW, WINDOW), lighting="none")
plotter.add_light(pv.Light(light_type="headlight"))
plotter.set_background("black")
step = 0.5
if RENDERER.startswith("spinevtk"):
    limit = 1024 if "texture limit" in RENDERER else None
    vol = sv.SpineVolume(image, tf="ct-bone", mode="phong", step_size=step, max_texture_size=limit, max_steps=100000)
    actor = vol.actor
    def change():
        vol.set(tf=CHANGED_TF)
else:
    actor = peer_actor(image, "gpu" if "GPU" in RENDERER else "cpu", step * 0.75)
    def change():
        colour, opacity = sv.TransferFunction.preset(CHANGED_TF).to_vtk(image)
        actor.GetProperty().SetColor(colour)
        actor.GetProperty().SetScalarOpacity(opacity)
plotter.renderer.AddVolume(actor)
set_view(plotter.renderer, actor.GetBounds(), "anterior")
plotter.camera_set = True
plotter.ren_win.Render()
first = time.perf_counter() - started
camera = plotter.renderer.GetActiveCamera()
camera.Azimuth(2.0)
plotter.ren_win.Render()
times = []
for _ in range(FRAMES):
    camera.Azimuth(2.0)
    t = time.perf_counter()
    plotter.ren_win.Render()
    times.append(time.perf_counter() - t)
t = time.perf_counter()
change()
tf_set = time.perf_counter() - t
plotter.ren_win.Render()
tf_change = time.perf_counter() - t
after = []  # the new transfer function's own frame, at the same view
for _ in range(2):
    t = time.perf_counter()
    plotter.ren_win.Render()
    after.append(time.perf_counter() - t)
frame = statistics.median(times)
peak = status("VmHWM")
print(json.dumps({"slices": SLICES, "renderer": RENDERER, "first_frame_s": first, "frame_s": frame,
                  "tf_change_s": tf_change, "tf_change_over_frame": tf_change / frame,
                  "tf_change_beyond_frame_s": tf_change - min(after), "tf_set_s": tf_set,
                  "volume_rss_mb": volume_mb, "peak_mb": peak, "rise_mb": peak - volume_mb}))
"""


CHANGED_TF = "spine"  # the change timed: ct-bone (the frames) to spinevtk's default preset


def _child(slices: int, renderer: str, window: int, frames: int, baseline: str | None = None) -> dict:
    """One renderer and size in a fresh process; ``baseline``: a folder holding another checkout's
    ``spinevtk`` package, imported instead of this one (a before/after row in the same run)."""
    code = (
        _CHILD.replace("CHANGED_TF", repr(CHANGED_TF))
        .replace("SLICES_", str(slices))
        .replace("RENDERER_", repr(renderer))
        .replace("WINDOW_", str(window))
        .replace("FRAMES_", str(frames))
    )
    env = dict(os.environ)
    if baseline is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(baseline), env.get("PYTHONPATH")) if p)
    # run from the baseline's folder: ``-c`` puts the working directory first on sys.path
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=baseline)
    label = renderer if baseline is None else f"{renderer} (baseline {Path(baseline).name})"
    if out.returncode != 0:
        return {
            "slices": slices,
            "renderer": label,
            "error": (out.stderr.strip().splitlines() or ["?"])[-1],
        }
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "renderer": label}


def measure(
    slices=(40, 160), window: int = 512, frames: int = 3, progress=None, baseline=None, texture_limit=True
) -> list[dict]:
    """One row per size and renderer (a failed child gives a row with ``error``); ``baseline``: a
    folder with another checkout's ``spinevtk`` whose spinevtk row comes first at every size."""
    from .._progress import progress_bar

    jobs = [(n, r, None) for n in slices for r in RENDERERS]
    if baseline is not None:
        jobs = [job for n in slices for job in [(n, RENDERERS[0], baseline)] + [j for j in jobs if j[0] == n]]
    if texture_limit:
        jobs.append((max(slices), TEXTURE_LIMIT_RENDERER, None))
    return [
        _child(n, r, window, frames, base)
        for n, r, base in progress_bar(jobs, "cost as volumes grow", progress)
    ]


def tables(rows: list[dict]) -> str:
    lines = [
        "| slices | renderer | first frame s | frame s | vs spinevtk frame | TF change s | "
        "TF change beyond the frame s | peak MB | rise over the volume MB | rise / stock GPU's |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    good = [r for r in rows if "error" not in r]
    ours = {r["slices"]: r for r in good if r["renderer"] == "spinevtk"}
    stock = {r["slices"]: r for r in good if r["renderer"] == RENDERERS[1]}
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['slices']} | {r['renderer']} | failed: {r['error']} | | | | | | | |")
            continue
        ratio = r["frame_s"] / ours[r["slices"]]["frame_s"] if r["slices"] in ours else float("nan")
        rise = r["rise_mb"] / stock[r["slices"]]["rise_mb"] if r["slices"] in stock else float("nan")
        beyond = r.get("tf_change_beyond_frame_s", float("nan"))
        lines.append(
            f"| {r['slices']} | {r['renderer']} | {r['first_frame_s']:.2f} | {r['frame_s']:.3f} | "
            f"{ratio:.2f} | {r['tf_change_s']:.3f} | {beyond:.3f} | {r['peak_mb']:.0f} | "
            f"{r['rise_mb']:.0f} | {rise:.2f} |"
        )
    return "\n".join(lines)


def plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._files import atomic_path

    fig, axes = plt.subplots(1, 3, figsize=(10, 3.3))
    for renderer in RENDERERS:
        good = sorted(
            (r for r in rows if r["renderer"] == renderer and "error" not in r), key=lambda r: r["slices"]
        )
        n = [r["slices"] for r in good]
        for ax, key in zip(axes, ("frame_s", "first_frame_s", "peak_mb")):
            ax.plot(n, [r[key] for r in good], "o-", label=renderer)
    for ax, label in zip(axes, ("frame s", "first frame s", "peak MB")):
        ax.set_xscale("log"), ax.set_yscale("log")
        ax.set_xlabel("slices of 512 x 512")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    fig.suptitle("cost as volumes grow (phong, step 0.5 voxel)", fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slices", default="40,160,640,1500")
    parser.add_argument("--window", type=int, default=512)
    parser.add_argument("--frames", type=int, default=3)
    parser.add_argument("--json", help="also write the rows here")
    parser.add_argument("--plot", help="a PNG of frame time, first frame and peak memory against size")
    parser.add_argument(
        "--baseline",
        help="a folder holding another revision's spinevtk package (e.g. `git archive main | tar -x -C DIR`): "
        "its spinevtk row is measured beside this one's",
    )
    parser.add_argument("--no-texture-limit", action="store_true", help="leave out the texture-limit row")
    args = parser.parse_args(argv)
    rows = measure(
        tuple(int(v) for v in args.slices.split(",")),
        args.window,
        args.frames,
        progress=False,
        baseline=args.baseline,
        texture_limit=not args.no_texture_limit,
    )
    print(f"cost as volumes grow: {args.window}x{args.window} window, median of {args.frames} frames\n")
    print(tables(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    if args.plot:
        plot(rows, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
