"""The viewer in a real X window (Xvfb): its picture shows the volume with no widget in the 3D view,
the status line names the mode before and after `m`, and `h` shows and hides the help.

Skipped where Xvfb is not installed (``.ci/run`` installs it), never when CI is set.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

SCREEN = (1280, 1024)

# run in a child process with DISPLAY set, so that VTK opens an X window (not the EGL off-screen one)
CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    import pyvista as pv
    import spinevtk as sv
    from spinevtk.viewer import Viewer

    pv.OFF_SCREEN = False
    out = sys.argv[1]
    image, truth = sv.data.spine_phantom(shape=(12, 96, 96), seed=3, spacing=(1.5, 1.5, 3.0))
    v = Viewer(image, mask=truth, mode="toon", off_screen=False)  # no window_size: from the screen
    v.add_parameter_sliders()
    v.add_light_sliders()
    v.add_transfer_function_editor()
    v.add_status_line()
    v.plotter.show(interactive=False, auto_close=False)

    def region(pixels, rect):
        height, width = pixels.shape[:2]
        x0, y0, x1, y1 = rect
        return pixels[int(round((1 - y1) * height)):int(round((1 - y0) * height)),
                      int(round(x0 * width)):int(round(x1 * width))]

    def key(sym):
        v.plotter.iren.interactor.SetKeySym(sym)
        v.plotter.iren.interactor.InvokeEvent("KeyPressEvent")

    report = {"window": list(v.plotter.ren_win.GetSize()), "screen": list(v.plotter.ren_win.GetScreenSize()),
              "title": v.plotter.ren_win.GetWindowName(), "offscreen": bool(v.plotter.ren_win.GetOffScreenRendering()),
              "class": v.plotter.ren_win.GetClassName()}
    everything = v.screenshot(out + "/viewer.png")
    report["picture"] = list(everything.shape)
    layout = v.layout
    report["layout"] = {k: layout[k] for k in ("scene", "editor", "status", "column", "slots")}
    scene = region(everything, layout["scene"])
    report["scene_lit"] = float((scene.max(axis=-1) > 40).mean())
    report["status_before"] = v._status[1].GetInput()
    key("m")
    report["status_after"] = v._status[1].GetInput()
    report["mode_after"] = v.volume.mode.name
    before_help = region(v.pixels(), layout["scene"]).astype(int)
    key("h")
    report["help_shown"] = v.help_shown
    with_help = v.screenshot(out + "/help.png")
    report["help_changed_scene"] = int(np.abs(region(with_help, layout["scene"]).astype(int) - before_help).max())
    key("h")
    report["help_hidden"] = not v.help_shown
    report["after_help_same"] = bool(np.array_equal(region(v.pixels(), layout["scene"]).astype(int), before_help))
    # the same picture without any widget: the 3D view must not change by one pixel
    shown = v.pixels()
    for widget in v._sliders:
        widget.Off()
    v.editor.renderer.DrawOff()
    v._status[0].DrawOff()
    bare = v.pixels()
    report["scene_unchanged_without_widgets"] = bool(np.array_equal(region(bare, layout["scene"]),
                                                                     region(shown, layout["scene"])))
    report["column_changed_without_widgets"] = int(np.abs(region(bare, layout["column"]).astype(int)
                                                    - region(shown, layout["column"])).max())
    print("REPORT " + json.dumps(report))
    v.plotter.close()
""")


@pytest.fixture()
def xvfb_display():
    """A fresh Xvfb on a free display number (Xvfb picks it: -displayfd)."""
    if shutil.which("Xvfb") is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set and Xvfb is not installed (.ci/run installs it with apt-get as root)")
        pytest.skip("Xvfb is not installed (apt-get install xvfb; .ci/run does it)")
    read, write = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    try:
        with os.fdopen(read) as pipe:
            number = pipe.readline().strip()
        if not number:
            pytest.fail("Xvfb did not start")
        yield f":{number}"
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_the_viewer_window_under_x(xvfb_display, tmp_path):
    env = {**os.environ, "DISPLAY": xvfb_display}
    for name in ("PYVISTA_OFF_SCREEN", "VTK_DEFAULT_OPENGL_WINDOW"):  # this process's EGL choice: not for X
        env.pop(name, None)
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(tmp_path)], env=env, capture_output=True, text=True, timeout=300
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("REPORT ")]
    assert done.returncode == 0 and lines, done.stdout[-2000:] + done.stderr[-4000:]
    report = json.loads(lines[-1][len("REPORT ") :])
    assert not report["offscreen"] and "X" in report["class"]  # a real X window
    assert report["screen"] == list(SCREEN)
    assert report["window"] == [int(round(0.8 * SCREEN[0])), int(round(0.8 * SCREEN[1]))]  # 80% of the screen
    assert report["picture"][:2] == report["window"][::-1]
    assert report["title"].startswith("spinevtk - ")
    assert report["scene_lit"] > 0.02  # the rendered volume is in the 3D view's region
    assert report["scene_unchanged_without_widgets"]  # no widget pixel inside the 3D view
    assert report["column_changed_without_widgets"] > 100  # the sliders are drawn, in their column
    assert "mode toon" in report["status_before"]
    assert report["mode_after"] != "toon" and f"mode {report['mode_after']}" in report["status_after"]
    assert report["help_shown"] and report["help_changed_scene"] > 100
    assert report["help_hidden"] and report["after_help_same"]
    assert (tmp_path / "viewer.png").stat().st_size > 0
