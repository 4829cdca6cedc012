"""The desktop viewer's layout, as plain numbers: where the 3D view, the transfer-function strip,
the slider column and the status line go for a window size, so that nothing covers the scene.

Rectangles are (xmin, ymin, xmax, ymax) in normalized display coordinates (fractions of the
window, y up), as VTK's viewports take them. Pure Python: testable without a window.
"""

from __future__ import annotations

__all__ = ["viewer_layout", "overlaps", "DEFAULT_WINDOW", "window_size_for_screen"]

DEFAULT_WINDOW = (1024, 768)  # when the screen size is not known


def window_size_for_screen(screen=None, fraction: float = 0.8) -> tuple[int, int]:
    """``fraction`` of the screen (width, height) when it is known (both > 0), else 1024 x 768."""
    if screen and len(screen) == 2 and all(int(v) > 0 for v in screen):
        return tuple(max(320, int(round(int(v) * fraction))) for v in screen)
    return DEFAULT_WINDOW


def viewer_layout(
    width: int,
    height: int,
    *,
    sliders: int = 0,
    editor: bool = False,
    status: bool = False,
    cpr: bool = False,
    cpr_aspect: float = 0.45,
) -> dict:
    """Viewports and slider places for a ``width`` x ``height`` pixel window.

    The status line (when ``status``) spans the bottom; the slider column (when ``sliders`` > 0)
    takes the right side above it; the editor strip (when ``editor``) lies under the 3D view, left
    of the column; the CPR panel (when ``cpr``: the straightened spine, ``cpr_aspect`` its picture's
    width over height) stands between the 3D view and the column, above the status line, as wide
    as its picture needs at that height but at most 30% of the window and no wider than the 3D view; the 3D view ("scene")
    takes the rest. Without any panel the scene is the whole
    window. Each slider gets a slot of its own in the column: ``slots[n]`` is its rectangle,
    ``sliders[n]`` its (pointa, pointb) ends, and ``text_height`` the height of its title and value
    as a fraction of the window's height (what VTK's slider representation takes), so that the
    value above the tube and the title below it stay inside the slot.
    """
    width, height = max(int(width), 1), max(int(height), 1)
    status_px = min(max(20.0, 0.028 * height), 0.12 * height) if status else 0.0
    column_px = min(max(0.22 * width, 200.0), 320.0, 0.4 * width) if sliders else 0.0
    editor_px = min(max(0.22 * height, 110.0), 240.0, 0.3 * height) if editor else 0.0
    left = width - column_px
    cpr_px = (
        min(max(float(cpr_aspect), 0.05) * (height - status_px), 0.3 * width, 0.5 * (width - column_px))
        if cpr
        else 0.0
    )  # never wider than the 3D view beside it
    n = lambda x, y: (x / width, y / height)  # noqa: E731
    scene = (*n(0.0, status_px + editor_px), *n(left - cpr_px, height))
    layout = {
        "window": (width, height),
        "scene": scene,
        "editor": (*n(0.0, status_px), *n(left - cpr_px, status_px + editor_px)) if editor else None,
        "cpr": (*n(left - cpr_px, status_px), *n(left, height)) if cpr else None,
        "status": (*n(0.0, 0.0), *n(width, status_px)) if status else None,
        "column": (*n(left, status_px), *n(width, height)) if sliders else None,
        "slots": [],
        "sliders": [],
        "text_height": 0.0,
        "tube_width": 0.0,
        "handle_width": 0.0,
    }
    if sliders:
        top, bottom = height - 6.0, status_px + 6.0
        slot_px = min(72.0, (top - bottom) / sliders)
        text_px = min(14.0, 0.22 * slot_px)  # value above the tube, title below, a gap each side
        layout["text_height"] = text_px / height  # VTK scales a slider's text by the window height
        layout["tube_width"] = min(6.0, 0.08 * slot_px) / height  # and its tube and handle likewise
        layout["handle_width"] = min(14.0, 0.2 * slot_px) / height
        for k in range(sliders):
            y1 = top - k * slot_px
            y0 = y1 - slot_px
            centre = y0 + 0.55 * slot_px  # the value's text above, the title's below
            layout["slots"].append((*n(left, y0), *n(width, y1)))
            layout["sliders"].append((n(left + 0.1 * column_px, centre), n(left + 0.9 * column_px, centre)))
    return layout


def overlaps(a, b) -> bool:
    """Whether two (xmin, ymin, xmax, ymax) rectangles share any area (touching edges do not)."""
    if a is None or b is None:
        return False
    eps = 1e-9  # rounding where two panels meet
    return a[0] < b[2] - eps and b[0] < a[2] - eps and a[1] < b[3] - eps and b[1] < a[3] - eps
