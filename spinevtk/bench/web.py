"""The web viewer in a real browser: round trip from an input event to a new frame on the page,
still and while dragging, and the server's memory.

    python benchmarks/bench_web.py [--size 40x512x512] [--view 800] [--drags 3] [--clicks 9]

``spinevtk serve`` runs in its own process on 127.0.0.1; headless Chromium (Debian's chromium
and chromium-driver, driven by selenium) opens the page. Every frame reaching the page is
timed in the page itself (the remote view's ``<img>`` gets a new source), so the figures are
what a user sees: server render, JPEG encoding, websocket, decoding.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
# known to work in this sandbox: no GPU, no network beyond localhost, root
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)
# every new source of the remote view's <img> is a frame: its time, and the picture's size
_WATCH_FRAMES = """
window.__frames = window.__frames || [];
if (!window.__watching) {
  window.__watching = true;
  new MutationObserver(records => {
    for (const r of records) {
      const el = r.target;
      if (el.tagName === 'IMG' && r.attributeName === 'src' && el.src.startsWith('blob:')) {
        window.__frames.push(performance.now());
      }
    }
  }).observe(document.body, {attributes: true, subtree: true, attributeFilter: ['src']});
}
"""
_VIEW_IMAGE = "return Array.from(document.querySelectorAll('img')).find(i => i.src.startsWith('blob:'))"
_PIXELS = """
const img = arguments[0];
const canvas = document.createElement('canvas');
canvas.width = img.naturalWidth; canvas.height = img.naturalHeight;
canvas.getContext('2d').drawImage(img, 0, 0);
return canvas.toDataURL('image/png');
"""


def browser_missing() -> str | None:
    """Why the browser tests and this benchmark cannot run here, or None."""
    for path in (CHROMIUM, CHROMEDRIVER):
        if not Path(path).exists():
            return f"{path} is missing (Debian's chromium and chromium-driver packages)"
    for module in ("selenium", "trame", "trame_vtk", "trame_vuetify"):
        try:
            __import__(module)
        except ImportError:
            return f"{module} is not installed (pip install -e '.[test,web]')"
    return None


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def running_server(arguments=(), port=None, timeout_s: float = 180.0, host: str = "127.0.0.1"):
    """``spinevtk serve`` in its own process on 127.0.0.1 (or ``host``, which ``arguments`` must
    name as ``--host``); yields (url, process); stops it after."""
    port = port or free_port()
    command = [sys.executable, "-m", "spinevtk.cli", "serve", *map(str, arguments), "--port", str(port)]
    log = tempfile.TemporaryFile()
    process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    process.log = log
    url = f"http://{host}:{port}/"
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            if process.poll() is not None:
                log.seek(0)
                raise RuntimeError(
                    f"spinevtk serve exited ({process.returncode}): {log.read().decode()[-2000:]}"
                )
            with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=1):
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"spinevtk serve did not listen on {port} within {timeout_s:.0f} s")
            time.sleep(0.3)
        yield url, process
    finally:
        process.terminate()
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        log.close()


def server_output(process) -> str:
    """What a :func:`running_server` process has printed so far."""
    process.log.flush()
    process.log.seek(0)
    return process.log.read().decode(errors="replace")


@contextlib.contextmanager
def chromium(width: int = 1300, height: int = 900):
    """Headless Chromium driven by selenium, with a fresh profile removed afterwards."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="spinevtk-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def open_viewer(driver, url: str, view_size=None, timeout_s: float = 120.0):
    """Open the page, wait for its first frame; with ``view_size`` (w, h) resize the window so
    that the remote view gets that many pixels, and wait for a frame of that size."""
    driver.get(url)
    driver.execute_script(_WATCH_FRAMES)
    image = wait_for(lambda: _view_image(driver, require_size=None), timeout_s, "the first frame")
    return image if view_size is None else resize_view(driver, image, view_size)


def resize_view(driver, image, view_size):
    """Resize the browser window so that the remote view gets ``view_size`` (w, h) pixels; the
    view's image once a frame of that size has come."""
    want = tuple(int(v) for v in view_size)
    for _ in range(3):
        rect = driver.execute_script(
            "const r = arguments[0].getBoundingClientRect(); return [r.width, r.height]", image
        )
        size = driver.get_window_size()
        driver.set_window_size(
            size["width"] + want[0] - round(rect[0]), size["height"] + want[1] - round(rect[1])
        )
        resized = wait_for(lambda: _view_image(driver, require_size=want), 30, f"a {want[0]}x{want[1]} frame")
        if resized is not None:
            return resized
    return image


def _view_image(driver, require_size=None):
    image = driver.execute_script(_VIEW_IMAGE)
    if image is None:
        return None
    size = driver.execute_script("return [arguments[0].naturalWidth, arguments[0].naturalHeight]", image)
    if size[0] == 0 or (require_size is not None and tuple(size) != tuple(require_size)):
        return None
    return image


def wait_for(probe, timeout_s: float, what: str, interval_s: float = 0.1):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = probe()
        if value:
            return value
        time.sleep(interval_s)
    raise TimeoutError(f"no {what} within {timeout_s:.0f} s")


def frame_count(driver) -> int:
    return driver.execute_script("return window.__frames.length")


def frame_times_s(driver) -> list[float]:
    return [t / 1000.0 for t in driver.execute_script("return window.__frames")]


def view_pixels(driver) -> np.ndarray:
    """The frame the page shows now, decoded by the browser: (height, width, 3) uint8."""
    from PIL import Image

    url = driver.execute_script(_PIXELS, driver.execute_script(_VIEW_IMAGE))
    data = base64.b64decode(url.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def wait_for_still_frame(driver, quiet_s: float = 2.5, timeout_s: float = 90.0) -> np.ndarray:
    """The picture once no new frame has come for ``quiet_s`` (the full-quality one)."""
    deadline = time.monotonic() + timeout_s
    count, since = frame_count(driver), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.1)
        now = frame_count(driver)
        if now != count:
            count, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return view_pixels(driver)
    raise TimeoutError("the view never stayed still")


def state_value(driver, name: str):
    """A value of the page's trame state (what the server last sent)."""
    return driver.execute_script("return window.trame.state.get(arguments[0])", name)


def set_state(driver, name: str, value) -> None:
    """Change the page's trame state as a widget does (the server follows)."""
    driver.execute_script("window.trame.state.set(arguments[0], arguments[1])", name, value)


def drag(driver, element, dx: int, dy: int = 0, steps: int = 60, step_ms: int = 33):
    """Press the left button in the middle of ``element``, move by (dx, dy) in ``steps`` moves of
    ``step_ms`` each, release; returns (press time, release time) in page seconds."""
    from selenium.webdriver.common.action_chains import ActionChains

    started = driver.execute_script("return performance.now()") / 1000.0
    chain = ActionChains(driver, duration=step_ms).move_to_element(element).click_and_hold()
    for _ in range(steps):
        chain.move_by_offset(round(dx / steps), round(dy / steps))
    chain.release().perform()
    ended = driver.execute_script("return performance.now()") / 1000.0
    return started, ended


def rss_peak_mb(pid: int) -> float:
    """The peak resident memory of a process (VmHWM), MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def render_alone(view: int = 800, frames: int = 9, path=None) -> dict:
    """The peer in the same run: the server's scene (``path``, or the phantom ``spinevtk serve``
    shows without one) rendered in this process with no browser, still at ``view`` pixels and
    moving as the page gets it (the interactive ratio of the size, the scene's level of detail,
    held to its frame rate), median seconds a frame."""
    import pyvista as pv

    from ..data import spine_phantom
    from ..segment import segment_spine
    from ..viewer import Scene, load_image
    from ..viewer.web import INTERACTIVE_RATIO, SERVED_RENDER_FPS

    image = load_image(path) if path is not None else spine_phantom(seed=0)[0]
    scene = Scene(
        image,
        pv.Plotter(off_screen=True, window_size=(view, view)),
        mask=segment_spine(image).mask,
        interactive_fps=SERVED_RENDER_FPS,
    )
    window, camera = scene.plotter.ren_win, scene.plotter.renderer.GetActiveCamera()

    def turn() -> float:
        camera.Azimuth(2.0)
        window.Render()  # a first frame at this size and quality builds its shader variant
        times = []
        for _ in range(frames):
            camera.Azimuth(2.0)
            started = time.perf_counter()
            window.Render()
            times.append(time.perf_counter() - started)
        return statistics.median(times)

    try:
        still_s = turn()
        moving = round(view * INTERACTIVE_RATIO)
        window.SetSize(moving, moving)
        scene.start_interaction()
        moving_s = turn()
        return {
            "still_render_s": still_s,
            "moving_render_s": moving_s,
            "moving_size": moving,
            "moving_quality": dict(scene.interactive_quality),
        }
    finally:
        scene.plotter.close()


def measure(arguments=(), view: int = 800, drags: int = 3, clicks: int = 9) -> dict:
    """Frames per second while dragging, the round trip of a click to the next frame, memory."""
    from selenium.webdriver.common.by import By

    with running_server(arguments) as (url, process), chromium() as driver:
        started = time.perf_counter()
        open_viewer(driver, url)  # the page at the browser window's own size: its first frame
        first_frame_s = time.perf_counter() - started
        image = resize_view(driver, _view_image(driver), (view, view))  # the same page, resized
        sized_frame_s = time.perf_counter() - started
        wait_for_still_frame(driver)
        still_s, full_s = [], []
        for n in range(clicks):  # a named view: a quick frame, then the still one
            before = frame_count(driver)
            button = driver.find_element(By.ID, f"view-{('left', 'anterior')[n % 2]}")
            clicked = driver.execute_script("arguments[0].click(); return performance.now()", button) / 1000.0
            wait_for(lambda: frame_count(driver) > before, 30, "a frame after the click", 0.005)
            still_s.append(frame_times_s(driver)[before] - clicked)
            wait_for_still_frame(driver)  # quiet for 2.5 s: the still frame has come
            full_s.append(frame_times_s(driver)[-1] - clicked)
        fps, intervals, back_s = [], [], []
        for n in range(drags):
            before = frame_count(driver)
            pressed, released = drag(driver, image, (-1) ** n * 300, 0, steps=60, step_ms=33)
            times = [t for t in frame_times_s(driver)[before:] if pressed <= t <= released]
            fps.append(len(times) / (released - pressed))
            intervals += list(np.diff(times))
            wait_for_still_frame(driver)
            back_s.append(frame_times_s(driver)[-1] - released)  # the full-size still frame, shown
        return {
            "view": view,
            "first_frame_s": first_frame_s,
            "sized_frame_s": sized_frame_s,
            "still_round_trip_s": statistics.median(still_s),
            "full_round_trip_s": statistics.median(full_s),
            "drag_fps": statistics.median(fps),
            "drag_frame_interval_s": statistics.median(intervals),
            "drag_fps_runs": fps,
            "still_after_release_s": statistics.median(back_s),
            "server_peak_rss_mb": rss_peak_mb(process.pid),
        }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", nargs="*", help="a DICOM folder (default: the built-in phantom)")
    parser.add_argument(
        "--view", type=int, default=800, help="the remote view's side in pixels (default 800)"
    )
    parser.add_argument("--drags", type=int, default=3)
    parser.add_argument("--clicks", type=int, default=9)
    args = parser.parse_args(argv)
    missing = browser_missing()
    if missing:
        print(f"bench_web: cannot run: {missing}", file=sys.stderr)
        return 2
    from ..viewer import INTERACTIVE_QUALITY
    from ..viewer.web import INTERACTIVE_RATIO, SERVED_RENDER_FPS

    load_before = os.getloadavg()[0]
    alone = render_alone(args.view, path=args.path[0] if args.path else None)
    figures = measure(args.path, args.view, args.drags, args.clicks)
    load_after = os.getloadavg()[0]
    source = args.path[0] if args.path else "the phantom"
    print(
        f"web viewer on {source}, {args.view}x{args.view} view, {os.cpu_count()} cores, Chromium headless on "
        f"127.0.0.1: first frame {figures['first_frame_s']:.1f} s after page load ({figures['sized_frame_s']:.1f} s "
        f"to the {args.view}x{args.view} one after resizing the window); a click to its first frame "
        f"{1000 * figures['still_round_trip_s']:.0f} ms, to its full-quality frame "
        f"{1000 * figures['full_round_trip_s']:.0f} ms (medians of {args.clicks}); while dragging "
        f"{figures['drag_fps']:.1f} frames per second (median of {args.drags} drags: "
        f"{', '.join(f'{v:.1f}' for v in figures['drag_fps_runs'])}; median gap "
        f"{1000 * figures['drag_frame_interval_s']:.0f} ms; moving frames at {INTERACTIVE_RATIO} of the size, "
        f"starting from {INTERACTIVE_QUALITY}, renders held to {SERVED_RENDER_FPS:g} fps); the full-quality frame "
        f"{figures['still_after_release_s']:.2f} s after the release (median); server peak memory "
        f"{figures['server_peak_rss_mb']:.0f} MB"
    )
    print(
        f"the same scene rendered alone in this run (no browser, no encoding): still {args.view}x{args.view} "
        f"{alone['still_render_s']:.3f} s a frame, moving {alone['moving_size']}x{alone['moving_size']} "
        f"{alone['moving_render_s']:.3f} s ({1 / alone['moving_render_s']:.1f} fps, {alone['moving_quality']}); the page gets "
        f"{figures['drag_fps'] * alone['moving_render_s']:.2f} of that rate while dragging and a click's frame "
        f"after {figures['still_round_trip_s'] / alone['still_render_s']:.1f} still renders' time; "
        f"load average {load_before:.1f} before, {load_after:.1f} after (2 cores)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
