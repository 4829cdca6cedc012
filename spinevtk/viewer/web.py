"""The web front end: the scene rendered here by VTK and streamed to a browser page (trame's
remote rendering), with the desktop's controls as page widgets. The same page embeds in a
Jupyter cell.

spinevtk's modes are shaders that vtk.js cannot run, so nothing is rendered in the browser:
every frame is a JPEG from the server's render window. Needs the ``web`` extra (trame,
trame-vtk, trame-vuetify).
"""

from __future__ import annotations

import contextlib
import itertools

import numpy as np

from ..errors import ParameterError
from ..render import modes
from ..transfer import TransferFunction, transfer_presets
from .access import TOKEN_PARAM, guard, make_token, needs_token
from .cpr_link import CPR_VIEWS, cpr_view_label
from .histogram import _histogram
from .scene import VIEWS, Scene, describe_voxel
from .sources import load_image, window_title
from .web_frames import FrameReuse, InBetweenQuality, warm_up
from .web_page import _mode_parameter_names, _mode_parameters, _param_key, build_page
from .web_serving import LOCAL_HOST, _argv_of_our_own, _check_port, _trame, _warn_if_exposed, free_port

__all__ = ["WebViewer", "serve", "LOCAL_HOST", "DEFAULT_PORT", "INTERACTIVE_RATIO", "STILL_AFTER_S"]

DEFAULT_PORT = 8080
# the moving frame's size against the still one's: with the scene's own level of detail this
# keeps dragging above 15 frames a second at 800 x 800 on llvmpipe (benchmarks/bench_web.py)
INTERACTIVE_RATIO = 0.5
STILL_AFTER_S = 0.01  # after a change's quick frame, the still one (the quick frame goes out first)
# the frame rate the served scene's moving renders are held to: on the page a frame also costs its
# JPEG, the websocket and the browser's decoding (on the same 2 cores here: 20-25 ms a frame), so
# 30 renders a second give the page 20 frames (benchmarks/bench_web.py)
SERVED_RENDER_FPS = 30.0
_AXES = {"L-R (x)": 0, "P-A (y)": 1, "I-S (z)": 2}
_names = itertools.count()


class WebViewer:
    """A trame app over a :class:`~spinevtk.viewer.scene.Scene`: the picture rendered by VTK
    here, streamed as JPEG frames; controls for mode, preset, the mode's parameters (from the
    plugin's parameter list), clip plane, crop box, slices, named views, the segmentation, the
    light and the transfer function's opacity points over the histogram.

    Parameters
    ----------
    scene : Scene
        What to show; its plotter should be off-screen (``spinevtk.viewer.Viewer(...,
        off_screen=True)`` or a ``Scene`` on ``pyvista.Plotter(off_screen=True)``).
    interactive_ratio : float
        Size of the moving frames against the still ones (0.1..1).
    """

    def __init__(self, scene: Scene, interactive_ratio: float = INTERACTIVE_RATIO):
        if not 0.1 <= float(interactive_ratio) <= 1.0:
            raise ParameterError(f"interactive_ratio must lie in [0.1, 1], got {interactive_ratio!r}")
        get_server, self._layout_class, self._html, self._v, self._vtk = _trame()
        self.scene = scene
        self.server = get_server(f"spinevtk_{next(_names)}", client_type="vue3")
        self.state, self.ctrl = self.server.state, self.server.controller
        self.interactive_ratio = float(interactive_ratio)
        self._histogram = _histogram(scene)
        self._warming = False
        self._still_pending = False  # a still frame is to follow a quick one
        self._frames_drawn = 0
        self.frames: FrameReuse | None = None  # set once the page's view exists
        self._attach_interactor()
        self._init_state()
        self._bind_state()
        self.layout = self._build_ui()
        self.frames = _frame_reuse(self.server, scene.plotter.ren_win)

    # ------------------------------------------------------------- the render window
    def _attach_interactor(self) -> None:
        """trame-vtk sends the page's mouse events to the window's interactor (PyVista's, or a
        generic one: no X); the scene's level of detail follows its style's interaction events."""
        from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera
        from vtkmodules.vtkRenderingUI import vtkGenericRenderWindowInteractor

        window = self.scene.plotter.ren_win
        window.SetOffScreenRendering(1)
        interactor = window.GetInteractor()
        if interactor is None:
            interactor = vtkGenericRenderWindowInteractor()
            interactor.SetRenderWindow(window)
            interactor.SetInteractorStyle(vtkInteractorStyleTrackballCamera())
        self.scene.attach_interactor(interactor)  # once per interactor
        self.scene.render_when_still = False  # trame-vtk renders the still frame, at full size
        style = interactor.GetInteractorStyle()
        for event in ("StartInteractionEvent", "EndInteractionEvent"):  # after the scene's LOD switch
            style.AddObserver(event, self._report_interaction, -1.0)
        interactor.EnableRenderOff()  # trame-vtk renders each frame itself: not twice
        if not interactor.GetInitialized():
            interactor.Initialize()  # a disabled interactor drops every mouse event the page sends
        self._interactor = interactor
        self._resized = False  # the page resized the view: its next frame is the fresh one
        self._in_between = InBetweenQuality(
            self.scene, after_frame=lambda: self.frames and self.frames.changed(), refresh=self._refresh_soon
        )
        window.AddObserver("WindowResizeEvent", self._on_resize)
        window.AddObserver("EndEvent", self._after_frame)

    def _on_resize(self, *_) -> None:
        """The page's view changed size (trame sets the window's): the busy sign until the frame
        at the new size is drawn."""
        if self._warming:
            return
        if not self.scene.busy and hasattr(self, "layout"):
            self._resized = True
            self.scene.busy = True
            with self.state:  # sent now, before the frame
                self.state.busy = True
                self.state.status = self.status_text()

    def _after_frame(self, *_) -> None:
        self._frames_drawn += 1
        if self._resized:
            self._resized = False
            self.scene.busy = False
            with self.state:
                self.state.busy = False
                self.state.status = self.status_text()

    def _report_interaction(self, *_) -> None:
        """The camera and the status line (its step and sampling: the moving or the still ones)."""
        with self.state:
            self.state.camera = self._camera()
            self.state.status = self.status_text()

    # ------------------------------------------------------------- state
    def _init_state(self) -> None:
        scene, volume = self.scene, self.scene.volume
        names = modes() if scene.mask is not None else [n for n in modes() if n != "spine_color"]
        bounds = np.asarray(scene.image.bounds, dtype=float).reshape(3, 2)
        s = self.state
        s.modes, s.mode = names, volume.mode.name
        s.presets, s.preset = transfer_presets(), scene.preset or "custom"
        s.views = list(VIEWS)
        s.has_mask = scene.mask is not None
        current = _mode_parameter_names(volume.mode.name)
        for name, parameter in self._parameters().items():
            s[_param_key(name)] = volume.get(name) if name in current else parameter.default
        s.clip_on, s.clip_axes, s.clip_axis = False, list(_AXES), "L-R (x)"
        s.clip_position, s.clip_flip = float(scene.image.center[0]), False
        self._clip_axis = 0
        s.crop_on = False
        for axis, name in enumerate("xyz"):
            s[f"bounds_{name}"] = [float(v) for v in bounds[axis]]
            s[f"crop_{name}"] = [float(bounds[axis, 0]), float(bounds[axis, 1])]
            s[f"slice_{name}"] = float(scene.slice_point[axis])
        for layer in ("slices", "outline", "surface", "volume"):
            s[f"layer_{layer}"] = scene.layer_visible(layer)
        s.light_azimuth, s.light_elevation, s.light_intensity = (
            scene.light[k] for k in ("azimuth", "elevation", "intensity")
        )
        s.value_range = [float(v) for v in volume.scalar_range]
        self._tf_to_state()
        s.camera = self._camera()
        # the CPR panel beside the view: shown from the start where the scene has vertebra levels
        s.has_levels = scene.levels is not None
        s.cpr_on, s.cpr_png, s.cpr_pick = s.has_levels, "", ""
        s.cpr_views = [cpr_view_label(view) for view in CPR_VIEWS]
        s.cpr_view = cpr_view_label(scene.cpr_view)
        if s.cpr_on:
            self._cpr_to_state()
        s.busy = False
        s.trame__title = window_title(scene.image)  # the browser's tab: the series, and spinevtk
        s.status = self.status_text()

    @staticmethod
    def _parameters() -> dict:
        """Every parameter some mode's sliders show: its own, then the common ones it is about
        (what the desktop's ``add_parameter_sliders`` shows for it)."""
        return {p.name: p for name in modes() for p in _mode_parameters(name)}

    def _bind_state(self) -> None:
        s = self.state
        s.change("mode")(self._on_mode)
        s.change("preset")(self._on_preset)
        for name in self._parameters():
            s.change(_param_key(name))(lambda name=name, **kw: self._on_parameter(name, kw[_param_key(name)]))
        s.change("clip_on", "clip_axis", "clip_position", "clip_flip")(self._on_clip)
        s.change("crop_on", "crop_x", "crop_y", "crop_z")(self._on_crop)
        s.change("slice_x", "slice_y", "slice_z")(self._on_slices)
        for layer in ("slices", "outline", "surface", "volume"):
            s.change(f"layer_{layer}")(lambda layer=layer, **kw: self._on_layer(layer, kw[f"layer_{layer}"]))
        s.change("light_azimuth", "light_elevation", "light_intensity")(self._on_light)
        s.change("cpr_on")(self._on_cpr_on)
        s.change("cpr_view")(self._on_cpr_view)

    def _changed(self) -> None:
        """After any change of the scene: the busy sign sent to the page at once (the frame it
        shows is stale), a quick frame at the moving quality, and once that frame is on its way
        the still frame and the status line without the sign. Changes that come while the still
        frame waits share it; without a running server (a script, a test) the still frame is
        drawn at once."""
        self.scene.busy = True
        self.state.busy = True
        self.state.status = self.status_text()
        self.state.flush()  # now, not after the frame: the page shows the sign while it waits
        loop = _running_loop()
        if loop is None or self.scene.moving:  # no server, or the camera moving
            self._draw(quick=False)
            self._drawn_still()
            return
        self._draw(quick=True)
        if not self._still_pending:
            self._still_pending = True
            loop.call_later(STILL_AFTER_S, self._draw_still)

    def _draw(self, quick: bool) -> None:
        if self.frames is not None:
            self.frames.changed()
        if quick:
            self.scene.start_interaction()
        try:
            self.ctrl.view_update()
        finally:
            if quick:
                self.scene.end_interaction()  # the web scene draws no still frame itself
                self._in_between.moving_size = None  # a quick frame is no drag's

    def _draw_still(self) -> None:
        self._still_pending = False
        self._draw(quick=False)
        self._drawn_still(send=True)

    def _drawn_still(self, send: bool = False) -> None:
        """The sign goes; ``send``: now (from a timer: no state change of the page's to carry it)."""
        self.scene.busy = False
        self.state.busy = False
        self.state.status = self.status_text()
        if send:
            self.state.flush()

    def hover(self, x, y) -> None:
        """The mouse at display pixel (x, y) of the view (from the bottom left): the voxel there,
        its value and level, in the status line (as the desktop's status line shows it)."""
        try:
            x, y = int(round(float(x))), int(round(float(y)))
        except (TypeError, ValueError):
            return
        width, height = self.scene.plotter.ren_win.GetSize()
        inside = 0 <= x < width and 0 <= y < height
        hovered = self.scene.readout_at(x, y) if inside else None
        if hovered != self.scene._hovered:
            self.scene._hovered = hovered
            self.state.status = self.status_text()

    def _on_mouse_move(self, position) -> None:
        """The vtk.js interactor's mouse position ({x, y, z}, display pixels from the bottom left)."""
        position = position if isinstance(position, dict) else {}
        if not self.scene.moving:  # not while the camera moves
            self.hover(position.get("x"), position.get("y"))

    def status_text(self) -> str:
        """The scene's status line, and the voxel where the three slices cross (HU, label)."""
        scene = self.scene
        voxel = scene.probe(scene.slice_point)
        if voxel is None:
            return scene.status_text()
        return f"{scene.status_text()}   |   slices at {describe_voxel(voxel, index=False)}"

    def _on_mode(self, mode, **_) -> None:
        if mode != self.scene.volume.mode.name:
            self.scene.set(mode=mode)
            for name in _mode_parameter_names(mode):  # each mode has its own defaults
                self.state[_param_key(name)] = self.scene.volume.get(name)
        self._changed()

    def _on_preset(self, preset, **_) -> None:
        if preset in transfer_presets() and preset != self.scene.preset:
            self.scene.set_preset(preset)
            self._tf_to_state()
        self._changed()

    def _on_parameter(self, name: str, value) -> None:
        if value is None or name not in _mode_parameter_names(self.scene.volume.mode.name):
            return
        if not np.isclose(float(value), self.scene.volume.get(name)):  # not the echo of a mode switch
            self.scene.set(**{name: float(value)})
            self._changed()

    def _on_clip(self, clip_on, clip_axis, clip_position, clip_flip, **_) -> None:
        axis = _AXES.get(clip_axis, 0)
        origin = np.asarray(self.scene.image.center, dtype=float)
        if axis != self._clip_axis:  # another normal: the plane starts through the centre
            self._clip_axis, clip_position = axis, float(origin[axis])
            self.state.clip_position = clip_position
        if clip_on:
            normal = np.eye(3)[axis] * (-1.0 if clip_flip else 1.0)
            origin[axis] = float(clip_position)
            self.scene.set_clip_plane(origin, normal)
        else:
            self.scene.remove_clip_plane()
        self._changed()

    def _on_crop(self, crop_on, crop_x, crop_y, crop_z, **_) -> None:
        bounds = [float(v) for pair in (crop_x, crop_y, crop_z) for v in pair] if crop_on else None
        with contextlib.suppress(ParameterError):  # an empty range while a slider is dragged
            self.scene.set_crop(bounds)
            self._changed()

    def _on_slices(self, slice_x, slice_y, slice_z, **_) -> None:
        point = (float(slice_x), float(slice_y), float(slice_z))
        if np.allclose(point, self.scene.slice_point):  # the echo of a click on the CPR panel
            return
        self.scene.move_slices(point)
        if self.state.cpr_on:
            self._cpr_to_state()  # the focus line follows the slices
        self._changed()

    # ------------------------------------------------------------- the CPR panel
    def _on_cpr_on(self, cpr_on, **_) -> None:
        if cpr_on and self.state.has_levels:
            self._cpr_to_state()  # made when first shown; its line where the slices are now

    def _on_cpr_view(self, cpr_view, **_) -> None:
        views = {cpr_view_label(view): view for view in CPR_VIEWS}
        if cpr_view not in views or views[cpr_view] == self.scene.cpr_view:
            return
        self.scene.cpr_view = views[cpr_view]
        if self.state.cpr_on and self.state.has_levels:
            self._cpr_to_state()

    def _cpr_to_state(self) -> None:
        """The panel's picture (made here, PNG), with a line where the slices cross the column."""
        import base64

        from ..render.cpr import png_bytes

        panel = self.scene.cpr_panel()
        _, row = self.scene.cpr_focus_pixel()
        self.state.cpr_png = "data:image/png;base64," + base64.b64encode(png_bytes(panel.marked(row))).decode(
            "ascii"
        )

    def click_cpr_panel(self, x_px, y_px, shown_width_px, shown_height_px) -> dict | None:
        """A click on the CPR panel at (x, y) pixels from its top left, on an element of
        ``shown_width_px`` x ``shown_height_px`` that shows the whole picture, its pixels square,
        centred across and at the top (CSS ``object-fit: contain; object-position: center top``);
        a click beside the picture is ignored. The scene centres the camera and the slices
        on the level under it (:meth:`~spinevtk.viewer.scene.Scene.click_cpr`), and a new frame.
        Returns the scene's dict (None for a click the page could not place)."""
        try:
            x, y, w, h = (float(v) for v in (x_px, y_px, shown_width_px, shown_height_px))
        except (TypeError, ValueError):
            return None
        if not (w > 0 and h > 0 and self.scene.levels is not None):
            return None
        rows, columns = self.scene.cpr_panel().rgb.shape[:2]
        scale = min(w / columns, h / rows)  # shown pixels per picture pixel
        column, row = (x - (w - columns * scale) / 2.0) / scale, y / scale
        if not (0.0 <= column < columns and 0.0 <= row < rows):
            return None
        picked = self.scene.click_cpr(pixel=(column, row))
        point = self.scene.slice_point
        for axis, name in enumerate("xyz"):
            self.state[f"slice_{name}"] = float(point[axis])
        where = ", ".join(f"{v:.1f}" for v in point)
        self.state.cpr_pick = f"{picked['level'] or 'point'} at ({where}) mm"
        self.state.camera = self._camera()
        self._cpr_to_state()
        self._changed()
        return picked

    def _on_layer(self, layer: str, visible) -> None:
        if layer in self.scene.actors and bool(visible) != self.scene.layer_visible(layer):
            self.scene.show_layer(layer, bool(visible))
            self._changed()

    def _on_light(self, light_azimuth, light_elevation, light_intensity, **_) -> None:
        self.scene.set_light(float(light_azimuth), float(light_elevation), float(light_intensity))
        self._changed()

    def set_view(self, name: str) -> None:
        """A named view in patient terms (see :data:`~spinevtk.viewer.scene.VIEWS`)."""
        self.scene.set_view(name)
        self.state.camera = self._camera()
        self._changed()

    def _camera(self) -> dict:
        camera = self.scene.plotter.renderer.GetActiveCamera()
        return {
            "position": list(camera.GetPosition()),
            "focal_point": list(camera.GetFocalPoint()),
            "view_up": list(camera.GetViewUp()),
        }

    # ------------------------------------------------------------- transfer function
    def _tf_to_state(self) -> None:
        tf = self.scene.volume.transfer_function.in_units(self.scene.volume.scalar_range)
        self.state.tf_points = [{"hu": float(p.x), "opacity": float(p.opacity)} for p in tf.points]
        self.state.tf_plot = self._histogram.plot(tf)

    def _tf_in_hu(self) -> TransferFunction:
        return self.scene.volume.transfer_function.in_units(self.scene.volume.scalar_range).copy()

    def set_opacity_point(self, index: int, hu=None, opacity=None) -> None:
        """Move one point of the transfer function (HU, opacity 0..1); its colour stays."""
        tf = self._tf_in_hu()
        tf.move_point(int(index), x=hu, opacity=opacity)
        self._set_tf(tf)

    def add_opacity_point(self) -> None:
        """A new point in the middle of the widest gap, on the curve as it is."""
        tf = self._tf_in_hu()
        xs = np.array([p.x for p in tf.points])
        gap = int(np.argmax(np.diff(xs)))
        tf.add_point(float((xs[gap] + xs[gap + 1]) / 2))
        self._set_tf(tf)

    def remove_opacity_point(self, index: int) -> None:
        tf = self._tf_in_hu()
        tf.remove_point(int(index))
        self._set_tf(tf)

    def _set_tf(self, tf: TransferFunction) -> None:
        self.scene.set_transfer_function(tf)
        self.state.preset = "custom"
        self._tf_to_state()
        self._changed()

    def _on_tf_point(self, index, field, value) -> None:
        try:
            self.set_opacity_point(int(index), **{field: float(value)})
        except ParameterError:
            self._tf_to_state()  # the page shows the function as it stays

    # ------------------------------------------------------------- the page
    def _build_ui(self):
        return build_page(self)

    # ------------------------------------------------------------- running
    def warm_up(self) -> None:
        """One small frame now (shaders compiled, the volume uploaded), so that the page's first
        frame does not wait for them, and that first frame drawn quickly (a still one follows);
        :meth:`start` and :meth:`show_in_notebook` call it."""
        self._warming = True
        try:
            warm_up(self.scene)
        finally:
            self._warming = False
        self._in_between.first_frame_pending = True

    def _refresh_soon(self, wait_s: float = 0.5) -> None:
        """The still frame after a quick one, unless the page has asked for a frame by then (it
        asks at its own size within a fraction of a second of its first frame)."""
        loop = _running_loop()
        if loop is None:  # no server running: nobody to send it to
            return
        drawn = self._frames_drawn

        def refresh():
            if self._frames_drawn == drawn:
                self.ctrl.view_update()

        loop.call_later(wait_s, refresh)

    def start(self, port: int = DEFAULT_PORT, host: str = LOCAL_HOST, token: str | None = None, **kwargs):
        """Serve the page (blocking); ``port=0`` takes a free one.

        On 127.0.0.1 the page is open to this machine's users. Anywhere else, or with ``token``
        given, every HTTP request and websocket must carry the token (a random one by default):
        the printed URL holds it (``?token=...``), requests without it get 401 (403 for a wrong
        one). See :mod:`spinevtk.viewer.access`."""
        if token is None and needs_token(host):
            token = make_token()
        if token is not None:
            self.ctrl.on_server_bind.add(lambda wslink_server, **_: guard(wslink_server, token))
        _warn_if_exposed(host, token is not None)
        query = f"?{TOKEN_PARAM}={token}" if token is not None else ""
        self.warm_up()
        self.server.controller.on_server_ready.add(
            lambda **_: print(f"spinevtk serve: http://{host}:{self.server.port}/{query}", flush=True)
        )
        with _argv_of_our_own():
            return self.server.start(
                port=port, host=host, open_browser=False, show_connection_info=False, timeout=0, **kwargs
            )

    def show_in_notebook(self, height: int = 700):
        """The page in the output cell, served from the kernel on 127.0.0.1 (a free port).

        The server runs as a task on the kernel's event loop, so the cell returns at once and
        the page connects when the cell is done. Returns this WebViewer (:attr:`url`,
        :meth:`stop`)."""
        from IPython.display import IFrame, display

        port = free_port()
        self.warm_up()
        with _argv_of_our_own():
            self.server.start(
                exec_mode="task",
                port=port,
                host=LOCAL_HOST,
                open_browser=False,
                show_connection_info=False,
                disable_logging=True,
                timeout=0,
            )
        self._port = port
        display(IFrame(self.url, width="100%", height=int(height)))
        return self

    @property
    def url(self) -> str:
        """Where the page is (once started)."""
        return f"http://{LOCAL_HOST}:{getattr(self, '_port', None) or self.server.port}/"

    async def stop(self) -> None:
        await self.server.stop()


def _running_loop():
    """The server's event loop, where one runs (None in a script or a test)."""
    import asyncio

    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None


def _frame_reuse(server, window) -> FrameReuse | None:
    """The frame reuse over trame-vtk's application for this server (None where this trame-vtk
    keeps it elsewhere: every ask is then drawn, as trame-vtk does)."""
    try:
        from trame_vtk.modules.vtk import get_helper
    except ImportError:
        return None
    app = getattr(get_helper(server), "_vtk_core", None)
    if app is None or not hasattr(app, "StillRenderToBuffer"):
        return None
    return FrameReuse(app, window)


def serve(
    path_or_image=None,
    *,
    port: int = DEFAULT_PORT,
    host: str = LOCAL_HOST,
    series=None,
    study=None,
    connection=None,
    state=None,
    window_size=(800, 800),
    token=None,
    levels=False,
    **options,
) -> None:
    """Serve the web viewer of any source the readers take (a DICOM folder or file, a NIfTI,
    NRRD or MetaImage file, a DICOMweb URL with ``study`` and ``connection``: see
    :func:`~spinevtk.viewer.load_image`), an ImageData or (None) the built-in phantom.

    Blocks until interrupted. ``host`` is 127.0.0.1 unless told otherwise; anywhere else (or
    with ``token`` given) the page needs a token, made at random unless given, which the printed
    URL carries (:meth:`WebViewer.start`). ``state`` is a saved session; ``options`` go to the
    scene (``mode``, ``tf``, ...; a segmentation of the image is the default ``mask``). With
    ``levels`` the vertebrae are named (:func:`spinevtk.label_vertebrae`) and the page shows the
    straightened spine beside the view, linked to it.
    """
    import pyvista as pv

    from ..render.look import default_look
    from ..segment import segment_spine

    _trame()  # a missing extra, a taken port: said before the volume is read
    _check_port(host, port)
    image = load_image(path_or_image, series=series, study=study, connection=connection)
    if options.get("mode") is None:  # the segmentation made here is the surface layer: phong
        options["mode"] = default_look(None, options.get("mask")).mode
    if levels and options.get("mask") is None:
        from ..segment import label_vertebrae

        options["mask"] = label_vertebrae(image)
    options.setdefault("mask", segment_spine(image).mask)
    options.setdefault("interactive_fps", SERVED_RENDER_FPS)
    plotter = pv.Plotter(off_screen=True, window_size=tuple(window_size))
    scene = Scene(image, plotter, **options)
    if state is not None:
        scene.apply_state(state)
    WebViewer(scene).start(port=port, host=host, token=token)
