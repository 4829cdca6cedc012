"""``spinevtk bench``: every stage beside its peers, as one Markdown report, a JSON file and plots.

Stages: load (``read_dicom`` / SimpleITK / a plain pydicom loop), segmentation (each method and
the plain scikit-image/scipy pipeline, with Dice), the binary shell, resampling of tilted and
irregular series (error at the original sample positions), rendering (stock VTK GPU and
fixed-point mappers, every mode still and interactive, peak memory), speed against error on one
converged reference per scene (pareto.py) and cost as volumes grow (scaling.py).
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from .._files import atomic_path
from .._progress import progress_bar

__all__ = ["run", "PAPER_TABLE_I"]

PAPER_TABLE_I = {"load_s": 0.25, "segmentation_s": 0.97, "fps": 59.89, "memory_mb": 1001.22}


def run(
    path=None,
    size=(40, 512, 512),
    out="report",
    frames=5,
    window=512,
    quick=False,
    progress=None,
    scaling_slices=(40, 160),
    full_pareto=False,
) -> dict:
    """Run every benchmark and write ``out/report.md``, ``out/figures.json`` and ``out/*.png``.

    Parameters
    ----------
    path : str or None
        A DICOM folder; None uses the phantom at ``size`` (written as DICOM for the load stage).
    size : (int, int, int)
        Phantom shape (slices, rows, columns).
    out : str or os.PathLike
        Folder of the report (created).
    frames, window : int
        Frames per render median; window width and height in pixels.
    quick : bool
        Fewer runs and no step/sample-distance grid (for tests and a first look).
    progress : bool or None
        Progress bars; None shows them only on a terminal.
    scaling_slices : tuple of int
        Slice counts (of 512 x 512) for the cost-as-volumes-grow stage; empty skips it (as ``quick`` does).
    full_pareto : bool
        The speed-against-error stage also on the shared real CT (where ../shared has it), and
        with the finer grid of spinevtk settings; off, it runs the default grid on the data only.

    Returns
    -------
    dict
        Every figure (what ``figures.json`` holds).
    """
    import spinevtk as sv

    from . import load, pareto, render, scaling, segment, viewer

    warnings.simplefilter("ignore", sv.SpinevtkWarning)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = 3 if quick else 7
    figures: dict = {"machine": machine(), "paper_table_i": PAPER_TABLE_I}
    stages = ["load", "segmentation", "shell", "resampling", "render", "pareto", "scaling", "viewer"]
    bar = progress_bar(stages, "spinevtk bench", progress)
    truth = None
    for stage in bar:
        if stage == "load":
            if path is None:  # an adult's 384 mm field whatever the size: anatomy keeps its size in mm
                spacing = (384.0 / size[2], 384.0 / size[1], 3.0)
                image, truth = sv.data.spine_phantom(shape=tuple(size), seed=0, spacing=spacing)
                name = f"phantom {'x'.join(map(str, size))}"
                with tempfile.TemporaryDirectory(prefix="spinevtk-bench-") as folder:
                    sv.data.write_dicom_series(image, folder)
                    figures["load"] = load.measure(folder, runs)
            else:
                figures["load"] = load.measure(path, runs)
                image, name = sv.read_dicom(path, progress=False), Path(path).name
            figures["data"] = {
                "name": name,
                "dimensions": list(image.dimensions),
                "spacing_mm": list(image.spacing),
            }
        elif stage == "segmentation":
            rows = segment.measure("data", image, truth, runs, 1 if quick else 3)
            figures["segmentation"] = {"methods": _plain(rows)}
            if truth is not None:
                figures["segmentation"]["variants"] = [
                    {"variant": label, "median_s": t, "dice": d, "voxels": v}
                    for label, t, d, v in segment.tradeoffs(image, truth, runs)
                ]
            if not quick:
                figures["segmentation"]["real_ct"] = segment.real_ct(runs, 3)
        elif stage == "shell":
            figures["shell"] = shell_figures(sv.segment_spine(image).mask, runs)
        elif stage == "resampling":
            figures["resampling"] = resampling_figures()
        elif stage == "render":
            memory_args = _MemoryArgs(path, size, window)
            figures["render"] = render.measure(
                image, name, window, frames, quick, memory_args, progress=progress
            )
        elif stage == "pareto":  # one converged reference per scene; the real CT beside the data
            figures["pareto"] = {
                "data": pareto.measure(
                    image,
                    name,
                    window,
                    1 if quick else 3,
                    "quick" if quick else full_pareto,
                    progress=progress,
                )
            }
            real, label = pareto.scene("real") if full_pareto and not quick else (None, None)
            if real is not None:
                figures["pareto"]["real"] = pareto.measure(
                    real, label, window, 3, full_pareto, progress=progress
                )
        elif stage == "scaling":
            if scaling_slices and not quick:
                figures["scaling"] = scaling.measure(tuple(scaling_slices), window, 3, progress=progress)
        else:  # the fluid-interaction goal is set at 800 x 800; a fresh process, as a user has
            figures["viewer"] = viewer.measure_in_fresh_process(
                size, window if quick else 800, max(frames, 5), path
            )
    figures["table_i"] = table_i(figures)
    write(figures, out)
    return figures


class _MemoryArgs:
    def __init__(self, path, size, window):
        self.dicom, self.size, self.window = (str(path) if path else None), "x".join(map(str, size)), window


def machine() -> dict:
    from .render import gl_renderer

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import pydicom
    import pyvista
    import vtk

    return {
        "cpu": cpu,
        "cores": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
        "gl_renderer": gl_renderer(),
        "vtk": vtk.vtkVersion.GetVTKVersion(),
        "pyvista": pyvista.__version__,
        "pydicom": pydicom.__version__,
        "numpy": np.__version__,
    }


def _plain(rows):
    keep = ("method", "size", "time", "ref", "peer", "ratio", "same", "dice", "voxels")
    return [{k: (r[k] if k != "same" or r[k] is None else bool(r[k])) for k in keep} for r in rows]


def shell_figures(mask, runs) -> dict:
    import spinevtk as sv

    result = {}
    for kind in ("paper", "surface"):
        times = []
        for _ in range(runs):
            started = time.perf_counter()
            shell = sv.binary_shell(mask, kind=kind)
            times.append(time.perf_counter() - started)
        stats = shell.stats
        result[kind] = {
            "median_s": float(np.median(times)),
            "shell_voxels": int(stats.shell_voxels),
            "mask_voxels": int(stats.mask_voxels),
            "total_voxels": int(stats.total_voxels),
            "shell_fraction_of_all": stats.shell_voxels / stats.total_voxels,
        }
    return result


def resampling_figures(shape=(30, 192, 192), tilt_degrees=15.0) -> list[dict]:
    """Tilted and irregular phantom series: HU error at the original pixels' patient positions."""
    import pydicom
    import pyvista as pv
    from scipy import ndimage

    import spinevtk as sv

    image, _ = sv.data.spine_phantom(shape=shape, spacing=(2.0, 2.0, 3.0), seed=1)
    cases = {
        "tilt": dict(tilt_degrees=tilt_degrees),
        "irregular": dict(
            slice_positions_mm=np.cumsum([0] + [3.0 if k % 3 else 6.0 for k in range(shape[0] - 1)]) * 0.8
        ),
    }
    rows = []
    for case, variant in cases.items():
        with tempfile.TemporaryDirectory(prefix="spinevtk-resample-") as folder:
            files = sv.data.write_dicom_series(image, folder, **variant)
            samples = _original_samples(files, pydicom)
            readers = {"spinevtk resample": lambda: sv.read_dicom(folder, progress=False)}
            if case == "tilt":
                readers["spinevtk shear (raw grid)"] = lambda: sv.read_dicom(
                    folder, tilt="shear", progress=False
                )
                readers["orthogonal grid, tilt ignored"] = lambda: _ignore_tilt(
                    sv.read_dicom(folder, tilt="shear", progress=False), pv
                )
            else:
                readers["spinevtk resample to 2x spacing"] = lambda: sv.read_dicom(
                    folder, spacing=4.8, progress=False
                )
            for label, read in readers.items():
                started = time.perf_counter()
                volume = read()
                seconds = time.perf_counter() - started
                error = _error_at(volume, *samples, ndimage)
                rows.append({"case": case, "reader": label, "seconds": seconds, **error})
    return rows


def _original_samples(files, pydicom, every=3):
    points, values = [], []
    for path in files:
        ds = pydicom.dcmread(path)
        hu = ds.pixel_array.astype(np.float64) * float(ds.RescaleSlope) + float(ds.RescaleIntercept)
        row, column = (
            np.array(ds.ImageOrientationPatient[:3], float),
            np.array(ds.ImageOrientationPatient[3:], float),
        )
        dy, dx = (float(v) for v in ds.PixelSpacing)
        jj, ii = np.mgrid[0 : hu.shape[0] : every, 0 : hu.shape[1] : every]
        world = (
            np.asarray(ds.ImagePositionPatient, float)
            + ii[..., None] * dx * row
            + jj[..., None] * dy * column
        )
        points.append(world.reshape(-1, 3))
        values.append(hu[::every, ::every].reshape(-1))
    return np.concatenate(points), np.concatenate(values)


def _error_at(volume, points, values, ndimage) -> dict:
    matrix = np.asarray(volume.index_to_physical_matrix)
    index = (np.linalg.inv(matrix) @ np.column_stack([points, np.ones(len(points))]).T)[:3]
    nx, ny, nz = volume.dimensions
    data = np.asarray(volume.active_scalars, dtype=np.float64).reshape(nz, ny, nx)
    inside = np.all((index > -1e-6) & (index < np.array([[nx - 1], [ny - 1], [nz - 1]]) + 1e-6), axis=0)
    got = ndimage.map_coordinates(data, index[::-1][:, inside], order=1, mode="nearest")  # edges: float dust
    diff = got - values[inside]
    return {
        "rms_hu": float(np.sqrt(np.mean(diff**2))),
        "max_hu": float(np.abs(diff).max()),
        "covered": float(inside.mean()),
    }


def _ignore_tilt(sheared, pv):
    """What a reader that forces an orthogonal grid makes of a tilted stack (SimpleITK's default)."""
    direction = np.asarray(sheared.direction_matrix).copy()
    normal = np.cross(direction[:, 0], direction[:, 1])
    direction[:, 2] = normal / np.linalg.norm(normal)
    spacing = list(sheared.spacing)
    image = pv.ImageData(
        dimensions=sheared.dimensions, spacing=spacing, origin=sheared.origin, direction_matrix=direction
    )
    image.point_data["HU"] = np.asarray(sheared.active_scalars)
    return image


def table_i(figures) -> dict:
    """The paper's Table I beside ours (load, the paper's segmentation, Phong fps, peak memory)."""
    reader = figures["load"]["readers"]["spinevtk.read_dicom"]
    paper = next(r for r in figures["segmentation"]["methods"] if r["method"] == "paper")
    render = figures["render"]
    return {
        "load_s": reader["median_s"],
        "segmentation_s": paper["time"],
        "fps": render["peers"]["spinevtk phong, skip=auto"]["fps"],
        "memory_mb": render.get("memory", {}).get("peak_mb"),
    }


def write(figures: dict, out: Path) -> None:
    with atomic_path(out / "figures.json") as tmp:
        Path(tmp).write_text(json.dumps(figures, indent=2, default=float))
    plots = _plots(figures, out)
    with atomic_path(out / "report.md") as tmp:
        Path(tmp).write_text(markdown(figures, plots))


def markdown(figures: dict, plots=()) -> str:
    m, data = figures["machine"], figures["data"]
    lines = [
        "# spinevtk benchmark report",
        "",
        f"Data: {data['name']} {tuple(data['dimensions'])} (columns, rows, slices), spacing "
        f"{tuple(round(v, 3) for v in data['spacing_mm'])} mm. Machine: {m['cpu']}, {m['cores']} cores, "
        f"GL {m['gl_renderer']}; Python {m['python']}, VTK {m['vtk']}, PyVista {m['pyvista']}, pydicom {m['pydicom']}.",
        "Produced by `spinevtk bench`; every figure is also in figures.json.",
        "",
        "## The paper's Table I beside spinevtk",
        "",
        "| figure | paper (Intel Arc GPU) | spinevtk (this machine) |",
        "| --- | --- | --- |",
    ]
    ours, paper = figures["table_i"], figures["paper_table_i"]
    memory = "-" if ours["memory_mb"] is None else f"{ours['memory_mb']:.0f} MB"
    lines += [
        f"| volume loading | {paper['load_s']} s | {ours['load_s']:.3f} s |",
        f"| segmentation (the paper's method) | {paper['segmentation_s']} s | {ours['segmentation_s']:.3f} s |",
        f"| rendering, Phong | {paper['fps']} fps | {ours['fps']:.2f} fps |",
        f"| peak memory | {paper['memory_mb']} MB | {memory} |",
        "",
    ]
    load = figures["load"]
    lines += [
        f"## Load ({load['runs']} runs, medians; peak memory per reader in a fresh process)",
        "",
        f"| reader | median s | vs {load['reference']} | peak MB | rise / volume | max HU difference |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {k} | {v['median_s']:.3f} | {v['ratio_to_reference']:.2f} | {v['peak_mb']:.0f} | "
        f"{v['rise_per_volume']:.2f} | {'-' if v['max_hu_difference'] is None else v['max_hu_difference']} |"
        for k, v in load["readers"].items()
    ]
    if "floor" in load:  # not a reader: what reading the files' bytes alone costs, timed in the same rounds
        floor = load["floor"]
        lines += [
            f"| {floor['name']} (the floor) | {floor['median_s']:.3f} | {floor['ratio_to_reference']:.2f} | "
            f"{floor['peak_mb']:.0f} | {floor['rise_per_volume']:.2f} | - |"
        ]
    lines += [
        "",
        "## Segmentation (spinevtk beside the plain scikit-image/scipy pipeline)",
        "",
        "| method | median s | peer | peer s | ratio | identical | Dice | mask voxels |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in figures["segmentation"]["methods"]:
        dice = "-" if r["dice"] is None else f"{r['dice']:.4f}"
        same = "-" if r["same"] is None else "yes" if r["same"] else "no"
        lines.append(
            f"| {r['method']} | {r['time']:.3f} | {r.get('peer', 'plain pipeline')} | {r['ref']:.3f} | "
            f"{r['ratio']:.1f} | {same} | {dice} | {r['voxels']} |"
        )
    if "variants" in figures["segmentation"]:
        lines += ["", "| variant | median s | Dice | mask voxels |", "| --- | --- | --- | --- |"]
        lines += [
            f"| {v['variant']} | {v['median_s']:.3f} | {v['dice']:.4f} | {v['voxels']} |"
            for v in figures["segmentation"]["variants"]
        ]
    for case in figures["segmentation"].get("real_ct") or []:
        lines += [
            "",
            f"{case['data']} ({case['size']}), Dice against TotalSegmentator; the plain paper pipeline "
            f"takes {case['plain_paper_s']:.3f} s on it:",
            "",
            "| variant | median s | plain paper s / this | Dice | precision | recall |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        lines += [
            f"| {r['variant']} | {r['median_s']:.3f} | {case['plain_paper_s'] / r['median_s']:.2f} | "
            f"{r['dice']:.3f} | {r['precision']:.3f} | {r['recall']:.3f} |"
            for r in case["rows"]
        ]
    lines += [
        "",
        "## Binary shell of the spine segmentation (the default method)",
        "",
        "| kind | median s | shell voxels | mask voxels | shell / all voxels |",
        "| --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {k} | {v['median_s']:.4f} | {v['shell_voxels']} | {v['mask_voxels']} | {v['shell_fraction_of_all']:.5f} |"
        for k, v in figures["shell"].items()
    ]
    lines += [
        "",
        "## Resampling: HU error at the original pixels' patient positions",
        "",
        "| series | reader | seconds | RMS HU | max HU | pixels covered |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {r['case']} | {r['reader']} | {r['seconds']:.3f} | {r['rms_hu']:.1f} | {r['max_hu']:.0f} | "
        f"{r['covered']:.2f} |"
        for r in figures["resampling"]
    ]
    render = figures["render"]
    lines += [
        "",
        f"## Rendering ({render['window']}x{render['window']} window, step {render['step_mm']:.3g} mm, "
        f"median of {render['frames']} frames; first frame {render['first_frame_s']:.2f} s)",
        "",
        f"The four peers are timed in {render.get('peer_rounds', 1)} interleaved rounds (the median of "
        "the rounds), so that a slow spell of the machine falls on all of them.",
        "",
        "PSNR is taken over the pixels either picture draws, not over the empty background.",
        "",
        "| renderer | frame s | fps | vs stock GPU | vs fixed-point CPU | PSNR vs stock |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {k} | {v['frame_s']:.3f} | {v['fps']:.2f} | {v['speedup_vs_stock']:.2f} | "
        f"{v['speedup_vs_fixed_point']:.2f} | {v['psnr_vs_stock_db']:.1f} dB |"
        for k, v in render["peers"].items()
    ]
    moving = render["interactive_quality"]
    lines += [
        "",
        f"| mode (skip=auto) | still fps | vs phong frame time | interactive fps (step "
        f"{moving['step_size']:g}, 1/{moving['image_sample_distance'] ** 2:g} rays) |",
        "| --- | --- | --- | --- |",
    ]
    lines += [
        f"| {k} | {v['fps']:.2f} | {v['ratio_to_phong']:.2f} | {v['interactive_fps']:.2f} |"
        for k, v in render["modes"].items()
    ]
    if "viewer" in figures:
        v = figures["viewer"]
        lines += [
            "",
            f"Viewer driven from a script ({v['window']}x{v['window']}, phong): still frame "
            f"{v['still_fps']:.1f} fps, while the mouse moves {v['interactive_fps']:.1f} fps "
            f"(step {v['interactive_quality']['step_size']:g} voxels, image sample distance "
            f"{v['interactive_quality']['image_sample_distance']:g}); the interactive frame against the "
            f"still one: {v['psnr_interactive_vs_still_db']:.1f} dB.",
        ]
    if "memory" in render:
        m = render["memory"]
        lines += [
            "",
            f"Peak memory of load + segment + render one frame: {m['peak_mb']:.0f} MB through "
            f"`render_png` (a bare VTK window), {m['viewer_peak_mb']:.0f} MB in the viewer (a PyVista "
            f"plotter with its layers); the interpreter with spinevtk imported: {m['baseline_mb']:.0f} MB.",
        ]
    lines += _pareto_markdown(figures)
    lines += [""] + [f"![{name}]({name}.png)" for name in plots]
    return "\n".join(lines) + "\n"


def _pareto_markdown(figures) -> list[str]:
    from . import pareto, scaling

    lines = []
    for key, scene in figures.get("pareto", {}).items():
        lines += [
            "",
            f"## Speed against error: {scene['data']} ({scene['window']}x{scene['window']} window, "
            f"median of {scene['frames']} frames)",
            "",
            "Every renderer and setting against one converged reference: PSNR over the drawn pixels, "
            "SSIM over the box around them; Phong, ct-bone, one headlight.",
            "",
            pareto.tables(scene),
        ]
    if figures.get("scaling"):
        lines += [
            "",
            "## Cost as volumes grow (512 x 512 slices of 0.75 mm, 1 mm apart; phong, step 0.5 voxel; "
            "each row a fresh process)",
            "",
            scaling.tables(figures["scaling"]),
        ]
    return lines


def _plots(figures, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    from . import pareto, scaling

    for key, scene in figures.get("pareto", {}).items():
        pareto.plot(scene, out / f"pareto_{key}.png")
        made.append(f"pareto_{key}")
    if figures.get("scaling"):
        scaling.plot(figures["scaling"], out / "scaling.png")
        made.append("scaling")
    variants = figures["segmentation"].get("variants")
    if variants:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        for v in variants:
            ax.plot(v["median_s"], v["dice"], "o")
            ax.annotate(v["variant"], (v["median_s"], v["dice"]), fontsize=6)
        ax.set_xlabel("seconds")
        ax.set_ylabel("Dice against the vertebra truth")
        ax.set_title("segmentation: time against Dice")
        made.append(_save(fig, out, "segmentation", plt))
    rows = figures["resampling"]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    labels = [f"{r['case']}: {r['reader']}" for r in rows]
    ax.barh(labels, [r["rms_hu"] for r in rows])
    ax.set_xlabel("RMS HU error at the original sample positions")
    ax.tick_params(axis="y", labelsize=6)
    fig.tight_layout()
    made.append(_save(fig, out, "resampling", plt))
    return made


def _save(fig, out: Path, name: str, plt) -> str:
    fig.tight_layout()
    with atomic_path(out / f"{name}.png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return name
