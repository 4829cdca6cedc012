"""``spine_report``: segment, label, straighten and measure a CT, and write the HTML report with its
pictures (the straightened spine with the names, a 3-D view of the levels)."""

from __future__ import annotations

import time
from pathlib import Path

__all__ = ["spine_report"]


def _png_bytes(pixels):
    import tempfile

    from .offscreen import _write_png

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "picture.png"
        _write_png(path, pixels)
        return path.read_bytes()


def spine_report(img, path, *, levels=None, title=None, source=None, view_3d=True):
    """Write the spine report of a CT (see :mod:`spinevtk.measure.report`).

    Parameters
    ----------
    img : pyvista.ImageData
        The CT in HU.
    path : str or os.PathLike
        The HTML file to write.
    levels : VertebraLevels, optional
        By default ``label_vertebrae(img)``.
    title : str, optional
    source : str, optional
        Where the CT came from, shown under the title.
    view_3d : bool
        Whether to render the 3-D view of the levels (off-screen volume rendering).

    Returns
    -------
    SpineMeasurements
        What the report shows (``timings["report"]``: seconds for the whole report).
    """
    from ..measure import measure_spine, straighten
    from ..measure.report import METHODS, write_report
    from ..segment import label_vertebrae
    from .cpr import cpr_png

    start = time.perf_counter()
    if levels is None:
        levels = label_vertebrae(img)
    cpr = straighten(img, levels, width_mm=120.0)
    measured = measure_spine(img, levels, straightened=cpr)
    pictures = [("Straightened spine", _png_bytes(cpr_png(cpr, None, levels, height_px=700)), METHODS["cpr"])]
    if view_3d:
        from .offscreen import render_png

        pixels = render_png(
            img, None, mode="spine_color", mask=levels, levels=1, labels=levels, size=(420, 560)
        )
        pictures.append(("The levels in 3-D (anterior)", _png_bytes(pixels), METHODS["3d"]))
    notes = [f"Source: {source}"] if source else []
    notes.append("Levels: " + (", ".join(levels.label_names()) or "none found"))
    notes += [f"Levels warning: {w}" for w in levels.warnings]
    measured.timings["report"] = time.perf_counter() - start
    notes.append(f"Made by spinevtk in {measured.timings['report']:.1f} s.")
    write_report(path, measured, pictures, title=title or "Spine report", notes=notes)
    return measured
