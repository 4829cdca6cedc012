"""The ``spinevtk`` command: a thin layer over the public API."""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from .errors import DicomError, ParameterError, SpinevtkError

__all__ = ["main"]


def main(argv=None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 0
    _quiet_vtk(args.debug)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            status = args.run(args)
        for w in caught:
            print(f"warning: {w.message}", file=sys.stderr)
        return status
    except SpinevtkError as exc:
        if args.debug:
            raise
        print(f"spinevtk: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("spinevtk: interrupted", file=sys.stderr)
        return 130


def _quiet_vtk(debug: bool) -> None:
    """VTK's messages to logging (shown with --debug) and, without a display, EGL straight away."""
    from .render.vtk_output import choose_offscreen_window, route_vtk_messages

    choose_offscreen_window()
    route_vtk_messages(debug)


SERIES_HELP = (
    "which volume: its # in `spinevtk info`, or its SeriesInstanceUID (default: the largest axial CT)"
)
MODE_HELP = "rendering mode (default phong; an unknown name lists the registered ones)"
LOOK_HELP = "; spine_color with --levels"
SOURCE_HELP = (
    "a DICOM folder or files, a .nii/.nii.gz/.nrrd/.nhdr/.mha/.mhd image, or a DICOMweb URL (with --study "
    "where it holds several studies); default: the built-in phantom"
)
PRESET_HELP = "transfer-function preset (default ct-bone: the bones through transparent soft tissue)"


def _series_argument(text: str):
    """An index from the series table, or a SeriesInstanceUID."""
    return int(text) if text.isdigit() else text


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spinevtk", description="Volume rendering of spine CT.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks and VTK's own messages")
    commands = parser.add_subparsers(title="commands")

    info = commands.add_parser("info", help="list the DICOM series under PATH")
    info.add_argument("path", nargs="+", help="a folder, DICOM files, or one multi-frame file")
    info.add_argument(
        "--read", action="store_true", help="also read the chosen volume and print its geometry"
    )
    info.add_argument("--series", type=_series_argument, help=SERIES_HELP)
    info.add_argument("--study", help="StudyInstanceUID: only this study (a DICOMweb URL: list its series)")
    _connection_arguments(info)
    info.set_defaults(run=_info)

    render = commands.add_parser("render", help="render PATH (default: the phantom) off-screen to a PNG")
    render.add_argument("path", nargs="*", help=SOURCE_HELP)
    render.add_argument("-o", "--output", required=True, help="the PNG to write")
    render.add_argument("--series", type=_series_argument, help=SERIES_HELP)
    render.add_argument("--study", help="StudyInstanceUID (a DICOMweb URL or a folder with several studies)")
    _connection_arguments(render)
    render.add_argument("--mode", help=MODE_HELP + LOOK_HELP)
    render.add_argument("--preset", help=PRESET_HELP)
    render.add_argument(
        "--view", default="anterior", help="anterior, posterior, left, right, superior or inferior"
    )
    render.add_argument("--size", help="width x height in pixels (default: the session's, else 800x800)")
    render.add_argument(
        "--state", help="a saved viewer session (JSON): camera, transfer function, mode, parameters"
    )
    render.add_argument("--save-state", help="also write the session of this picture here")
    render.add_argument(
        "--levels",
        action="store_true",
        help="label the vertebrae (spinevtk.label_vertebrae): spine_color colours each level, "
        "and every mode gets the names written beside the levels",
    )
    render.set_defaults(run=_render)

    viewer = commands.add_parser("view", help="open the interactive viewer on PATH (default: the phantom)")
    _viewer_arguments(viewer, "key c and V; ")
    viewer.set_defaults(run=_view)

    serve = commands.add_parser(
        "serve", help="serve the viewer as a web page (rendered here, streamed to the browser)"
    )
    _viewer_arguments(serve, "")
    serve.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; 0 takes a free one)")
    serve.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to listen on (default 127.0.0.1, this machine only); any other makes the page "
        "ask for a random token, which the printed URL carries (?token=...)",
    )
    serve.add_argument(
        "--token-file",
        help="the page's token: the first line of this file, instead of a random one (also on 127.0.0.1)",
    )
    serve.set_defaults(run=_serve)

    segment = commands.add_parser(
        "segment", help="segment the spine of PATH; write the mask (and its surface)"
    )
    segment.add_argument("path", help="a DICOM folder or file, or a .nii/.nii.gz/.nrrd/.nhdr/.mha/.mhd image")
    segment.add_argument(
        "-o",
        "--output",
        required=True,
        help="the mask: .nii.gz, .nii, .nrrd, .nhdr, .mha, .mhd, or .dcm (a DICOM SEG; DICOM input only)",
    )
    segment.add_argument("--method", default="spine", help="spine (default), bone or paper")
    segment.add_argument("--series", type=_series_argument, help=SERIES_HELP)
    segment.add_argument(
        "--mesh", help="also write the mask's surface in patient mm: .stl, .ply, .obj or .vtp"
    )
    segment.add_argument(
        "--levels",
        action="store_true",
        help="write the vertebra levels (one label per vertebra, named; a .ctbl colour table "
        "beside a NIfTI/NRRD/MetaImage file) instead of the 0/1 mask",
    )
    segment.set_defaults(run=_segment)

    bench = commands.add_parser("bench", help="benchmark every stage beside its peers; write a report")
    bench.add_argument("path", nargs="?", help="a DICOM folder (default: the phantom at --size)")
    bench.add_argument(
        "--size", default="40x512x512", help="phantom slices x rows x columns (default 40x512x512)"
    )
    bench.add_argument(
        "--out", default="report", help="folder of report.md, figures.json and plots (default report/)"
    )
    bench.add_argument("--frames", type=int, default=5, help="frames per render median (default 5)")
    bench.add_argument("--window", type=int, default=512, help="render window in pixels (default 512)")
    bench.add_argument("--quick", action="store_true", help="fewer runs, no step/sample-distance grid")
    bench.add_argument("--quiet", action="store_true", help="no progress bars")
    bench.add_argument(
        "--readme", help="also put the report into this README between <!-- bench:start/end -->"
    )
    bench.add_argument(
        "--scaling",
        default="40,160",
        help="slice counts (of 512x512) for the cost-as-volumes-grow "
        "stage, e.g. 40,160,640,1500; 'none' skips it (default 40,160)",
    )
    bench.add_argument(
        "--full-pareto",
        action="store_true",
        help="the speed-against-error stage also on the "
        "shared real CT, with a finer grid of spinevtk settings",
    )
    bench.set_defaults(run=_bench)

    batch = commands.add_parser(
        "batch",
        help="read, segment and render every study of SOURCE on a Dask cluster",
        description="Read, segment and render every study of each SOURCE on a Dask cluster. Exit status: 0 "
        "when every source gave studies and each was done (or skipped: done before), 1 when any source or "
        "study failed (the summary and OUT/manifest.jsonl say why; a rerun retries them), 2 on bad input.",
    )
    batch.add_argument(
        "source", nargs="+", help="DICOM folders (every study in them) or DICOMweb roots (every study)"
    )
    batch.add_argument(
        "--out", required=True, help="output folder: <study>/ views, mask.mha, metrics.json; manifest.jsonl"
    )
    batch.add_argument(
        "--views", default="anterior,left", help="comma-separated views (default anterior,left)"
    )
    batch.add_argument("--scheduler", help="address of a running Dask scheduler (default: a LocalCluster)")
    batch.add_argument("--workers", type=int, help="LocalCluster worker processes (default: every core)")
    batch.add_argument(
        "--store", help="DICOMweb root: store the views as Secondary Capture into each study (STOW-RS)"
    )
    batch.add_argument("--size", default="256x256", help="width x height of the views (default 256x256)")
    batch.add_argument("--mode", default="phong", help=MODE_HELP)
    batch.add_argument(
        "--method", default="spine", help="segmentation method: spine (default), bone or paper"
    )
    batch.add_argument(
        "--report", action="store_true", help="also write each study's spine report (<study>/report.html)"
    )
    _connection_arguments(batch)
    batch.set_defaults(run=_batch)

    report = commands.add_parser(
        "report", help="segment, label and measure the spine of PATH; write a self-contained HTML report"
    )
    report.add_argument("path", help="a DICOM folder or file, or a .nii/.nii.gz/.nrrd/.nhdr/.mha/.mhd image")
    report.add_argument("-o", "--output", required=True, help="the HTML page to write")
    report.add_argument("--series", type=_series_argument, help=SERIES_HELP)
    report.add_argument("--no-3d", action="store_true", help="leave out the 3-D view (no volume rendering)")
    report.set_defaults(run=_report)

    demo = commands.add_parser(
        "demo",
        help="the whole pipeline on the built-in phantom: DICOM out and back in, segment, render a PNG",
    )
    demo.add_argument("--size", default="40x512x512", help="slices x rows x columns (default 40x512x512)")
    demo.add_argument("--out", help="folder for the DICOM files (default: a temporary folder, removed)")
    demo.add_argument(
        "--png", default="spinevtk-demo.png", help="picture to write (default spinevtk-demo.png)"
    )
    demo.add_argument("--mode", default="spine_color", help="rendering mode (default spine_color)")
    demo.set_defaults(run=_demo)
    return parser


def _viewer_arguments(parser, keys: str) -> None:
    """The arguments ``view`` and ``serve`` share: what to show and how it starts."""
    parser.add_argument("path", nargs="*", help=SOURCE_HELP)
    parser.add_argument("--series", type=_series_argument, help=SERIES_HELP)
    parser.add_argument("--study", help="StudyInstanceUID (a DICOMweb URL or a folder with several studies)")
    _connection_arguments(parser)
    parser.add_argument("--mode", help=MODE_HELP)
    parser.add_argument("--preset", help=PRESET_HELP)
    parser.add_argument("--state", help="a saved viewer session (JSON) to start from")
    parser.add_argument(
        "--levels",
        action="store_true",
        help="name the vertebrae and show the straightened spine beside the view "
        f"({keys}a click on a level centres on it)",
    )


def _connection_arguments(command) -> None:
    """--auth-file, --ca-bundle, --insecure: how to log in to a DICOMweb server (never a password here)."""
    command.add_argument(
        "--auth-file",
        help="DICOMweb credentials: a file whose first line is user:password (HTTP basic) or 'Bearer "
        "TOKEN' (default: $SPINEVTK_DICOMWEB_TOKEN, if set); passwords are never taken on the command line",
    )
    command.add_argument("--ca-bundle", help="PEM file of the authorities that sign the server's certificate")
    command.add_argument(
        "--insecure", action="store_true", help="do not check the server's HTTPS certificate (warns)"
    )


def _connection(args) -> dict:
    """The DICOMweb keywords of --auth-file, --ca-bundle and --insecure."""
    from .io.credentials import read_auth_file

    connection = read_auth_file(args.auth_file) if args.auth_file else {}
    if args.ca_bundle and args.insecure:
        raise ParameterError("--ca-bundle and --insecure: pass one")
    if args.ca_bundle:
        connection["verify"] = args.ca_bundle
    elif args.insecure:
        connection["verify"] = False
    return connection


def _info(args) -> int:
    from .io import list_series, read_dicom
    from .io.dicomweb import DicomwebServer, is_dicomweb_url

    paths = args.path[0] if len(args.path) == 1 else args.path
    connection = _connection(args)
    if is_dicomweb_url(paths) and args.study is None:
        from .io.dicomweb_tables import studies_table

        print(studies_table(DicomwebServer(paths, **connection)))
        return 0
    if connection and not is_dicomweb_url(paths):
        raise ParameterError("--auth-file, --ca-bundle and --insecure are for a DICOMweb URL")
    if is_dicomweb_url(paths):
        paths = DicomwebServer(paths, **connection)
    series = list_series(paths, study=args.study)
    if not series:
        reasons = "; ".join(sorted({f.reason for f in series.skipped}))
        raise DicomError(f"no DICOM image series found ({reasons})", paths)
    print(series.table())
    if args.read:
        print()
        print(describe_image(read_dicom(paths, series=args.series, study=args.study)))
    return 0


def _batch(args) -> int:
    import logging

    from .batch import run_batch

    logging.getLogger("distributed").setLevel(logging.WARNING)  # not a line per worker started and stopped
    result = run_batch(
        args.source,
        args.out,
        views=[v.strip() for v in args.views.split(",") if v.strip()],
        scheduler=args.scheduler,
        workers=args.workers,
        store=args.store,
        size=_batch_size(args.size),
        mode=args.mode,
        method=args.method,
        report=args.report,
        **_connection(args),
    )
    print(result.table())
    return 1 if result.errors else 0


def _batch_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ParameterError(f"--size must be WIDTHxHEIGHT in pixels, got {text!r}") from None
    return width, height


def _report(args) -> int:
    from .io import read_image
    from .render.spine_report import spine_report

    started = time.perf_counter()
    options = {"series": args.series} if args.series is not None else {}
    image = read_image(Path(args.path), **options)
    measured = spine_report(image, args.output, source=str(args.path), view_3d=not args.no_3d)
    levels = ", ".join(row["level"] for row in measured.table) or "no levels"
    print(f"wrote {args.output}: {levels} ({time.perf_counter() - started:.2f} s)")
    return 0


def _segment(args) -> int:
    from .io import read_image, write_mesh
    from .io.formats import image_format
    from .io.mesh import check_mesh_path
    from .segment import mask_to_surface, segment_spine

    image_format(args.output)  # a bad extension fails before the work, not after
    if args.mesh:
        check_mesh_path(args.mesh)
    source = Path(args.path)
    from_dicom = source.is_dir() or (source.exists() and image_format(source) == "dicom")
    if image_format(args.output) == "dicom" and not from_dicom:
        raise SpinevtkError(
            f"{args.output}: a DICOM SEG needs DICOM input (it references the source slices); "
            "write .nii.gz, .nrrd or .mha instead"
        )
    options = {"series": args.series} if args.series is not None else {}
    started = time.perf_counter()
    image = read_image(source, **options)
    segmentation = segment_spine(image, method=args.method)
    if args.levels:
        from .segment import label_vertebrae

        levels = label_vertebrae(image, segmentation)
        levels.save(args.output, source=source if from_dicom else None)
        print(
            f"wrote {args.output}: {', '.join(levels.label_names()) or 'no levels'} "
            f"({time.perf_counter() - started:.2f} s)"
        )
    else:
        segmentation.save(args.output, source=source if from_dicom else None)
        print(
            f"wrote {args.output}: {segmentation.voxels} voxels ({segmentation.method} method, "
            f"{time.perf_counter() - started:.2f} s)"
        )
    if args.mesh:
        surface = mask_to_surface(segmentation)
        write_mesh(surface, args.mesh)
        print(f"wrote {args.mesh}: {surface.n_cells} triangles, patient mm (LPS)")
    return 0


def _demo(args) -> int:
    from .data import spine_phantom, write_dicom_series
    from .io import list_series, read_dicom
    from .render import render_png
    from .segment import dice, segment_spine

    shape = _parse_size(args.size)
    started = time.perf_counter()
    # an adult's 384 mm field whatever the size, so that the anatomy keeps its size in mm
    image, truth = spine_phantom(shape=shape, seed=0, spacing=(384.0 / shape[2], 384.0 / shape[1], 3.0))
    print(f"phantom {shape[0]}x{shape[1]}x{shape[2]} built in {time.perf_counter() - started:.2f} s")
    with tempfile.TemporaryDirectory(prefix="spinevtk-demo-") as scratch:
        folder = args.out or scratch
        write_dicom_series(image, folder, localizer=True, secondary_capture=True, shuffle_names=True)
        print(f"wrote a CT series, a localizer and a secondary capture to {folder}\n")
        print(list_series(folder).table())
        started = time.perf_counter()
        loaded = read_dicom(folder)
        seconds = time.perf_counter() - started
        print(f"\nread back in {seconds:.3f} s:")
        print(describe_image(loaded))
        original = np.clip(np.asarray(image.active_scalars, dtype=np.int32), -1024, 3071)
        error = np.abs(np.asarray(loaded.active_scalars, dtype=np.int32) - original).max()
        offset = np.abs(np.subtract(loaded.origin, image.origin)).max()
        print(f"largest HU difference to the phantom: {error}; origin offset: {offset:.3g} mm")
    started = time.perf_counter()
    segmentation = segment_spine(loaded)
    print(
        f"\nspine segmented in {time.perf_counter() - started:.3f} s: {segmentation.voxels} voxels, "
        f"Dice {dice(segmentation.mask, truth):.3f} against the phantom's truth"
    )
    started = time.perf_counter()
    render_png(
        loaded,
        args.png,
        mode=args.mode,
        tf="ct-bone",
        mask=segmentation.mask,
        view="anterior",
        size=(800, 800),
        zoom=1.6,
    )
    print(f"rendered {args.png} ({args.mode}, anterior view) in {time.perf_counter() - started:.2f} s")
    return 0


def _path_argument(paths):
    """None (the phantom), one path, or a list of files, from the command line's PATH arguments."""
    if not paths:
        return None
    return paths[0] if len(paths) == 1 else paths


def _render(args) -> int:
    from .render.look import default_look
    from .segment import segment_spine
    from .viewer import Viewer, load_image, load_session

    state = load_session(args.state) if args.state else None
    size = args.size or (
        "x".join(str(int(v)) for v in state["window_size"])
        if state and isinstance(state.get("window_size"), list)
        else "800x800"
    )
    width, height = _parse_pixels(size)
    if Path(args.output).is_dir():
        raise SpinevtkError(f"{args.output}: is a folder; -o takes the PNG file to write")
    image = load_image(
        _path_argument(args.path), series=args.series, study=args.study, connection=_connection(args)
    )
    segmentation = segment_spine(image)
    mask = segmentation.mask
    if args.levels:
        from .segment import label_vertebrae

        mask = label_vertebrae(image, segmentation)
    viewer = Viewer(
        image,
        mask=mask,
        tf=args.preset,
        mode=args.mode or default_look(None, mask if args.levels else None).mode,
        view=args.view,
        window_size=(width, height),
        off_screen=True,
    )
    try:
        if state is not None:
            viewer.apply_state(state)
        if args.levels:
            viewer.show_level_names()
        viewer.screenshot(args.output)
        if args.save_state:
            viewer.save_state(args.save_state)
    finally:
        viewer.plotter.close()
    print(f"wrote {args.output} ({viewer.volume.mode.name}, {width}x{height})")
    return 0


def _view(args) -> int:
    import os

    from .viewer import view

    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise SpinevtkError(
            "spinevtk view needs a display (DISPLAY is not set); "
            "spinevtk render -o out.png draws the same scene off-screen"
        )
    view(
        _path_argument(args.path),
        state=args.state,
        series=args.series,
        study=args.study,
        connection=_connection(args),
        tf=args.preset,
        mode=args.mode,
        levels=args.levels,
    )
    return 0


def _serve(args) -> int:
    from .viewer.access import read_token_file
    from .viewer.web import serve

    serve(
        _path_argument(args.path),
        port=args.port,
        host=args.host,
        token=read_token_file(args.token_file) if args.token_file else None,
        series=args.series,
        study=args.study,
        connection=_connection(args),
        state=args.state,
        tf=args.preset,
        mode=args.mode,
        levels=args.levels,
    )
    return 0


MAX_PIXELS = 8192  # a side; larger off-screen windows exhaust memory in the GL stack


def _parse_pixels(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        width = height = 0
    if not (16 <= width <= MAX_PIXELS and 16 <= height <= MAX_PIXELS):
        raise SpinevtkError(f"--size must look like 800x800, each side 16..{MAX_PIXELS} pixels, got {text!r}")
    return width, height


def _bench(args) -> int:
    from .bench.report import run

    if args.frames < 1:
        raise SpinevtkError(f"--frames must be at least 1, got {args.frames}")
    if not 16 <= args.window <= MAX_PIXELS:
        raise SpinevtkError(f"--window must be 16..{MAX_PIXELS} pixels, got {args.window}")

    try:
        scaling = () if args.scaling == "none" else tuple(int(v) for v in args.scaling.split(","))
    except ValueError:
        raise SpinevtkError(
            f"--scaling must be slice counts like 40,160,640 or 'none', got {args.scaling!r}"
        ) from None
    if any(n < 1 for n in scaling):
        raise SpinevtkError(f"--scaling: slice counts must be at least 1, got {args.scaling!r}")
    started = time.perf_counter()
    figures = run(
        args.path,
        _parse_size(args.size),
        args.out,
        args.frames,
        args.window,
        args.quick,
        progress=False if args.quiet else None,
        scaling_slices=scaling,
        full_pareto=args.full_pareto,
    )
    table = figures["table_i"]
    print(
        f"wrote {Path(args.out) / 'report.md'} in {time.perf_counter() - started:.0f} s: load {table['load_s']:.3f} s, "
        f"paper segmentation {table['segmentation_s']:.3f} s, Phong {table['fps']:.2f} fps"
    )
    if args.readme:
        _update_readme(Path(args.readme), Path(args.out))
        print(f"updated {args.readme}")
    return 0


def _update_readme(readme, out) -> None:
    from ._files import atomic_path

    start, end = "<!-- bench:start -->", "<!-- bench:end -->"
    text = readme.read_text()
    if start not in text or end not in text:
        raise SpinevtkError(f"{readme}: no {start} ... {end} section to replace")
    body = (out / "report.md").read_text().split("\n", 1)[1]  # without its title
    body = body.replace("](", f"]({out.as_posix()}/").replace("## ", "### ")
    before, rest = text.split(start, 1)
    after = rest.split(end, 1)[1]
    with atomic_path(readme) as tmp:
        Path(tmp).write_text(f"{before}{start}\n{body.strip()}\n{end}{after}")


def describe_image(image) -> str:
    """A few lines on an image's geometry and values, for the terminal."""
    from .io import get_metadata

    meta = get_metadata(image)
    values = np.asarray(image.active_scalars)
    lines = [
        f"  series     {meta.get('series', '?')} ({meta.get('series_choice', '')})",
        f"  dimensions {image.dimensions} (columns, rows, slices)",
        f"  spacing    {tuple(round(v, 4) for v in image.spacing)} mm",
        f"  origin     {tuple(round(v, 3) for v in image.origin)} mm (LPS)",
        f"  direction  {np.round(image.direction_matrix, 4).tolist()}",
        f"  values     {image.active_scalars_name} {values.dtype}, {values.min()} .. {values.max()}",
    ]
    lines += [f"  note       {w}" for w in meta.get("warnings", [])]
    return "\n".join(lines)


def _parse_size(text: str) -> tuple[int, int, int]:
    try:
        shape = tuple(int(v) for v in text.lower().split("x"))
    except ValueError:
        shape = ()
    if len(shape) != 3 or min(shape) < 1:
        raise SpinevtkError(f"--size must look like 40x512x512, got {text!r}")
    return shape


if __name__ == "__main__":
    sys.exit(main())
