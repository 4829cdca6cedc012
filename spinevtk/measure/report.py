"""The spine report: one self-contained HTML page (pictures embedded as base64 PNG) with the
straightened spine, a 3-D view of the levels, the per-level table and the column's angles, and a
sentence on how each figure was measured. The pictures are made by the caller (the renderer's job);
this module only writes the page."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from .._files import atomic_path
from .spine import TABLE_KEYS, SpineMeasurements

__all__ = ["report_html", "write_report", "METHODS"]

METHODS = {
    "cpr": "The CT resampled along the spinal canal's centre line (found from the spine's mask by the "
    "spine method's canal score and refined to the centroid of each bony ring), straightened: x "
    "left-right, y front-back in mm from the canal, z its arc length; thin planes and 10 mm MIP and "
    "average slabs, names at each level's middle.",
    "3d": "Volume rendering of the CT with each vertebra coloured by its level (spine_color mode), names beside.",
    "heights": "Body heights: the body's extent along its own axis (bisecting its endplates' normals) at 10%, "
    "50% and 90% of its depth in the mid-sagittal plane, on a rigid 0.75 mm grid, each end at the endplate's "
    "edge in the image (the half maximum of the fall from endplate to disc); none for C1, C2, the "
    "sacrum and bodies cut by the field of view.",
    "genant": "Genant grade from the largest height reduction (wedge 1 - Ha/Hp, biconcave 1 - Hm/max(Ha, Hp), "
    "crush 1 - Hp / mean Hp of the levels above and below): 0 below 20%, 1 20-25%, 2 25-40%, 3 above 40%; "
    "thoracic and lumbar levels.",
    "hu": "Cancellous HU: the median of the body's core, 3 mm or more inside its surface, middle half of its height, "
    "front two thirds of its depth (the basivertebral veins behind left out).",
    "canal": "Canal: area and front-back diameter of the polygon of 64 rays from the canal's centre to the "
    "spine's mask, in the plane across the body's axis through its middle (none where a third of the "
    "rays find no bone).",
    "angles": "Angles between endplate planes (fitted over the middle 60% of each body's footprint) projected "
    "onto the patient's coronal (Cobb: the largest curve without a turn back of 5 degrees) or sagittal "
    "plane (lordosis L1-S1, kyphosis T4-T12).",
}
"""One sentence per figure: how it was measured."""


def _img(png, alt):
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}" style="max-width:100%">'


def report_html(measurements: SpineMeasurements, pictures=(), *, title="Spine report", notes=()):
    """The report as one HTML string.

    Parameters
    ----------
    measurements : SpineMeasurements
        From :func:`~spinevtk.measure_spine`.
    pictures : sequence of (caption, PNG bytes, method sentence)
        Figures to embed, in order.
    title : str
    notes : sequence of str
        Lines shown under the title (the source, the levels' warnings, timings).
    """
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;margin:1.5em;background:#fafafa}"
        "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #bbb;padding:3px 6px;"
        "text-align:right}th{background:#eee}td:first-child{text-align:left}figure{margin:1em 0}"
        "figcaption,.method{color:#444;font-size:90%}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    out += [f"<p class='method'>{html.escape(n)}</p>" for n in notes]
    for caption, png, method in pictures:
        out.append(f"<figure>{_img(png, caption)}<figcaption><b>{html.escape(caption)}.</b> ")
        out.append(f"{html.escape(method)}</figcaption></figure>")
    out.append(
        "<h2>Levels</h2><table><tr>" + "".join(f"<th>{html.escape(k)}</th>" for k in TABLE_KEYS) + "</tr>"
    )
    for row in measurements.table:
        cells = "".join(f"<td>{'' if row[k] is None else html.escape(str(row[k]))}</td>" for k in TABLE_KEYS)
        out.append(f"<tr>{cells}</tr>")
    out.append("</table>")
    out += [f"<p class='method'>{html.escape(METHODS[k])}</p>" for k in ("heights", "genant", "hu", "canal")]
    out.append("<h2>Angles</h2><ul>")
    for name, angle in (
        ("Cobb angle", measurements.cobb),
        ("Lumbar lordosis (L1-S1)", measurements.lordosis),
        ("Thoracic kyphosis (T4-T12)", measurements.kyphosis),
    ):
        if angle is None:
            out.append(f"<li>{name}: not in view</li>")
        else:
            out.append(
                f"<li>{name}: {angle.degrees:.1f} degrees, {html.escape(angle.upper)} to "
                f"{html.escape(angle.lower)} ({angle.plane})</li>"
            )
    out.append(f"</ul><p class='method'>{html.escape(METHODS['angles'])}</p>")
    if measurements.warnings:
        out.append(
            "<h2>Warnings</h2><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in measurements.warnings)
        )
        out.append("</ul>")
    out.append("</body></html>")
    return "\n".join(out)


def write_report(path, measurements, pictures=(), *, title="Spine report", notes=()):
    """Write :func:`report_html` to ``path`` (atomically). Returns the path."""
    path = Path(path)
    text = report_html(measurements, pictures, title=title, notes=notes)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return path
