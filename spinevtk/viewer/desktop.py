"""The desktop front end: the scene in a PyVista window, with keys, widgets, sliders generated
from the mode plugin's parameters, the transfer-function editor, a status line and help.

Everything is reachable from a script (the tests drive it off-screen): widgets only call the
scene's methods.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pyvista as pv

from ..render import COMMON_PARAMETERS
from .detail import INTERACTIVE_FPS
from .editor import TransferFunctionEditor
from .layout import DEFAULT_WINDOW, viewer_layout, window_size_for_screen
from .scene import VIEWS, Scene, describe_voxel
from .sources import load_image, window_title

__all__ = ["Viewer", "view", "KEYS", "help_text", "window_title"]

# keys the viewer binds (PyVista keeps its own: q quit, r reset camera, v isometric, ...)
KEYS = {
    "m": "next rendering mode",
    "k": "clip plane on/off",
    "x": "crop box on/off",
    "n": "slices on/off",
    "o": "outline on/off",
    "g": "segmentation surface on/off",
    "u": "volume on/off (slices alone)",
    "h": "help on/off: this list of keys (also ?)",
    "i": "readout on/off: fps, memory, and the voxel under the mouse (patient mm, index, HU)",
    "t": "next transfer-function preset",
    "L": "magic lens on/off (edge mode inside)",
    "P": "screenshot (spinevtk-<time>.png)",
    "c": "CPR panel on/off: the straightened spine beside the 3D view; click a level to centre on it",
    "V": "CPR panel's next view: sagittal, coronal; each thin, MIP and average slab",
    "1": "anterior view",
    "2": "posterior view",
    "3": "left view",
    "4": "right view",
    "5": "superior view",
    "6": "inferior view",
}
_VIEW_KEYS = dict(zip("123456", VIEWS))


class Viewer(Scene):
    """A volume, its segmentation surface, three slices and an outline in one plotter.

    Parameters
    ----------
    image : pyvista.ImageData
        HU volume, e.g. from :func:`spinevtk.read_dicom`.
    plotter : pyvista.Plotter, optional
        Draw into an existing plotter (a new one otherwise).
    mask : pyvista.ImageData, optional
        A segmentation; gives the "surface" layer and the modes that colour it.
    tf, mode, skip, **params
        As for :class:`spinevtk.SpineVolume`; without ``tf`` and ``mode`` the default look, as for
        :class:`~spinevtk.viewer.Scene`.
    view : str
        Initial named view (see :data:`spinevtk.render.VIEWS`).
    interactive_quality : dict
        Parameters used while the mouse moves (level of detail); the still frame uses the
        others. Default: step 3 voxels, image sample distance 4 to start from.
    interactive_fps : float or None
        The frame rate the moving frames are held to (the sample distance follows the frame
        time; :mod:`spinevtk.viewer.detail`); None keeps ``interactive_quality``.
    window_size, off_screen
        For a new plotter. Without ``window_size``: 80% of the screen when one is known, else
        1024 x 768. The window's title names the series.
    """

    def __init__(
        self,
        image,
        plotter=None,
        *,
        mask=None,
        tf=None,
        mode=None,
        skip="auto",
        view="anterior",
        interactive_quality=None,
        interactive_fps=INTERACTIVE_FPS,
        window_size=None,
        off_screen=None,
        **params,
    ):
        if plotter is None:
            size = tuple(window_size) if window_size is not None else _default_window_size(off_screen)
            plotter = pv.Plotter(window_size=size, off_screen=off_screen, title=window_title(image))
        self._sliders: list = []  # the widgets in the side column, top to bottom
        self._panel = None  # the side column's renderer
        self._status = None  # (renderer, text actor) of the status line
        self._cpr_renderer = None  # the CPR panel's renderer, once shown
        self._cpr_shown = False
        self._cpr_press_tag = None
        self._help = None
        self._readout = None
        self.editor = None
        self._editor_in_layout = False
        self.layout = viewer_layout(*plotter.ren_win.GetSize())
        self._layout_size = None
        self._interactor = None  # PyVista's, where the window has one (not off-screen)
        self._resize_timer = None  # the one-shot timer that ends a resize's quick frames
        super().__init__(
            image,
            plotter,
            mask=mask,
            tf=tf,
            mode=mode,
            skip=skip,
            view=view,
            interactive_quality=interactive_quality,
            interactive_fps=interactive_fps,
            **params,
        )
        self._bind()
        self.plotter.ren_win.AddObserver("StartEvent", self._before_window_render)

    def add_slice_widget(self):
        """A point widget that moves the three slices."""
        return self.plotter.add_sphere_widget(
            self.move_slices,
            center=self.image.center,
            radius=0.02 * max(np.ptp(np.reshape(self.image.bounds, (3, 2)), axis=1)),
            color="white",
        )

    def add_clip_plane_widget(self):
        """An interactive plane widget that drives :meth:`set_clip_plane`."""
        origin, normal = self.clip_plane or (self.image.center, (1.0, 0.0, 0.0))
        return self.plotter.add_plane_widget(
            lambda n, o: self.set_clip_plane(o, n),
            normal=normal,
            origin=origin,
            bounds=self.image.bounds,
            color="yellow",
        )

    def add_crop_widget(self):
        """An interactive box widget that drives :meth:`set_crop`."""
        return self.plotter.add_box_widget(
            lambda box: self.set_crop(box.bounds),
            bounds=self.image.bounds,
            rotation_enabled=False,
            color="yellow",
        )

    def add_parameter_sliders(self) -> list:
        """One slider per parameter of the current mode (its own, then the common ones it is about,
        such as the edge mode's edge weight), from the plugin's own specification."""
        mode = self.volume.mode
        controlled = tuple(p for p in COMMON_PARAMETERS if p.name in mode.controls)
        sliders = []
        for parameter in mode.parameters + controlled:
            sliders.append(
                self._add_slider(
                    lambda value, name=parameter.name: self.set(**{name: value}),
                    (parameter.minimum, parameter.maximum),
                    self.volume.get(parameter.name),
                    parameter.name,
                )
            )
        return sliders

    def _add_slider(self, callback, span, value, title):
        """A slider in the side column (its own renderer: nothing of it is drawn over the scene)."""
        widget = self.plotter.add_slider_widget(callback, span, value=value, title=title, style="modern")
        if self._panel is None:
            # VTK's 2D sliders draw in display pixels counted from their renderer's corner, so they
            # live in a renderer over the whole window (a top layer, nothing else in it), placed in
            # the column; under them, the column's own background renderer.
            from vtkmodules.vtkRenderingCore import vtkRenderer

            self._panel, self._sliders_layer = vtkRenderer(), vtkRenderer()
            self._panel.SetBackground(0.12, 0.12, 0.14)
            window = self.plotter.ren_win
            window.SetNumberOfLayers(max(3, window.GetNumberOfLayers()))
            self._sliders_layer.SetLayer(2)
            self._sliders_layer.SetViewport(0.0, 0.0, 1.0, 1.0)
            for renderer in (self._panel, self._sliders_layer):
                renderer.InteractiveOff()
                window.AddRenderer(renderer)
        widget.Off()
        widget.SetDefaultRenderer(self._sliders_layer)
        widget.SetCurrentRenderer(self._sliders_layer)
        widget.On()
        self._sliders.append(widget)
        self.apply_layout()
        return widget

    # ------------------------------------------------------------- layout, status line, help
    def apply_layout(self) -> dict:
        """Put the 3D view, the editor strip, the slider column and the status line where
        :func:`spinevtk.viewer.layout.viewer_layout` says for the window's size now (done again on every
        render after a resize). Returns the layout."""
        width, height = self.plotter.ren_win.GetSize()
        layout = viewer_layout(
            width,
            height,
            sliders=len(self._sliders),
            editor=self._editor_in_layout,
            status=self._status is not None,
            cpr=self._cpr_shown,
            cpr_aspect=self._cpr_aspect(),
        )
        self.layout, self._layout_size = layout, (width, height)
        scene = layout["scene"]
        self.plotter.renderer.SetViewport(*scene)
        axes = getattr(self.plotter.renderer, "axes_widget", None)
        if axes is not None:  # the orientation marker: the scene's lower left corner
            side = 0.2 * min((scene[2] - scene[0]) * width, (scene[3] - scene[1]) * height)
            axes.SetViewport(scene[0], scene[1], scene[0] + side / width, scene[1] + side / height)
        if self._editor_in_layout:
            self.editor.renderer.SetViewport(*layout["editor"])
        if self._status is not None:
            renderer, text = self._status
            renderer.SetViewport(*layout["status"])
            text.GetTextProperty().SetFontSize(max(8, int(0.6 * layout["status"][3] * height)))
            text.SetPosition(6, max(1, int(0.2 * layout["status"][3] * height)))
        if self._cpr_shown:
            self._cpr_renderer.SetViewport(*layout["cpr"])
            self._fit_cpr_camera(layout["cpr"], width, height)
        if self._panel is not None:
            self._panel.SetViewport(*layout["column"])
            for widget, (a, b) in zip(self._sliders, layout["sliders"]):
                rep = widget.GetRepresentation()
                rep.GetPoint1Coordinate().SetValue(*a)
                rep.GetPoint2Coordinate().SetValue(*b)
                rep.SetTitleHeight(layout["text_height"])
                rep.SetLabelHeight(layout["text_height"])
                rep.SetTubeWidth(layout["tube_width"])
                rep.SetSliderWidth(layout["handle_width"])
                rep.SetEndCapWidth(layout["handle_width"])
                rep.Modified()
                rep.BuildRepresentation()
        return layout

    def _before_window_render(self, *_) -> None:
        if tuple(self.plotter.ren_win.GetSize()) != self._layout_size and (
            self._sliders or self._editor_in_layout or self._status is not None or self._cpr_shown
        ):
            resized = self._layout_size is not None
            self.apply_layout()  # the window was resized: the same layout at the new size
            if resized:
                self._resizing()
        if self._status is not None:
            self._status[1].SetInput(self.status_text())
        if self._cpr_shown:  # the slices may have moved (a click, the slice widget, a session)
            self._mark_cpr_focus()

    # ------------------------------------------------------------- the CPR panel
    def show_cpr_panel(self, visible: bool = True) -> bool:
        """The straightened spine (its mid-sagittal plane, the level names beside it) in a
        viewport of its own right of the 3D view (:func:`~spinevtk.viewer.layout.viewer_layout`'s
        ``"cpr"``); a click on it centres the 3D view and the slices on the level under it
        (:meth:`click_cpr_panel`). Made when first shown; needs ``mask=`` vertebra levels.
        Returns whether it is shown."""
        if visible and self._cpr_renderer is None:
            from vtkmodules.vtkRenderingCore import vtkImageActor, vtkRenderer

            actor = vtkImageActor()
            actor.InterpolateOn()
            renderer = vtkRenderer()
            renderer.SetBackground(0.0, 0.0, 0.0)
            renderer.InteractiveOff()  # the 3D view's camera style never turns it
            renderer.AddViewProp(actor)
            renderer.GetActiveCamera().ParallelProjectionOn()
            self._cpr_renderer, self._cpr_actor = renderer, actor
            self._cpr_focus = self._cpr_focus_line(renderer)
            self.plotter.ren_win.AddRenderer(renderer)
            self._show_cpr_picture()
        if self._cpr_renderer is not None:
            self._cpr_renderer.SetDraw(bool(visible))
        self._cpr_shown = bool(visible) and self._cpr_renderer is not None
        self.apply_layout()
        return self._cpr_shown

    def toggle_cpr_panel(self) -> bool:
        """Show or hide the CPR panel (key ``c``); returns whether it is shown."""
        return self.show_cpr_panel(not self._cpr_shown)

    def _cpr_view_changed(self) -> None:
        """A new view of the panel (key ``V``, :attr:`cpr_view`, a session) shown at once where the
        panel is."""
        if self._cpr_renderer is not None:
            self._show_cpr_picture()
            self.apply_layout()  # a coronal picture is wider

    def _show_cpr_picture(self) -> None:
        """The panel's picture of the current view into its image actor, the focus line across it."""
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkCommonDataModel import vtkImageData

        panel = self.cpr_panel()
        height, width = panel.rgb.shape[:2]
        picture = vtkImageData()
        picture.SetDimensions(width, height, 1)
        flat = np.ascontiguousarray(panel.rgb[::-1]).reshape(-1, 3)  # VTK's rows run bottom up
        picture.GetPointData().SetScalars(numpy_to_vtk(flat, deep=True))
        self._cpr_actor.GetMapper().SetInputData(picture)
        self._cpr_actor.Update()
        self._cpr_focus.SetPoint1(panel.gutter_px, 0.0, 1.0)
        self._cpr_focus.SetPoint2(width - 1.0, 0.0, 1.0)
        self._mark_cpr_focus()

    @property
    def cpr_panel_shown(self) -> bool:
        return self._cpr_shown

    def click_cpr_panel(self, x: float, y: float) -> dict | None:
        """A click at display pixel (x, y) (from the window's bottom left): where it lands on the
        CPR panel's picture, :meth:`~spinevtk.viewer.scene.Scene.click_cpr` (the camera and the
        slices move to the level under it) and a new frame. Returns its dict, or None off the
        panel's picture."""
        if not self._cpr_shown or not self._cpr_renderer.IsInViewport(int(x), int(y)):
            return None
        renderer = self._cpr_renderer
        renderer.SetDisplayPoint(float(x), float(y), 0.0)
        renderer.DisplayToWorld()
        wx, wy, _, w = renderer.GetWorldPoint()
        height, width = self.cpr_panel().rgb.shape[:2]
        column, row = wx / (w or 1.0), (height - 1) - wy / (w or 1.0)
        if not (-0.5 <= column <= width - 0.5 and -0.5 <= row <= height - 0.5):
            return None
        picked = self.click_cpr(pixel=(column, row))
        self.plotter.render()
        return picked

    def _cpr_focus_line(self, renderer):
        """The line across the panel's plane where the slices cross the column (placed by
        :meth:`_show_cpr_picture`)."""
        from vtkmodules.vtkFiltersSources import vtkLineSource
        from vtkmodules.vtkRenderingCore import vtkActor, vtkPolyDataMapper

        line = vtkLineSource()
        mapper = vtkPolyDataMapper()
        mapper.SetInputConnection(line.GetOutputPort())
        actor = vtkActor()
        actor.SetMapper(mapper)
        actor.GetProperty().SetColor(1.0, 0.86, 0.0)
        actor.GetProperty().SetLineWidth(2.0)
        actor.GetProperty().LightingOff()
        renderer.AddActor(actor)
        return line

    def _mark_cpr_focus(self) -> None:
        height = self.cpr_panel().rgb.shape[0]
        _, row = self.cpr_focus_pixel()
        for point, setter in (
            (self._cpr_focus.GetPoint1(), self._cpr_focus.SetPoint1),
            (self._cpr_focus.GetPoint2(), self._cpr_focus.SetPoint2),
        ):
            setter(point[0], height - 1 - row, 1.0)

    def cpr_display_point(self, column: float, row: float) -> tuple:
        """The display pixel (x, y, from the window's bottom left) showing the panel picture's
        (column, row) (rows from the top): where a click lands on it."""
        height = self.cpr_panel().rgb.shape[0]
        renderer = self._cpr_renderer
        renderer.SetWorldPoint(float(column), float(height - 1 - row), 0.0, 1.0)
        renderer.WorldToDisplay()
        x, y, _ = renderer.GetDisplayPoint()
        return x, y

    def _cpr_aspect(self) -> float:
        if not self._cpr_shown:
            return 0.45
        height, width = self.cpr_panel().rgb.shape[:2]
        return width / height

    def _fit_cpr_camera(self, viewport, width: int, height: int) -> None:
        """The whole picture in the panel's viewport, centred, pixels square."""
        rows, columns = self.cpr_panel().rgb.shape[:2]
        room_w = max((viewport[2] - viewport[0]) * width, 1.0)
        room_h = max((viewport[3] - viewport[1]) * height, 1.0)
        camera = self._cpr_renderer.GetActiveCamera()
        centre = ((columns - 1) / 2.0, (rows - 1) / 2.0)
        camera.SetFocalPoint(*centre, 0.0)
        camera.SetPosition(*centre, 1000.0)
        camera.SetViewUp(0.0, 1.0, 0.0)
        camera.SetParallelScale(max(rows / 2.0, columns / 2.0 * room_h / room_w))
        self._cpr_renderer.ResetCameraClippingRange()

    def _cpr_press(self, interactor, event) -> None:
        """A left click on the CPR panel goes to it (and not to the 3D view's camera style)."""
        x, y = interactor.GetEventPosition()
        if self.click_cpr_panel(x, y) is not None and self._cpr_press_tag is not None:
            interactor.GetCommand(self._cpr_press_tag).SetAbortFlag(1)

    def on_screen(self) -> bool:
        """A window on a display, with a running interactor (not off-screen)."""
        return (
            not self.plotter.off_screen
            and self._interactor is not None
            and bool(self._interactor.GetInitialized())
        )

    def _resizing(self) -> None:
        """While the window is resized: quick frames with the busy sign, the still frame once
        the size has stayed 0.3 s (a one-shot timer of the interactor)."""
        if not self.on_screen():
            return
        self.mark_stale()
        if self._resize_timer is not None:
            self._interactor.DestroyTimer(self._resize_timer)
        self._resize_timer = self._interactor.CreateOneShotTimer(300)

    def _on_timer(self, interactor, event) -> None:
        if self._resize_timer is not None and interactor.GetTimerEventId() == self._resize_timer:
            self._resize_timer = None
            self.end_stale()

    def _end_edit(self) -> None:
        """The mouse let go: a transfer-function drag in the editor is done."""
        if self.busy and self._resize_timer is None:
            self.end_stale()

    def add_status_line(self):
        """A line under everything: mode, preset, step and sampling, fps while the mouse moves,
        and the voxel under the mouse (patient mm, HU). Its own renderer."""
        if self._status is None:
            from vtkmodules.vtkRenderingCore import vtkRenderer, vtkTextActor

            renderer = vtkRenderer()
            renderer.SetBackground(0.05, 0.05, 0.08)
            renderer.InteractiveOff()
            text = vtkTextActor()
            text.GetTextProperty().SetColor(0.9, 0.9, 0.9)
            text.GetTextProperty().SetFontFamilyToCourier()
            renderer.AddActor(text)
            self.plotter.ren_win.AddRenderer(renderer)
            self._status = (renderer, text)
            self.apply_layout()
            text.SetInput(self.status_text())
        return self._status[1]

    def toggle_help(self) -> bool:
        """Show or hide the list of keys over the 3D view; returns whether it is shown."""
        if self._help is None:
            from vtkmodules.vtkRenderingCore import vtkTextActor

            self._help = vtkTextActor()
            self._help.SetInput(help_text())
            prop = self._help.GetTextProperty()
            prop.SetFontFamilyToCourier()
            prop.SetFontSize(14)
            prop.SetColor(1.0, 1.0, 0.85)
            prop.SetBackgroundColor(0.0, 0.0, 0.0)
            prop.SetBackgroundOpacity(0.75)
            prop.SetVerticalJustificationToTop()
            self._help.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
            self._help.SetPosition(0.02, 0.98)
            self._help.SetVisibility(False)
            self.plotter.renderer.AddActor(self._help)
        self._help.SetVisibility(not self._help.GetVisibility())
        return self.help_shown

    @property
    def help_shown(self) -> bool:
        return self._help is not None and bool(self._help.GetVisibility())

    def add_lens_widget(self):
        """A sphere widget that moves the lens (its radius: :meth:`set_lens`)."""
        if self.volume.lens is None:
            self.set_lens()
        lens = self.volume.lens
        return self.plotter.add_sphere_widget(
            lambda centre: self.set_lens(center=centre, mode=None),
            center=lens["center"],
            radius=lens["radius"],
            color="cyan",
        )

    def add_light_sliders(self) -> list:
        """Sliders for the light's azimuth, elevation (degrees from the viewer) and intensity."""
        specs = (("azimuth", (-90.0, 90.0)), ("elevation", (-90.0, 90.0)), ("intensity", (0.0, 2.0)))
        sliders = []
        for n, (name, span) in enumerate(specs):

            def apply(value, name=name):
                self.set_light(**{**self.light, name: value})

            sliders.append(self._add_slider(apply, span, self.light[name], f"light {name}"))
        return sliders

    def add_transfer_function_editor(self, viewport=None) -> "TransferFunctionEditor":
        """The transfer-function editor in a strip of this window (no Qt needed): by default its
        own strip under the 3D view (the layout's), else ``viewport`` (fractions of the window)."""
        self._editor_in_layout = viewport is None
        self.editor = TransferFunctionEditor(self, viewport or (0.0, 0.0, 1.0, 0.25))
        if self._editor_in_layout:
            self.editor.renderer.SetLayer(0)  # a strip of its own: it clears its background
            self.apply_layout()
        return self.editor

    # ------------------------------------------------------------- readout and screenshots
    def toggle_readout(self) -> None:
        if self._readout is None:
            self._readout = self.plotter.add_text(self._readout_text(), position="lower_left", font_size=9)
        else:
            self.plotter.remove_actor(self._readout)
            self._readout = None

    def _readout_text(self) -> str:
        fps = 1.0 / np.median(self._frame_times) if self._frame_times else float("nan")
        rss = _rss_mb()
        text = f"{self.volume.mode.name}  {fps:.1f} fps  {rss:.0f} MB"
        return text if self._hovered is None else f"{text}\n{describe_voxel(self._hovered)}"

    def _hover(self, interactor, event) -> None:
        if (self._readout is None and self._status is None) or self.moving:
            return  # nothing shows it, or the camera is moving
        x, y = interactor.GetEventPosition()
        hovered = self.readout_at(x, y) if self.plotter.renderer.IsInViewport(x, y) else None
        if hovered != self._hovered:
            self._hovered = hovered
            if self._readout is not None:
                self._readout.SetText(0, self._readout_text())
            self.plotter.render()

    # ------------------------------------------------------------- wiring
    def _bind(self) -> None:
        toggles = {
            "k": self._toggle_clip,
            "x": self._toggle_crop,
            "n": lambda: self._toggle("slices"),
            "o": lambda: self._toggle("outline"),
            "g": lambda: self._toggle("surface"),
            "u": lambda: self._toggle("volume"),
            "i": self.toggle_readout,
            "m": self.next_mode,
            "h": self.toggle_help,
            "question": self.toggle_help,
            "t": self.next_preset,
            "L": lambda: self.clear_lens() if self.volume.lens else self.set_lens(),
            "c": lambda: self.levels is not None and self.toggle_cpr_panel(),  # needs levels
            "V": lambda: self.levels is not None and self.next_cpr_view(),  # PyVista keeps C
            "P": lambda: self.screenshot(f"spinevtk-{time.strftime('%Y%m%d-%H%M%S')}.png"),
        }
        toggles.update({key: (lambda name=name: self.set_view(name)) for key, name in _VIEW_KEYS.items()})
        stale = {"m", "t"}  # a mode switch, a preset: a quick frame with the busy sign first
        for key, action in toggles.items():
            self.plotter.add_key_event(key, _rendering(self, action, stale=key in stale))
        interactor = self.plotter.iren.interactor if self.plotter.iren else None
        if interactor is not None:
            # VTK's own key handler also sees "3" (a view here) and toggles red-blue stereo: undo
            # that after it (a lower priority runs later)
            stereo = bool(self.plotter.ren_win.GetStereoRender())

            def keep_stereo(obj, _):
                if obj.GetKeyCode() == "3":
                    self.plotter.ren_win.SetStereoRender(stereo)

            interactor.AddObserver("CharEvent", keep_stereo, -1.0)
            interactor.AddObserver("MouseMoveEvent", self._hover)
            interactor.AddObserver("LeftButtonReleaseEvent", lambda *_: self._end_edit())
            interactor.AddObserver("TimerEvent", self._on_timer)
            self._cpr_press_tag = interactor.AddObserver("LeftButtonPressEvent", self._cpr_press, 10.0)
        self._interactor = interactor
        self.attach_interactor(interactor)
        self.plotter.renderer.AddObserver("EndEvent", self._update_readout)

    def _update_readout(self, *_) -> None:
        if self._readout is not None:
            self._readout.SetText(0, self._readout_text())

    def show(self, jupyter: bool = False, **kwargs):
        """Open the window; with ``jupyter=True``, the web viewer of this scene in the notebook
        cell instead (rendered here, streamed to the cell; needs the ``web`` extra)."""
        if jupyter:
            from .web import WebViewer

            return WebViewer(self).show_in_notebook(**kwargs)
        return self.plotter.show(**kwargs)


def view(
    path_or_image=None, state=None, series=None, study=None, connection=None, levels=False, **options
) -> Viewer:
    """Open a viewer window on any source the readers take, an ImageData, or (None) the phantom.

    Parameters
    ----------
    path_or_image : str, os.PathLike, list of paths, pyvista.ImageData or None
        A DICOM folder or file, a NIfTI, NRRD or MetaImage file, a DICOMweb URL, an image, or
        None for the built-in phantom (see :func:`~spinevtk.viewer.load_image`).
    state : dict, str or os.PathLike, optional
        A saved session (a dict or a JSON path) to start from.
    series : int or str, optional
        Chooses the volume of a DICOM source (as for :func:`read_dicom`).
    study : str, optional
        StudyInstanceUID (a DICOMweb URL holding several studies).
    connection : dict, optional
        DICOMweb keywords (``auth``, ``token``, ``headers``, ``verify``).
    levels : bool
        Name the vertebrae (:func:`spinevtk.label_vertebrae`, the ``mask``) and open the CPR panel
        beside the 3D view (:meth:`Viewer.show_cpr_panel`; key c).
    **options
        Passed to :class:`Viewer`; a segmentation of the image is the default ``mask``.
    """
    from ..render.look import default_look
    from ..segment import segment_spine

    image = load_image(path_or_image, series=series, study=study, connection=connection)
    if options.get("mode") is None:  # the segmentation made here is the surface layer: phong
        options["mode"] = default_look(None, options.get("mask")).mode
    if levels and options.get("mask") is None:
        from ..segment import label_vertebrae

        options["mask"] = label_vertebrae(image)
    options.setdefault("mask", segment_spine(image).mask)
    viewer = Viewer(image, **options)
    if state is not None:
        viewer.apply_state(state)
    viewer.add_parameter_sliders()
    viewer.add_light_sliders()
    viewer.add_transfer_function_editor()
    viewer.add_status_line()
    if levels:
        viewer.show_cpr_panel()
    viewer.show()
    return viewer


def help_text() -> str:
    """Every key the viewer binds, and PyVista's own it keeps."""
    lines = [f"{key:>3}  {what}" for key, what in KEYS.items() if key not in _VIEW_KEYS]
    lines.insert(0, "1-6  anterior, posterior, left, right, superior, inferior view")
    lines += ["  r  reset the camera (PyVista)", "  v  isometric view (PyVista)", "  q  quit"]
    return "keys\n" + "\n".join(lines)


def _default_window_size(off_screen) -> tuple[int, int]:
    """80% of the screen when a display says its size, else 1024 x 768."""
    import os
    import sys

    if off_screen or (off_screen is None and pv.OFF_SCREEN):
        return DEFAULT_WINDOW
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        return DEFAULT_WINDOW
    try:
        import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the platform's window class)
        from vtkmodules.vtkRenderingCore import vtkRenderWindow

        window = vtkRenderWindow()  # never shown: asked for the screen's size only
        screen = window.GetScreenSize()
        window.Finalize()
    except Exception:  # noqa: BLE001  (no display after all)
        return DEFAULT_WINDOW
    return window_size_for_screen(screen)


def _rendering(viewer, action, stale: bool = False):
    def run():
        action()
        if stale:
            viewer.redraw_stale()
        else:
            viewer.plotter.render()

    return run


def _rss_mb() -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")
