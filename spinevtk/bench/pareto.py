"""Speed against error on one converged reference per scene, and the Pareto fronts.

    python benchmarks/bench_render_pareto.py [--scene phantom|real|head|both] [--tf ct-bone|spine|...|all]
        [--grid default|full|goal] [--frames 3]

The reference of a scene is VTK's stock GPU mapper at a step of 0.05 voxel (Phong, the chosen
transfer-function preset, ct-bone by default, one headlight, the anterior view). Every renderer
and setting draws the same view and is measured against it: PSNR over the pixels either picture
draws, SSIM (scikit-image) over the box around them, the median frame time while the camera
turns 2 degrees a frame, and the first frame (upload, shader build and one frame). The settings
are run round-robin across renderers, so that a slow spell of the machine falls on all of them.

The goal is read off the fronts: for every point of a peer, the fastest spinevtk setting that is
at least as close to the reference, and its frame rate over the peer's.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

__all__ = ["measure", "scene", "pareto_front", "goal", "tables", "main", "REFERENCE_STEP"]

REFERENCE_STEP = 0.05  # voxels of the finest spacing
STOCK_STEPS = (0.25, 0.5, 1.0, 2.0)
FIXED_POINT_STEPS = (0.25, 0.5, 1.0, 2.0)
SPINEVTK_STEPS = (0.25, 0.5, 1.0, 2.0, 4.0)
SPINEVTK_RAYS = (1.0, 2.0)  # image sample distances (pre-integration at 1 only: it does not change the rays)
SPINEVTK_SKIP_OFF_STEPS = (0.5, 1.0)  # skipping off costs ~10x a frame: two steps show its place
EARLY_STOP = 0.95  # a lower early-ray-termination opacity than VTK's 1 - 1/255, at a few steps
EARLY_STOP_STEPS = (0.5, 1.0, 2.0)
FULL_SPINEVTK_STEPS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0)
FULL_SPINEVTK_RAYS = (1.0, 1.25, 1.5, 2.0, 3.0, 4.0)
GOAL_STEPS = (0.5, 1.0)  # grid "goal": the peers' default-quality points and spinevtk's matches
# spinevtk's cheap end (step, image sample distance), for the fixed-point mapper's error level
GOAL_COARSE = ((2.0, 1.0), (4.0, 1.0), (4.0, 2.0), (4.0, 4.0))


def scene(name: str):
    """(image, label) of a named scene: "phantom" (40 x 512 x 512, 0.75 mm in-plane, 3 mm slices),
    "real" (the shared real abdomen CT resampled to 0.75 mm in-plane, like a clinical scan) or
    "head" (the shared 140-slice head-phantom CT S2020); None where ../shared is absent."""
    import spinevtk as sv

    if name == "phantom":
        return sv.data.spine_phantom(shape=(40, 512, 512), seed=0)[0], "phantom 40x512x512"
    if name not in ("real", "head"):
        raise ValueError(f"unknown scene {name!r}")
    import pyvista as pv
    from scipy import ndimage

    from .segment import REAL_CT, S2020

    if name == "head":
        if not S2020.is_dir():
            return None, "head CT S2020 (absent)"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            img = sv.read_dicom(S2020, progress=False)
        return img, f"head CT S2020 ({'x'.join(map(str, img.dimensions[::-1]))})"

    if not REAL_CT.is_dir():
        return None, "real CT (absent)"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        img = sv.read_dicom(REAL_CT / "dicom", progress=False)
    nx, ny, nz = img.dimensions
    hu = np.asarray(img.active_scalars).reshape(nz, ny, nx).astype(np.float32)
    fine_hu = np.rint(ndimage.zoom(hu, (1, 4, 4), order=1)).astype(np.int16)
    fine = pv.ImageData(
        dimensions=fine_hu.shape[::-1], spacing=(0.75, 0.75, img.spacing[2]), origin=img.origin
    )
    fine.point_data["HU"] = fine_hu.reshape(-1)
    return fine, f"real CT at 0.75 mm in-plane ({'x'.join(map(str, fine_hu.shape))})"


class _Timer:
    """One renderer and setting: its first frame's pixels and time, then the median frame."""

    def __init__(self, image, window: int, frames: int):
        self.image, self.window, self.frames = image, window, frames

    def _plotter(self):
        import pyvista as pv

        plotter = pv.Plotter(off_screen=True, window_size=(self.window, self.window), lighting="none")
        plotter.add_light(pv.Light(light_type="headlight"))
        plotter.set_background("black")
        return plotter

    def run(self, actor, frames=None) -> dict:
        from ..render import set_view

        plotter = self._plotter()
        plotter.renderer.AddVolume(actor)
        set_view(plotter.renderer, actor.GetBounds(), "anterior")
        plotter.camera_set = True
        started = time.perf_counter()
        pixels = plotter.screenshot(None, return_img=True)[..., :3].astype(np.float64)
        first = time.perf_counter() - started
        camera = plotter.renderer.GetActiveCamera()
        camera.Azimuth(2.0)
        plotter.ren_win.Render()  # reduced image sample distances build their shader variant here
        times = []
        for _ in range(self.frames if frames is None else frames):
            camera.Azimuth(2.0)
            started = time.perf_counter()
            plotter.ren_win.Render()
            times.append(time.perf_counter() - started)
        plotter.close()
        frame = statistics.median(times) if times else first
        return {"first_frame_s": first, "frame_s": frame, "fps": 1.0 / frame, "pixels": pixels}


def _drawn(a, b):
    return (a.max(axis=-1) > 0) | (b.max(axis=-1) > 0)


def psnr_drawn(a, b) -> float:
    """PSNR (dB) over the pixels either picture draws (not black in both)."""
    drawn = _drawn(a, b)
    if not drawn.any():
        return float("inf")
    mse = float(np.mean((a[drawn] - b[drawn]) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def ssim_drawn(a, b) -> float:
    """SSIM (scikit-image) over the bounding box of the pixels either picture draws."""
    from skimage.metrics import structural_similarity

    rows, columns = np.nonzero(_drawn(a, b))
    if rows.size == 0:
        return 1.0
    window = 7  # scikit-image's default window: the box is widened to hold it where the picture allows
    box = tuple(
        _widened(lo, hi + 1, n, window)
        for lo, hi, n in ((rows.min(), rows.max(), a.shape[0]), (columns.min(), columns.max(), a.shape[1]))
    )
    side = min(s.stop - s.start for s in box)
    if side < 3:
        return float("nan")
    return float(
        structural_similarity(
            a[box], b[box], channel_axis=-1, data_range=255.0, win_size=min(window, side - (1 - side % 2))
        )
    )


def _widened(start: int, stop: int, size: int, least: int) -> slice:
    missing = max(0, least - (stop - start))
    start = max(0, start - missing // 2 - missing % 2)
    return slice(start, min(size, max(stop, start + least)))


def _settings(full):
    """Every setting, grouped by renderer. ``full``: True (the fine grid), False (the default),
    "goal" (steps 0.5 and 1 voxel for each renderer and spinevtk's cheap end: a short run for the
    goal table) or "quick"
    (one setting each, for tests)."""
    if full == "quick":
        return {
            "VTK GPU mapper (stock)": [{"step": 1.0}],
            "VTK fixed-point CPU mapper": [{"step": 1.0}],
            "spinevtk": [
                {"step": s, "image_sample_distance": 1.0, "preintegrate": p, "skip": "auto"}
                for s, p in ((0.25, False), (2.0, False), (2.0, True))
            ],
        }
    if full == "goal":
        return {
            "VTK GPU mapper (stock)": [{"step": s} for s in GOAL_STEPS],
            "VTK fixed-point CPU mapper": [{"step": s} for s in GOAL_STEPS],
            "spinevtk": [
                {"step": s, "image_sample_distance": d, "preintegrate": False, "skip": "auto"}
                for s, d in [(s, 1.0) for s in GOAL_STEPS] + list(GOAL_COARSE)
            ],
        }
    steps, rays = (FULL_SPINEVTK_STEPS, FULL_SPINEVTK_RAYS) if full else (SPINEVTK_STEPS, SPINEVTK_RAYS)
    groups = {
        "VTK GPU mapper (stock)": [{"step": s} for s in STOCK_STEPS],
        "VTK fixed-point CPU mapper": [{"step": s} for s in FIXED_POINT_STEPS],
        "spinevtk": [
            {"step": s, "image_sample_distance": d, "preintegrate": p, "skip": "auto"}
            for s in steps
            for d in rays
            for p in (False, True)
            if d == 1.0 or not p
        ],
        "spinevtk, skip off": [
            {"step": s, "image_sample_distance": 1.0, "preintegrate": False, "skip": "off"}
            for s in SPINEVTK_SKIP_OFF_STEPS
        ],
        "spinevtk, early stop": [
            {
                "step": s,
                "image_sample_distance": 1.0,
                "preintegrate": False,
                "skip": "auto",
                "termination_opacity": EARLY_STOP,
            }
            for s in EARLY_STOP_STEPS
        ],
    }
    return groups


def _actor(image, renderer: str, setting: dict, tf: str = "ct-bone"):
    import spinevtk as sv

    from .render import peer_actor

    step_mm = setting["step"] * min(image.spacing)
    if renderer == "VTK GPU mapper (stock)":
        return peer_actor(image, "gpu", step_mm, tf), None
    if renderer == "VTK fixed-point CPU mapper":
        return peer_actor(image, "cpu", step_mm, tf), None
    volume = sv.SpineVolume(
        image,
        tf=tf,
        mode="phong",
        skip=setting["skip"],
        step_size=setting["step"],
        image_sample_distance=setting["image_sample_distance"],
        preintegrate=setting["preintegrate"],
        max_steps=100000,
        termination_opacity=setting.get("termination_opacity", 1.0 - 1.0 / 255.0),
    )
    return volume.actor, volume


def measure(
    image, name: str, window: int = 512, frames: int = 3, full=False, progress=None, tf: str = "ct-bone"
) -> dict:
    """Every setting of every renderer against the scene's converged reference.

    ``full``: the finer grid of spinevtk settings; "goal": steps 0.5 and 1 of each renderer;
    "quick": one setting per renderer. ``tf``: the transfer-function preset of every renderer.

    Returns
    -------
    dict
        ``reference`` (the stock mapper at REFERENCE_STEP: frame time, and PSNR/SSIM of the stock
        mapper at twice that step against it, to show it has converged) and ``points``: one per
        renderer and setting with fps, frame_s, first_frame_s, psnr_db, ssim.
    """
    from .._progress import progress_bar
    from .render import peer_actor

    timer = _Timer(image, window, frames)
    step_mm = REFERENCE_STEP * min(image.spacing)
    reference = timer.run(peer_actor(image, "gpu", step_mm, tf), frames=0)
    check = timer.run(peer_actor(image, "gpu", 2 * step_mm, tf), frames=0)
    figures = {
        "data": name,
        "tf": tf,
        "dimensions": list(image.dimensions),
        "spacing_mm": list(image.spacing),
        "window": window,
        "frames": frames,
        "reference": {
            "renderer": "VTK GPU mapper (stock)",
            "step_voxels": REFERENCE_STEP,
            "frame_s": reference["first_frame_s"],
            "psnr_of_twice_the_step_db": psnr_drawn(check["pixels"], reference["pixels"]),
            "ssim_of_twice_the_step": ssim_drawn(check["pixels"], reference["pixels"]),
        },
    }
    groups = _settings(full)
    order = _round_robin(groups)
    points = []
    for renderer, setting in progress_bar(order, f"speed against error: {name}", progress):
        actor, volume = _actor(image, renderer, setting, tf)
        result = timer.run(actor)
        if volume is not None:
            volume.check()
        pixels = result.pop("pixels")
        points.append(
            {
                "renderer": renderer,
                **setting,
                **result,
                "psnr_db": psnr_drawn(pixels, reference["pixels"]),
                "ssim": ssim_drawn(pixels, reference["pixels"]),
            }
        )
    figures["points"] = points
    figures["goal"] = goal(points)
    return figures


def _round_robin(groups: dict) -> list:
    queues = [[(renderer, setting) for setting in settings] for renderer, settings in groups.items()]
    order = []
    for batch in itertools.zip_longest(*queues):
        order += [item for item in batch if item is not None]
    return order


def pareto_front(points: list[dict]) -> list[dict]:
    """The points no other point beats on both fps and PSNR, fastest first."""
    front, best = [], -np.inf
    for p in sorted(points, key=lambda p: (-p["fps"], -p["psnr_db"])):
        if p["psnr_db"] > best:
            front.append(p)
            best = p["psnr_db"]
    return front


def _is_spinevtk(point) -> bool:
    return point["renderer"].startswith("spinevtk")


def goal(points: list[dict]) -> list[dict]:
    """For every peer point: the fastest spinevtk setting at least as close to the reference."""
    ours = [p for p in points if _is_spinevtk(p)]
    rows = []
    for peer in (p for p in points if not _is_spinevtk(p)):
        matching = [p for p in ours if p["psnr_db"] >= peer["psnr_db"]]
        best = max(matching, key=lambda p: p["fps"]) if matching else None
        rows.append(
            {
                "peer": peer["renderer"],
                "peer_step": peer["step"],
                "peer_fps": peer["fps"],
                "peer_psnr_db": peer["psnr_db"],
                "spinevtk": None if best is None else _label(best),
                "spinevtk_fps": None if best is None else best["fps"],
                "spinevtk_psnr_db": None if best is None else best["psnr_db"],
                "ratio": None if best is None else best["fps"] / peer["fps"],
            }
        )
    return rows


def _label(p) -> str:
    if not _is_spinevtk(p):
        return f"{p['renderer']}, step {p['step']:g}"
    extras = [f"step {p['step']:g}", f"1/{p['image_sample_distance'] ** 2:g} rays"]
    if p["preintegrate"]:
        extras.append("pre-integrated")
    if p["skip"] == "off":
        extras.append("skip off")
    if "termination_opacity" in p:
        extras.append(f"rays stop at opacity {p['termination_opacity']:g}")
    return "spinevtk, " + ", ".join(extras)


def tables(figures: dict) -> str:
    """Markdown: the reference, every point (fronts marked), and the goal table."""
    ref = figures["reference"]
    lines = [
        f"Reference: {ref['renderer']} at step {ref['step_voxels']:g} voxel ({ref['frame_s']:.1f} s a frame); "
        f"the same mapper at twice that step is {ref['psnr_of_twice_the_step_db']:.1f} dB and SSIM "
        f"{ref['ssim_of_twice_the_step']:.4f} from it.",
        "",
        "| renderer and setting | fps | first frame s | PSNR dB | SSIM | on its front |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    points = figures["points"]
    fronts = {
        id(p)
        for renderer in {p["renderer"] for p in points}
        for p in pareto_front([q for q in points if q["renderer"] == renderer])
    }
    for p in sorted(points, key=lambda p: (p["renderer"], -p["fps"])):
        lines.append(
            f"| {_label(p)} | {p['fps']:.2f} | {p['first_frame_s']:.2f} | {p['psnr_db']:.1f} | "
            f"{p['ssim']:.4f} | {'yes' if id(p) in fronts else ''} |"
        )
    lines += [
        "",
        "| peer point | peer fps | peer PSNR dB | fastest spinevtk at least as close | its fps | "
        "its PSNR dB | fps ratio |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for g in figures["goal"]:
        if g["spinevtk"] is None:
            lines.append(
                f"| {g['peer']}, step {g['peer_step']:g} | {g['peer_fps']:.2f} | {g['peer_psnr_db']:.1f} | "
                "none reaches it | - | - | - |"
            )
        else:
            lines.append(
                f"| {g['peer']}, step {g['peer_step']:g} | {g['peer_fps']:.2f} | {g['peer_psnr_db']:.1f} | "
                f"{g['spinevtk'].removeprefix('spinevtk, ')} | {g['spinevtk_fps']:.2f} | "
                f"{g['spinevtk_psnr_db']:.1f} | {g['ratio']:.2f} |"
            )
    return "\n".join(lines)


def plot(figures: dict, path) -> None:
    """fps (log) against PSNR, every point, each renderer's front as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._files import atomic_path

    fig, ax = plt.subplots(figsize=(6, 4))
    groups = {}
    for p in figures["points"]:
        key = (
            p["renderer"]
            if not _is_spinevtk(p)
            else (p["renderer"] + (", pre-integrated" if p["preintegrate"] else ""))
        )
        groups.setdefault(key, []).append(p)
    for key, points in groups.items():
        finite = [p for p in points if np.isfinite(p["psnr_db"])]
        front = pareto_front(finite)
        (line,) = ax.plot([p["fps"] for p in front], [p["psnr_db"] for p in front], "-", alpha=0.7)
        ax.plot(
            [p["fps"] for p in finite],
            [p["psnr_db"] for p in finite],
            "o",
            color=line.get_color(),
            label=key,
            markersize=4,
        )
    ax.set_xscale("log")
    ax.set_xlabel("frames per second (log)")
    ax.set_ylabel(f"PSNR against the stock mapper at {REFERENCE_STEP:g} voxel (dB)")
    ax.set_title(f"{figures['data']}: speed against error (lines: Pareto fronts)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", choices=("phantom", "real", "head", "both"), default="both")
    parser.add_argument("--tf", default="ct-bone", help="presets of every renderer (comma-separated), or all")
    parser.add_argument("--window", type=int, default=512)
    parser.add_argument("--frames", type=int, default=3)
    parser.add_argument(
        "--full", action="store_true", help="a finer grid of spinevtk steps and ray densities"
    )
    parser.add_argument(
        "--grid", choices=("default", "full", "goal"), help="the settings (--full is --grid full)"
    )
    parser.add_argument("--json", help="also write the figures here")
    parser.add_argument("--plots", help="a folder for pareto_<scene>.png")
    args = parser.parse_args(argv)
    from .render import gl_renderer

    print(f"GL: {gl_renderer()}")
    import spinevtk as sv

    grid = {"full": True, "goal": "goal", "default": False}[args.grid] if args.grid else args.full
    presets = sv.transfer_presets() if args.tf == "all" else args.tf.split(",")
    results = {}
    for name in ("phantom", "real") if args.scene == "both" else (args.scene,):
        image, label = scene(name)
        if image is None:
            print(f"{label}: skipped")
            continue
        for tf in presets:
            figures = measure(image, label, args.window, args.frames, grid, progress=False, tf=tf)
            key = name if len(presets) == 1 and tf == "ct-bone" else f"{name}_{tf}"
            results[key] = figures
            print(
                f"\n{label}, preset {tf}, {args.window}x{args.window} window, "
                f"median of {args.frames} frames\n"
            )
            print(tables(figures))
            if args.plots:
                Path(args.plots).mkdir(parents=True, exist_ok=True)
                plot(figures, Path(args.plots) / f"pareto_{key}.png")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
