"""Where a spinevtk frame's time goes, beside VTK's fixed-point CPU mapper, in one run.

    python benchmarks/bench_render_costs.py [--dicom FOLDER] [--size 40x512x512] [--window 512] [--rounds 3]

Each row is one renderer on a bare off-screen VTK window (ct-bone, anterior view, step 0.5 voxel,
the camera turning 2 degrees between frames); rows are interleaved over ``--rounds`` rounds and
the median frame is printed. The rows marked "(probe)" change the shader to measure a cost and
draw a wrong picture on purpose; their PSNR against spinevtk phong says how wrong. "1 gradient
fetch" bounds what any precomputed gradient texture could gain: it keeps one fetch per shaded
sample and drops the other five. The sample
counts come from a probe that writes per-ray counters into the picture.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings

import vtk
from vtkmodules.util.numpy_support import vtk_to_numpy

import spinevtk as sv
from spinevtk.bench.render import peer_actor, psnr
from spinevtk.render import set_view

SIX_GRADIENT_FETCHES = "".join(
    f"  g{k}.{axis} = texture3D(volume, vec3(texPos{side}vec[{i}]))[c];\n"
    for k, side in ((1, "P"), (2, "N"))
    for i, axis in enumerate("xyz")
).rstrip("\n")


def _window(actor, size):
    renderer, window = vtk.vtkRenderer(), vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(size, size)
    window.AddRenderer(renderer)
    renderer.AddVolume(actor)
    set_view(renderer, actor.GetBounds(), "anterior")
    window.Render()
    return renderer, window


def _pixels(window):
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(window)
    grab.ReadFrontBufferOff()
    grab.Update()
    return vtk_to_numpy(grab.GetOutput().GetPointData().GetScalars()).astype(float)


def _frames(actor, size, frames=5):
    renderer, window = _window(actor, size)
    camera = renderer.GetActiveCamera()
    times = []
    for _ in range(frames):
        camera.Azimuth(2.0)
        started = time.perf_counter()
        window.Render()
        window.WaitForCompletion()  # llvmpipe may still be drawing when Render() returns
        times.append(time.perf_counter() - started)
    pixels = _pixels(window)
    window.Finalize()
    return statistics.median(times), pixels


def _spinevtk(image, mode="phong", tf="ct-bone", probe=None):
    volume = sv.SpineVolume(image, tf=tf, mode=mode, skip="auto")
    if probe is not None:
        volume.actor.GetShaderProperty().AddFragmentShaderReplacement(
            SIX_GRADIENT_FETCHES, False, probe, False
        )
    return volume.actor


def sample_counts(image, size) -> dict:
    """Loop iterations, volume fetches and shaded samples per frame, from per-ray counters."""
    volume = sv.SpineVolume(image, tf="ct-bone", mode="phong", skip="auto")
    shader = volume.actor.GetShaderProperty()
    for original, replacement in (
        (
            "//VTK::ComputeDensityGradient::Dec",
            "//VTK::ComputeDensityGradient::Dec\nfloat c_iterations = 0.0, c_fetches = 0.0, c_shaded = 0.0;\n",
        ),
        ("    g_skip = false;\n", "    g_skip = false; c_iterations += 1.0;\n"),
        (
            "g_srcColor.a = computeOpacity(scalar);",
            "g_srcColor.a = computeOpacity(scalar); c_fetches += 1.0;",
        ),
        (
            "g_srcColor = computeColor(scalar, g_srcColor.a);",
            "g_srcColor = computeColor(scalar, g_srcColor.a); c_shaded += 1.0;",
        ),
        (
            "//VTK::RenderToImage::Exit",
            "fragOutput0 = vec4(c_iterations, c_fetches, c_shaded, 1020.0) / 1020.0;",
        ),
    ):
        shader.AddFragmentShaderReplacement(original, False, replacement, False)
    _, window = _window(volume.actor, size)
    counts = _pixels(window).reshape(size * size, -1)[:, :3] * 4  # 1/1020 per count, 8-bit channels
    window.Finalize()
    return {
        "loop iterations": counts[:, 0].sum(),
        "volume fetches": counts[:, 1].sum(),
        "shaded samples": counts[:, 2].sum(),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dicom")
    parser.add_argument("--size", default="40x512x512")
    parser.add_argument("--window", type=int, default=512)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", sv.SpinevtkWarning)
    if args.dicom:
        image, name = sv.read_dicom(args.dicom, progress=False), args.dicom
    else:
        image, name = (
            sv.data.spine_phantom(shape=tuple(int(v) for v in args.size.split("x")), seed=0)[0],
            f"phantom {args.size}",
        )
    step_mm = 0.5 * min(image.spacing)
    nothing = sv.TransferFunction.preset("ct-bone").with_opacity_below(1e9)
    rows = {
        "VTK fixed-point CPU mapper": lambda: peer_actor(image, "cpu", step_mm),
        "spinevtk phong": lambda: _spinevtk(image),
        "spinevtk unshaded (no gradient, no light)": lambda: _spinevtk(image, mode="unshaded"),
        "spinevtk phong, gradient unfetched (probe)": lambda: _spinevtk(
            image, probe="  g1 = vec3(0.3, 0.5, 0.7); g2 = vec3(0.0);"
        ),
        "spinevtk phong, 1 gradient fetch (probe)": lambda: _spinevtk(
            image, probe="  g1 = texture3D(volume, texPos).xxx; g2 = vec3(0.5);"
        ),
        "spinevtk, nothing visible": lambda: _spinevtk(image, tf=nothing),
    }
    times: dict = {label: [] for label in rows}
    pictures = {}
    for _ in range(args.rounds):
        for label, make in rows.items():
            seconds, pixels = _frames(make(), args.window)
            times[label].append(seconds)
            pictures[label] = pixels
    reference = pictures["spinevtk phong"]
    phong_s = statistics.median(times["spinevtk phong"])
    print(
        f"render costs: {name} {image.dimensions}, {args.window}x{args.window} window, step {step_mm:.3g} mm, "
        f"median over {args.rounds} rounds of 5 frames"
    )
    print(f"{'renderer':44s} {'frame s':>8s} {'vs phong':>9s} {'PSNR vs phong':>14s}")
    for label in rows:
        seconds = statistics.median(times[label])
        print(f"{label:44s} {seconds:8.3f} {seconds / phong_s:9.2f} {psnr(pictures[label], reference):14.1f}")
    print(
        "per frame, spinevtk phong: "
        + ", ".join(f"{value / 1e6:.2f} M {key}" for key, value in sample_counts(image, args.window).items())
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
