"""The web viewer in a real browser: ``spinevtk serve`` on 127.0.0.1 and headless Chromium (Debian's
chromium and chromium-driver, driven by selenium). The page's frames are compared with the same
scene rendered here off-screen and with ``render_png``; choosing MIP gives MIP's picture; a drag
turns the camera; the server stops; the notebook under docs/ runs and its cell shows the viewer.

Skipped where Chromium, chromedriver or the web extra are missing (``.ci/run`` installs them),
never when CI is set.
"""

from __future__ import annotations

import os
import re
import socket
import time
from pathlib import Path

import numpy as np
import pytest

import spinevtk as sv
from spinevtk.bench import web
from spinevtk.bench.render import psnr
from spinevtk.viewer import INTERACTIVE_QUALITY
from spinevtk.viewer.detail import SAMPLE_DISTANCE_RANGE, STEP_RANGE

VIEW = (400, 400)  # the remote view's pixels: small, so that llvmpipe keeps up
NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "web_viewer.ipynb"


def _need_browser():
    missing = web.browser_missing()
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set and the browser tests cannot run: {missing} (.ci/run installs it)")
        pytest.skip(missing)


def _outside_axes(size=VIEW) -> np.ndarray:
    """Pixels away from the orientation marker (the scene's lower left fifth)."""
    keep = np.ones(size[::-1], bool)
    keep[int(0.75 * size[1]) :, : int(0.25 * size[0])] = False
    return keep


def _psnr(a, b, keep) -> float:
    return psnr(a[keep].astype(float), b[keep].astype(float))


def _silhouette_iou(a, b, keep) -> float:
    fa, fb = (a.max(axis=2) > 20) & keep, (b.max(axis=2) > 20) & keep
    return (fa & fb).sum() / (fa | fb).sum()


@pytest.fixture(scope="module")
def phantom():
    image, _ = sv.data.spine_phantom(seed=0)  # what spinevtk serve shows without a path
    return image, sv.segment_spine(image).mask


def _local_scene(phantom, **options):
    """The server's scene, rendered here off-screen at the view's size."""
    import pyvista as pv

    from spinevtk.viewer import Scene

    image, mask = phantom
    options.setdefault("mode", "phong")  # spinevtk serve's own segmentation is a layer: phong
    return Scene(image, pv.Plotter(off_screen=True, window_size=VIEW), mask=mask, **options)


@pytest.fixture(scope="module")
def page():
    _need_browser()
    with web.running_server() as (url, process), web.chromium() as driver:
        image = web.open_viewer(driver, url, view_size=VIEW)
        web.wait_for_still_frame(driver)
        yield driver, image, process


def _click_label(driver, text: str) -> None:
    from selenium.webdriver.common.by import By

    driver.find_element(By.XPATH, f"//label[normalize-space()='{text}']").click()


def _choose(driver, select_id: str, item: str) -> None:
    """Pick an item of a Vuetify select as a user does: open the field, click the entry."""
    from selenium.webdriver.common.by import By

    field = driver.find_element(By.ID, select_id).find_element(
        By.XPATH, "./ancestor::div[contains(@class,'v-field')]"
    )
    field.click()
    entry = web.wait_for(
        lambda: [
            e
            for e in driver.find_elements(By.CSS_SELECTOR, ".v-overlay .v-list-item")
            if e.text.strip() == item
        ],
        10,
        f"the entry {item!r}",
    )
    entry[0].click()


def test_the_page_shows_the_volume_as_render_png_draws_it(page, phantom):
    driver, _, _ = page
    assert "mode phong" in driver.find_element("id", "status").text
    _click_label(driver, "outline")  # the layer control: the outline off, as render_png draws none
    web.wait_for(lambda: web.state_value(driver, "layer_outline") is False, 10, "the outline off")
    time.sleep(0.3)
    shown = web.wait_for_still_frame(driver)
    assert shown.shape == (VIEW[1], VIEW[0], 3)
    keep = _outside_axes()
    scene = _local_scene(phantom)
    scene.show_layer("outline", False)
    here = scene.pixels()
    image, mask = phantom
    reference = sv.render_png(image, None, mode="phong", mask=mask, tf="ct-bone", view="anterior", size=VIEW)
    # the same scene: equal but for the JPEG (41 dB measured); a camera or size off by little is < 20 dB
    assert _psnr(shown, here, keep) > 35
    # render_png lights its bare renderer with the viewer's light kit (the default look): the same
    # picture but for the JPEG, and the volume covers the same pixels
    assert _psnr(shown, reference, keep) > 35
    assert _silhouette_iou(shown, reference, keep) > 0.98
    assert (shown.max(axis=2) > 20).sum() > 0.1 * keep.sum()  # and it is there, not a blank frame


def test_choosing_mip_gives_the_mip_picture(page, phantom):
    driver, _, _ = page
    if web.state_value(driver, "layer_outline"):
        _click_label(driver, "outline")  # render_png draws no outline
        web.wait_for(lambda: web.state_value(driver, "layer_outline") is False, 10, "the outline off")
        time.sleep(0.3)
    before = web.wait_for_still_frame(driver)
    _choose(driver, "mode", "mip")
    web.wait_for(
        lambda: "mode mip" in driver.find_element("id", "status").text, 20, "the status line's mode mip"
    )
    time.sleep(0.3)
    shown = web.wait_for_still_frame(driver)
    keep = _outside_axes()
    image, mask = phantom
    mip = sv.render_png(image, None, mode="mip", mask=mask, tf="ct-bone", view="anterior", size=VIEW)
    # maximum intensity projection needs no light: the page equals render_png (43 dB measured), and
    # is far from the phong picture it replaced
    assert _psnr(shown, mip, keep) > 35
    assert _psnr(shown, before, keep) < 20
    _choose(driver, "mode", "phong")
    web.wait_for(lambda: "mode phong" in driver.find_element("id", "status").text, 20, "mode phong again")


def test_a_drag_turns_the_camera_about_the_view_up(page):
    driver, image, _ = page
    web.wait_for_still_frame(driver)
    camera = web.state_value(driver, "camera")
    before = web.view_pixels(driver)
    driver.execute_script(
        """const img = arguments[0]; window.__sizes = []; window.__statuses = [];
        img.addEventListener('load', () => window.__sizes.push(img.naturalWidth));
        const status = document.getElementById('status');
        new MutationObserver(() => window.__statuses.push(status.textContent))
            .observe(status, {childList: true, characterData: true, subtree: true});""",
        image,
    )
    web.drag(driver, image, 160, 0, steps=30, step_ms=33)
    after_camera = web.wait_for(
        lambda: (c := web.state_value(driver, "camera")) != camera and c, 20, "a new camera"
    )
    sizes = driver.execute_script("return window.__sizes")
    still = web.wait_for_still_frame(driver)
    statuses = driver.execute_script("return window.__statuses")
    focal = np.asarray(camera["focal_point"])
    old, new = np.asarray(camera["position"]) - focal, np.asarray(after_camera["position"]) - focal
    up = np.asarray(camera["view_up"])
    angle = np.degrees(np.arccos(np.clip(old @ new / np.linalg.norm(old) / np.linalg.norm(new), -1, 1)))
    assert angle > 10  # a horizontal drag of 160 pixels turns the camera by tens of degrees
    assert np.allclose(after_camera["focal_point"], camera["focal_point"], atol=1e-6)
    assert abs(np.linalg.norm(new) - np.linalg.norm(old)) < 1e-3 * np.linalg.norm(old)  # a turn, no dolly
    assert abs(new @ up - old @ up) < 0.02 * np.linalg.norm(old)  # about the view up: its height stays
    assert _psnr(still, before, _outside_axes()) < 25
    assert still.shape == (VIEW[1], VIEW[0], 3)  # the still frame at full size again
    assert min(sizes) <= VIEW[0] // 2  # while moving, smaller frames (the interactive ratio)
    # and cheaper ones (the scene's level of detail), said by the status line; full quality after.
    # The moving frames are held to the frame rate (spinevtk.viewer.detail): the step starts at 3
    # voxels and may grow to 4 on a slow machine, the sampling anywhere in its range
    quality = re.compile(r"step (\d+(?:\.\d+)?)  sampling (\d+(?:\.\d+)?)")
    shown = [tuple(map(float, m.groups())) for m in map(quality.search, statuses) if m]
    moving = [(step, sampling) for step, sampling in shown if step >= INTERACTIVE_QUALITY["step_size"]]
    assert moving and all(
        step <= STEP_RANGE[1] and SAMPLE_DISTANCE_RANGE[0] <= sampling <= SAMPLE_DISTANCE_RANGE[1]
        for step, sampling in moving
    ), statuses
    assert "step 0.5  sampling 1" in web.state_value(driver, "status")


def test_the_view_buttons_put_the_camera_on_the_patients_side(page):
    from selenium.webdriver.common.by import By

    driver, _, _ = page
    for name, axis, sign in (("left", 0, 1), ("posterior", 1, 1), ("anterior", 1, -1)):
        driver.find_element(By.ID, f"view-{name}").click()

        def camera_there(axis=axis, sign=sign):
            camera = web.state_value(driver, "camera")
            direction = np.asarray(camera["position"]) - np.asarray(camera["focal_point"])
            return sign * direction[axis] > 0.99 * np.linalg.norm(direction)

        web.wait_for(camera_there, 20, f"the camera on the {name} side (LPS)")


def test_the_modes_parameter_sliders_come_from_its_plugin(page, phantom):
    from selenium.webdriver.common.by import By

    driver, _, _ = page
    _choose(driver, "mode", "toon")
    labels = web.wait_for(
        lambda: [
            e.text for e in driver.find_elements(By.CSS_SELECTOR, ".v-slider .v-label") if e.text == "levels"
        ],
        20,
        "the toon mode's levels slider",
    )
    assert labels == ["levels"]
    levels = next(p for p in sv.get_mode("toon").parameters if p.name == "levels")
    assert web.state_value(driver, "param_levels") == levels.default
    before = web.wait_for_still_frame(driver)
    web.set_state(driver, "param_levels", 2)
    web.wait_for(lambda: "mode toon" in driver.find_element("id", "status").text, 10, "mode toon")
    time.sleep(0.5)
    two_bands = web.wait_for_still_frame(driver)
    assert _psnr(two_bands, before, _outside_axes()) < 35  # fewer bands, another picture
    _choose(driver, "mode", "phong")
    web.wait_for(lambda: "mode phong" in driver.find_element("id", "status").text, 20, "mode phong again")


def test_the_server_warns_when_not_local_and_stops():
    _need_browser()
    # 127.0.0.2: beyond 127.0.0.1 for spinevtk (the non-loopback path), yet still this machine only
    with web.running_server(["--host", "127.0.0.2"], host="127.0.0.2") as (url, process):
        assert web.wait_for(
            lambda: "warning: listening on 127.0.0.2" in web.server_output(process), 10, "the warning"
        )
    assert process.returncode is not None  # terminated, not left behind
    port = int(url.rsplit(":", 1)[1].strip("/"))
    with pytest.raises(OSError), socket.create_connection(("127.0.0.2", port), timeout=2):
        pass


def _printed_url(process) -> str:
    pattern = r"spinevtk serve: (http://\S+\?token=\S+)"
    web.wait_for(lambda: re.search(pattern, web.server_output(process)), 60, "the printed URL")
    return re.search(pattern, web.server_output(process)).group(1)


def _status(url: str, **headers) -> int:
    import requests

    return requests.get(url, headers=headers, timeout=10, allow_redirects=False).status_code


WEBSOCKET_UPGRADE = {
    "Upgrade": "websocket",
    "Connection": "Upgrade",
    "Sec-WebSocket-Version": "13",
    "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
}


def test_beyond_loopback_every_request_needs_the_printed_token():
    _need_browser()
    with web.running_server(["--host", "127.0.0.2"], host="127.0.0.2") as (bare, process):
        printed = _printed_url(process)
        token = printed.split("?token=", 1)[1]
        assert printed == f"{bare}?token={token}" and len(token) >= 40
        # every HTTP request and the websocket, without the token: refused, a wrong one 403
        for path in ("", "index.html", "ws"):
            assert _status(bare + path) == 401, path
            assert _status(f"{bare}{path}?token={token[:-1]}x") == 403, path
        assert _status(bare + "ws", **WEBSOCKET_UPGRADE) == 401
        assert _status(bare + "ws", Cookie=f"spinevtk_token={token}x", **WEBSOCKET_UPGRADE) == 403
        assert _status(bare + "ws", Cookie=f"spinevtk_token={token}", **WEBSOCKET_UPGRADE) == 101
        with web.chromium() as driver:
            driver.get(bare)  # the bare URL: a refusal, no scan
            assert "needs its token" in driver.page_source
            assert not driver.find_elements("id", "status") and not driver.find_elements("tag name", "img")
            web.open_viewer(driver, printed, view_size=VIEW)  # the printed URL: the volume
            frame = web.wait_for_still_frame(driver)
            assert (frame.max(axis=2) > 20).mean() > 0.05  # the phantom, not a blank view
            assert "mode phong" in driver.find_element("id", "status").text
        assert token not in web.server_output(process).replace(printed, "")  # printed once, logged nowhere


def test_a_token_file_guards_the_page_on_127_0_0_1_too(tmp_path):
    _need_browser()
    token_file = tmp_path / "token"
    token_file.write_text("a-token-of-our-own-0123456789\n")
    token_file.chmod(0o600)
    with web.running_server(["--token-file", token_file]) as (bare, process):
        assert _printed_url(process) == f"{bare}?token=a-token-of-our-own-0123456789"
        assert (
            _status(bare) == 401 and _status(bare + "index.html?token=a-token-of-our-own-0123456789") == 200
        )
    token_file.write_text("short\n")
    assert main_status(["serve", "--token-file", str(token_file), "--port", "0"]) == 2


def main_status(argv) -> int:
    from spinevtk.cli import main

    return main(argv)


def test_the_notebook_runs_and_its_cell_shows_the_viewer():
    _need_browser()
    try:
        import ipykernel  # noqa: F401  (the notebook's kernel)
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip("ipykernel is not installed (pip install -e '.[test]')")
    import nbformat
    from nbclient import NotebookClient

    notebook = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(
        notebook, timeout=300, kernel_name="python3", resources={"metadata": {"path": "."}}
    )
    with client.setup_kernel():
        for index, cell in enumerate(notebook.cells):
            client.execute_cell(cell, index)  # raises CellExecutionError on any failing cell
        html = [
            output["data"]["text/html"]
            for cell in notebook.cells
            if cell.cell_type == "code"
            for output in cell.outputs
            if "text/html" in output.get("data", {})
        ]
        assert len(html) == 1 and "<iframe" in html[0]
        url = re.search(r'src="([^"]+)"', html[0]).group(1)
        assert url.startswith("http://127.0.0.1:")
        with web.chromium() as driver:
            web.open_viewer(driver, url, view_size=VIEW)
            shown = web.wait_for_still_frame(driver)
            assert "mode toon" in driver.find_element("id", "status").text
    # the notebook's scene, here: the small phantom in toon mode
    import pyvista as pv
    from scipy import ndimage

    from spinevtk.viewer import Scene

    image, _ = sv.data.spine_phantom(shape=(24, 256, 256), seed=0)
    scene = Scene(
        image, pv.Plotter(off_screen=True, window_size=VIEW), mask=sv.segment_spine(image).mask, mode="toon"
    )
    here = scene.pixels()
    scene.show_layer("outline", False)
    lines = ndimage.binary_dilation((scene.pixels() != here).any(axis=2), iterations=2)
    # the JPEG blurs the outline's one-pixel lines: compared away from them (41 dB measured)
    assert _psnr(shown, here, _outside_axes() & ~lines) > 35


@pytest.fixture(scope="module")
def levels_phantom_file(tmp_path_factory):
    image, _ = sv.data.spine_levels_phantom()
    path = tmp_path_factory.mktemp("levels") / "levels_phantom.nrrd"
    sv.write_image(image, path)
    return path


def test_the_cpr_panel_beside_the_view_moves_it_to_the_level_clicked(levels_phantom_file, tmp_path):
    """``spinevtk serve PATH --levels``: the straightened spine beside the 3D view; a click on L2's
    body in it centres the camera and the slices on L2 (the same levels named here) and a new frame
    comes."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    _need_browser()
    image = sv.read_image(levels_phantom_file)
    levels = sv.label_vertebrae(image)  # what the server names, the same function on the same image
    with web.running_server([levels_phantom_file, "--levels"]) as (url, _), web.chromium() as driver:
        web.open_viewer(driver, url)  # the window's own size: the view takes what the panel leaves
        panel = web.wait_for(lambda: driver.find_elements(By.ID, "cpr-panel"), 60, "the CPR panel")[0]
        web.wait_for(
            lambda: driver.execute_script("return arguments[0].naturalWidth", panel) > 0, 30, "its picture"
        )
        picture_size = driver.execute_script(
            "return [arguments[0].naturalWidth, arguments[0].naturalHeight]", panel
        )
        view = driver.execute_script(_VIEW_RECT)
        box = driver.execute_script(_RECT, panel)
        assert box[0] >= view[0] + view[2] - 1  # beside the 3D view, right of it, not over it
        assert box[3] > 0.9 * view[3]  # as tall as the view
        shown = min(box[2] / picture_size[0], box[3] / picture_size[1]) * np.asarray(picture_size)
        assert shown[1] > 0.9 * box[3] or shown[0] > 0.9 * box[2]  # the picture fills its room
        before = web.wait_for_still_frame(driver)
        camera = web.state_value(driver, "camera")
        driver.save_screenshot(str(tmp_path / "page_before.png"))
        # where L2's body is in the panel's picture: the server's panel, made here the same way
        import pyvista as pv

        from spinevtk.viewer import Scene

        here = Scene(image, pv.Plotter(off_screen=True, window_size=(64, 64)), mask=levels)
        picture = here.cpr_panel()
        value = next(m[0] for m in picture.marks if m[1] == "L2")
        row = next(m[2] for m in picture.marks if m[0] == value)
        columns = np.nonzero(picture.labels[row] == value)[0]
        first_run = columns[: int(np.argmax(np.diff(np.append(columns, columns[-1] + 2)) > 1)) + 1]
        column = picture.gutter_px + (first_run[0] + first_run[-1]) / 2.0
        natural = driver.execute_script(
            "return [arguments[0].naturalWidth, arguments[0].naturalHeight]", panel
        )
        assert natural == [picture.rgb.shape[1], picture.rgb.shape[0]]
        scale = min(box[2] / natural[0], box[3] / natural[1])  # object-fit: contain, centred, at the top
        x = (box[2] - natural[0] * scale) / 2 + (column + 0.5) * scale - box[2] / 2
        y = (row + 0.5) * scale - box[3] / 2
        ActionChains(driver).move_to_element_with_offset(panel, round(x), round(y)).click().perform()
        text = web.wait_for(
            lambda: (t := driver.find_element(By.ID, "cpr-pick").text).startswith("L2") and t, 30, "L2 picked"
        )
        centroid = np.asarray(levels.centroids["L2"])
        moved = web.wait_for(
            lambda: (c := web.state_value(driver, "camera")) != camera and c, 20, "the camera moved"
        )
        assert np.linalg.norm(np.asarray(moved["focal_point"]) - centroid) < 2.0, (text, moved)
        slices = [web.state_value(driver, f"slice_{a}") for a in "xyz"]
        assert np.allclose(slices, centroid, atol=1e-3)
        after = web.wait_for_still_frame(driver)
        assert after.shape == before.shape
        keep = _outside_axes(after.shape[1::-1])
        assert _psnr(after, before, keep) < 30  # the 3D view moved: another frame
        driver.save_screenshot(str(tmp_path / "page_after.png"))
        shot = os.environ.get("SPINEVTK_CPR_PAGE_SCREENSHOT")
        if shot:  # the README's picture of the page
            driver.save_screenshot(shot)


_RECT = "const r = arguments[0].getBoundingClientRect(); return [r.left, r.top, r.width, r.height]"
_VIEW_RECT = (
    "const i = Array.from(document.querySelectorAll('img')).find(i => i.src.startsWith('blob:'));"
    " const r = i.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]"
)
