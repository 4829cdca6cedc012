"""One scene, one look in every front end (issue 28): render_png, the desktop viewer (what
``spinevtk render`` draws) and the web page's frame draw the same picture with their defaults,
and a session saved in the desktop viewer opens identically in ``spinevtk render`` and on the web
page. Compared outside the viewers' orientation marker (their lower left corner), with the
outline layer off: render_png draws neither."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from matplotlib.image import imread

import spinevtk as sv
from spinevtk.bench.render import psnr
from spinevtk.cli import main
from spinevtk.render import look
from spinevtk.viewer import Scene, Viewer

SIZE = (240, 240)
PSNR_DB = 40.0


def _outside_axes(size=SIZE) -> np.ndarray:
    keep = np.ones(size[::-1], bool)
    keep[int(0.75 * size[1]) :, : int(0.25 * size[0])] = False
    return keep


def _psnr(a, b) -> float:
    keep = _outside_axes((a.shape[1], a.shape[0]))
    return psnr(np.asarray(a, float)[keep], np.asarray(b, float)[keep])


@pytest.fixture(scope="module")
def phantom():
    image, _ = sv.data.spine_phantom(shape=(30, 160, 160), seed=0)
    return image, sv.segment_spine(image).mask


def _web_frame(image, mask, state=None, size=SIZE):
    """What the web page is sent: the server's scene, rendered (before the JPEG)."""
    pytest.importorskip("trame")
    from spinevtk.viewer.web import WebViewer

    scene = Scene(image, pv.Plotter(off_screen=True, window_size=size), mask=mask)
    if state is not None:
        scene.apply_state(state)  # as serve(state=...) does, before the page is made
    else:
        scene.show_layer("outline", False)
    web = WebViewer(scene)
    try:
        return scene.pixels(), web.state.mode, web.state.preset
    finally:
        scene.plotter.close()


@pytest.mark.parametrize("given_mask", [False, True], ids=["no mask", "mask"])
def test_render_png_the_desktop_viewer_and_the_web_page_draw_one_picture(phantom, given_mask, monkeypatch):
    image, segmentation = phantom
    mask = segmentation if given_mask else None
    reference = sv.render_png(image, None, size=SIZE, mask=mask)
    viewer = Viewer(image, mask=mask, off_screen=True, window_size=SIZE)
    viewer.show_layer("outline", False)
    desktop = viewer.pixels()
    viewer.plotter.close()
    web, web_mode, web_preset = _web_frame(image, mask)
    expected_mode = "spine_color" if given_mask else "phong"
    assert viewer.volume.mode.name == web_mode == expected_mode and web_preset == "ct-bone"
    assert (reference.max(axis=2) > 20).mean() > 0.05  # a picture, not a black frame
    print(
        f"measured: one look ({expected_mode}): desktop {_psnr(desktop, reference):.1f} dB, "
        f"web {_psnr(web, reference):.1f} dB from render_png"
    )
    assert _psnr(desktop, reference) >= PSNR_DB
    assert _psnr(web, reference) >= PSNR_DB
    if not given_mask:  # the shared lighting is what makes them agree: a headlight, as before, does not
        monkeypatch.setattr(look, "DEFAULT_LIGHTING", "headlight")
        assert _psnr(sv.render_png(image, None, size=SIZE), reference) < PSNR_DB - 5


def test_a_session_saved_in_the_desktop_viewer_opens_identically_in_render_and_the_web_page(
    phantom, tmp_path
):
    image, mask = phantom
    viewer = Viewer(image, mask=mask, off_screen=True, window_size=SIZE)
    viewer.set(mode="toon", levels=3)
    viewer.set_preset("ct-soft-tissue")
    viewer.set_view("left", zoom=1.3)
    viewer.set_light(azimuth=30.0, elevation=15.0, intensity=1.2)
    viewer.show_layer("outline", False)
    session = tmp_path / "session.json"
    viewer.save_state(session)
    desktop = viewer.pixels()
    viewer.plotter.close()
    # spinevtk render: the same volume from a file, its own segmentation, the session's size
    source = sv.write_image(image, tmp_path / "ct.mha")
    picture = tmp_path / "render.png"
    assert main(["render", str(source), "-o", str(picture), "--state", str(session)]) == 0
    rendered = imread(picture)[..., :3] * 255.0
    web, web_mode, web_preset = _web_frame(image, mask, state=str(session))
    assert web_mode == "toon" and web_preset == "ct-soft-tissue"  # the page names the session's preset
    print(
        f"measured: a saved session: spinevtk render {_psnr(rendered, desktop):.1f} dB, "
        f"web {_psnr(web, desktop):.1f} dB from the desktop viewer"
    )
    assert rendered.shape == desktop.shape
    assert _psnr(rendered, desktop) >= PSNR_DB
    assert _psnr(web, desktop) >= PSNR_DB
    # and the session is not the default picture
    assert _psnr(desktop, sv.render_png(image, None, size=SIZE)) < 25
