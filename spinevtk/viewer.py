"""The interactive viewer: a PyVista plotter around a SpineVolume, with layers, clipping, slicing,
named views, mode and parameter controls, level of detail while the mouse moves, and sessions.

Everything is reachable from a script (the tests drive it off-screen): widgets only call the
methods below.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pyvista as pv
from vtkmodules.vtkCommonDataModel import vtkPlane, vtkPlaneCollection
from vtkmodules.vtkRenderingCore import VTK_LIGHT_TYPE_SCENE_LIGHT

from ._files import atomic_path
from .errors import ParameterError, SpinevtkError
from .layout import DEFAULT_WINDOW, viewer_layout, window_size_for_screen
from .render import COMMON_PARAMETERS, SpineVolume, modes, set_view
from .render.volume import vec3
from .transfer import TransferFunction

__all__ = ["Viewer", "view", "KEYS", "TransferFunctionEditor", "transfer_function_from_vtk"]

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
    "1": "anterior view", "2": "posterior view", "3": "left view", "4": "right view",
    "5": "superior view", "6": "inferior view",
}
_VIEW_KEYS = dict(zip("123456", ("anterior", "posterior", "left", "right", "superior", "inferior")))
LAYERS = ("volume", "surface", "slices", "outline")
INTERACTIVE_QUALITY = {"step_size": 3.0, "image_sample_distance": 4.0}  # while the mouse moves
_HEADLIGHT = {"azimuth": 0.0, "elevation": 0.0, "intensity": 1.0}


class Viewer:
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
        As for :class:`spinevtk.SpineVolume`.
    view : str
        Initial named view (see :data:`spinevtk.render.VIEWS`).
    interactive_quality : dict
        Parameters used while the mouse moves (level of detail); the still frame uses the
        others. Default: step 3 voxels, image sample distance 4.
    window_size, off_screen
        For a new plotter. Without ``window_size``: 80% of the screen when one is known, else
        1024 x 768. The window's title names the series.
    """

    def __init__(self, image, plotter=None, *, mask=None, tf="ct-bone", mode="phong", skip="auto",
                 view="anterior", interactive_quality=None, window_size=None, off_screen=None, **params):
        self.image = image
        if plotter is None:
            size = tuple(window_size) if window_size is not None else _default_window_size(off_screen)
            plotter = pv.Plotter(window_size=size, off_screen=off_screen, title=window_title(image))
        self.plotter = plotter
        self._sliders: list = []  # the widgets in the side column, top to bottom
        self._panel = None  # the side column's renderer
        self._status = None  # (renderer, text actor) of the status line
        self._help = None
        self.editor = None
        self._editor_in_layout = False
        self.layout = viewer_layout(*self.plotter.ren_win.GetSize())
        self._layout_size = None
        self.plotter.set_background("black")
        self.mask = mask
        self.volume = SpineVolume(image, tf=tf, mode=mode, mask=mask, skip=skip, **params)
        self.plotter.renderer.AddVolume(self.volume.actor)
        self.actors = {"volume": self.volume.actor}
        self._add_layers()
        # measured on llvmpipe at 800x800, 40x512x512: ~26 fps while moving, 33 dB from the still frame
        self.interactive_quality = dict(interactive_quality or INTERACTIVE_QUALITY)
        self._still_quality: dict | None = None
        self.clip_plane: tuple | None = None
        self.crop_bounds: tuple | None = None
        self._readout = None
        self._hovered: dict | None = None  # the voxel under the mouse, while the readout is on
        self._picker = None
        self._frame_times: list[float] = []
        self._preset = tf if isinstance(tf, str) else None
        self._brightness = self.volume.get("brightness")
        self._light_intensities = [light.GetIntensity() for light in self._lights()]
        self._light_setups = [(light.GetLightType(), light.GetPosition(), light.GetFocalPoint())
                              for light in self._lights()]
        self.light = {"azimuth": 0.0, "elevation": 0.0, "intensity": 1.0}
        self.plotter.add_axes(xlabel="L", ylabel="P", zlabel="S")  # the world is patient LPS
        self.set_view(view)
        self._bind()
        self.plotter.ren_win.AddObserver("StartEvent", self._before_window_render)

    # ------------------------------------------------------------- layers and views
    def _add_layers(self) -> None:
        outline = self.plotter.add_mesh(oriented_outline(self.image), color="white", line_width=1)
        self._slices = self.image.slice_orthogonal()
        self.slice_point = tuple(self.image.center)
        window = _window(self.image)
        slice_actors = self.plotter.add_mesh(self._slices, cmap="gray", clim=window, show_scalar_bar=False,
                                             lighting=False)  # grey levels as the window gives them, unlit
        self.actors["outline"], self.actors["slices"] = outline, slice_actors
        if self.mask is not None:
            from .segment import mask_to_surface

            self.actors["surface"] = self.plotter.add_mesh(mask_to_surface(self.mask), color=(1.0, 0.75, 0.45),
                                                           opacity=0.6, smooth_shading=True)
        for name in ("outline", "slices", "surface"):
            if name in self.actors:
                self.actors[name].SetVisibility(name == "outline")

    def show_layer(self, name: str, visible: bool = True) -> None:
        """Show or hide one of :data:`LAYERS` ("surface" needs ``mask=``)."""
        if name not in LAYERS:
            raise ParameterError(f"layer must be one of {LAYERS}, got {name!r}")
        if name not in self.actors:
            raise ParameterError(f"the {name!r} layer needs mask= (a segmentation)")
        self.actors[name].SetVisibility(bool(visible))

    def move_slices(self, point) -> None:
        """Put the three orthogonal slices through ``point`` (patient mm)."""
        x, y, z = vec3(point, "point")
        for block, moved in zip(self._slices, self.image.slice_orthogonal(x=x, y=y, z=z)):
            block.copy_from(moved)  # in place: the actor keeps drawing the same blocks
        self._slices.Modified()
        self.slice_point = (x, y, z)

    def add_slice_widget(self):
        """A point widget that moves the three slices."""
        return self.plotter.add_sphere_widget(self.move_slices, center=self.image.center,
                                              radius=0.02 * max(np.ptp(np.reshape(self.image.bounds, (3, 2)), axis=1)),
                                              color="white")

    def layer_visible(self, name: str) -> bool:
        return name in self.actors and bool(self.actors[name].GetVisibility())

    def set_view(self, name: str, zoom: float = 1.0) -> None:
        """A named view in patient terms: anterior, posterior, left, right, superior, inferior."""
        set_view(self.plotter.renderer, self.volume.actor.GetBounds(), name, zoom)
        self.plotter.camera_set = True

    # ------------------------------------------------------------- clipping
    def set_clip_plane(self, origin=None, normal=(1.0, 0.0, 0.0)) -> None:
        """Cut the volume with a plane (patient mm); the half the normal points to stays."""
        origin = np.asarray(vec3(self.image.center if origin is None else origin, "origin"))
        normal = np.asarray(vec3(normal, "normal"))
        if np.linalg.norm(normal) == 0:
            raise ParameterError("normal must not be the zero vector")
        self.clip_plane = (tuple(origin), tuple(normal / np.linalg.norm(normal)))
        self._apply_clipping()

    def set_crop(self, bounds=None) -> None:
        """Keep only a box (xmin, xmax, ymin, ymax, zmin, zmax) in patient mm; None removes it."""
        if bounds is not None:
            given = bounds
            bounds = _numbers(bounds, 6, "bounds")
            if any(bounds[2 * i] >= bounds[2 * i + 1] for i in range(3)):
                raise ParameterError(f"bounds must be (xmin, xmax, ymin, ymax, zmin, zmax) mm, got {given!r}")
        self.crop_bounds = bounds
        self._apply_clipping()

    def clear_clipping(self) -> None:
        self.clip_plane, self.crop_bounds = None, None
        self._apply_clipping()

    def _apply_clipping(self) -> None:
        planes = vtkPlaneCollection()
        if self.clip_plane is not None:
            planes.AddItem(_plane(*self.clip_plane))
        if self.crop_bounds is not None:
            for axis in range(3):
                low, high = self.crop_bounds[2 * axis], self.crop_bounds[2 * axis + 1]
                towards = np.eye(3)[axis]
                planes.AddItem(_plane(towards * low, towards))
                planes.AddItem(_plane(towards * high, -towards))
        # the mapper's own clipping planes: no copy of the data is made
        if planes.GetNumberOfItems():
            self.volume.mapper.SetClippingPlanes(planes)
        else:
            self.volume.mapper.RemoveAllClippingPlanes()

    def add_clip_plane_widget(self):
        """An interactive plane widget that drives :meth:`set_clip_plane`."""
        origin, normal = self.clip_plane or (self.image.center, (1.0, 0.0, 0.0))
        return self.plotter.add_plane_widget(lambda n, o: self.set_clip_plane(o, n), normal=normal, origin=origin,
                                             bounds=self.image.bounds, color="yellow")

    def add_crop_widget(self):
        """An interactive box widget that drives :meth:`set_crop`."""
        return self.plotter.add_box_widget(lambda box: self.set_crop(box.bounds), bounds=self.image.bounds,
                                           rotation_enabled=False, color="yellow")

    # ------------------------------------------------------------- mode and parameters
    def set(self, **kwargs) -> None:
        """Change mode, transfer function or parameters (see :meth:`SpineVolume.set`)."""
        brightness = kwargs.pop("brightness", None)  # the user's; the light intensity multiplies it
        if brightness is not None:
            self._brightness = float(self.volume._parameter("brightness").check(brightness))
        if self._still_quality is not None:  # moving: remember still-frame values, keep the LOD ones
            for name in self.interactive_quality:
                if name in kwargs:
                    self._still_quality[name] = float(self.volume._parameter(name).check(kwargs.pop(name)))
        self.volume.set(**kwargs)
        if brightness is not None or "mode" in kwargs:  # the light's gain depends on the mode
            self._apply_brightness()

    def next_mode(self) -> str:
        names = modes()
        if self.mask is None:
            names = [n for n in names if n != "spine_color"]
        current = self.volume.mode.name
        following = names[(names.index(current) + 1) % len(names)] if current in names else names[0]
        self.set(mode=following)
        return following

    def add_parameter_sliders(self) -> list:
        """One slider per parameter of the current mode (its own, then the common ones it is about,
        such as the edge mode's edge weight), from the plugin's own specification."""
        mode = self.volume.mode
        controlled = tuple(p for p in COMMON_PARAMETERS if p.name in mode.controls)
        sliders = []
        for parameter in mode.parameters + controlled:
            sliders.append(self._add_slider(
                lambda value, name=parameter.name: self.set(**{name: value}),
                (parameter.minimum, parameter.maximum), self.volume.get(parameter.name), parameter.name))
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
        :func:`spinevtk.layout.viewer_layout` says for the window's size now (done again on every
        render after a resize). Returns the layout."""
        width, height = self.plotter.ren_win.GetSize()
        layout = viewer_layout(width, height, sliders=len(self._sliders), editor=self._editor_in_layout,
                               status=self._status is not None)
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
                self._sliders or self._editor_in_layout or self._status is not None):
            self.apply_layout()  # the window was resized: the same layout at the new size
        if self._status is not None:
            self._status[1].SetInput(self.status_text())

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

    def status_text(self) -> str:
        """What the status line says now."""
        parts = [f"mode {self.volume.mode.name}", f"preset {self._preset or 'custom'}",
                 f"step {self.volume.get('step_size'):g}  sampling {self.volume.get('image_sample_distance'):g}"]
        if self._still_quality is not None and self._frame_times:
            parts.append(f"{1.0 / np.median(self._frame_times[-5:]):.1f} fps")
        if self._hovered is not None:
            x, y, z = self._hovered["position_mm"]
            parts.append(f"LPS {x:.1f}, {y:.1f}, {z:.1f} mm  {self._hovered['value']:.0f} {self._hovered['units']}")
        return "   |   ".join(parts)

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

    # ------------------------------------------------------------- lens, light, transfer function
    def set_lens(self, center=None, radius=None, mode="edge", context_opacity=None, context_saturation=None,
                 edge_weight=None):
        """The magic lens: ``mode`` inside a sphere (patient mm), the main mode faded outside."""
        self.volume.set_lens(center, radius, mode, context_opacity, context_saturation, edge_weight)

    def clear_lens(self) -> None:
        self.volume.clear_lens()

    def add_lens_widget(self):
        """A sphere widget that moves the lens (its radius: :meth:`set_lens`)."""
        if self.volume.lens is None:
            self.set_lens()
        lens = self.volume.lens
        return self.plotter.add_sphere_widget(lambda centre: self.set_lens(center=centre, mode=None),
                                              center=lens["center"], radius=lens["radius"], color="cyan")

    def set_light(self, azimuth: float = 0.0, elevation: float = 0.0, intensity: float = 1.0) -> None:
        """Light direction relative to the viewer (degrees) and intensity, applied on every frame.

        Modes spinevtk shades take the direction as their light; for VTK's own lighting (phong,
        the slices, the surface) the renderer's key light is put there, the other lights stay.
        ``intensity`` scales the renderer's lights, and the shaded colour (``brightness``) in the
        modes spinevtk shades. Azimuth and elevation 0 give back the renderer's own lights.
        """
        try:
            values = np.array([azimuth, elevation, intensity], dtype=float)
        except (TypeError, ValueError):
            values = np.array([np.nan])
        if not (np.isfinite(values).all() and values[-1] >= 0):
            raise ParameterError("light: azimuth and elevation in degrees, intensity >= 0")
        self.light = {"azimuth": float(azimuth), "elevation": float(elevation), "intensity": float(intensity)}
        for light, base in zip(self._lights(), self._light_intensities):
            light.SetIntensity(base * intensity)
        self._turn_renderer_lights()
        self._apply_brightness()
        self._aim_light()

    def _turn_renderer_lights(self) -> None:
        """The same direction for VTK's own lighting (phong, slices, surface): the key light (the
        brightest of the viewer's lights; the fill, back and head lights stay) is put at that
        direction from the viewer, in camera space (x right, y up, z toward the viewer)."""
        lights = self._lights()
        movable = [n for n, (kind, _, _) in enumerate(self._light_setups) if kind != VTK_LIGHT_TYPE_SCENE_LIGHT]
        if not movable or len(lights) != len(self._light_setups):
            return
        key = max(movable, key=lambda n: self._light_intensities[n])
        light, (kind, position, focal) = lights[key], self._light_setups[key]
        if self.light["azimuth"] == 0 and self.light["elevation"] == 0:
            light.SetLightType(kind)  # the renderer's own lights, as they were
            light.SetPosition(*position)
            light.SetFocalPoint(*focal)
            return
        az, el = np.radians(self.light["azimuth"]), np.radians(self.light["elevation"])
        light.SetLightTypeToCameraLight()
        light.SetFocalPoint(0.0, 0.0, 0.0)
        light.SetPosition(np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az))

    def _apply_brightness(self) -> None:
        """Effective brightness: the user's, times the light intensity in the modes spinevtk shades."""
        gain = self.light["intensity"] if self.volume.mode.shade is not None else 1.0
        self.volume.set(brightness=min(4.0, self._brightness * gain))

    def _lights(self):
        lights = self.plotter.renderer.GetLights()
        lights.InitTraversal()
        return [lights.GetNextItem() for _ in range(lights.GetNumberOfItems())]

    def _aim_light(self, *_):
        if self.light["azimuth"] == 0 and self.light["elevation"] == 0:
            self.volume.set_light(None)  # a headlight: exactly the view direction
            return
        camera = self.plotter.renderer.GetActiveCamera()
        back = -np.asarray(camera.GetDirectionOfProjection())
        up = np.asarray(camera.GetViewUp())
        right = np.cross(-back, up)
        az, el = np.radians(self.light["azimuth"]), np.radians(self.light["elevation"])
        self.volume.set_light(np.cos(el) * (np.cos(az) * back + np.sin(az) * right) + np.sin(el) * up)

    def set_preset(self, name: str) -> None:
        self.set(tf=name)

    def set_colormap(self, name: str, opacity=None) -> None:
        """Colours from a colour map by name (grayscale, rainbow, bone, any matplotlib map), keeping
        the current opacity curve unless ``opacity`` is given: a sequence of opacities in [0, 1]
        spread evenly over the image's value range."""
        if opacity is not None:
            try:
                opacity = np.asarray(opacity, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                opacity = np.array([np.nan])
            if opacity.size < 2 or not (np.isfinite(opacity).all() and (opacity >= 0).all() and (opacity <= 1).all()):
                raise ParameterError("opacity must be a sequence of at least two opacities in [0, 1]")
        current = self.volume.transfer_function.in_units(self.volume.scalar_range)
        low, high = self.volume.scalar_range
        colours = TransferFunction.from_colormap(name, units="HU", scalar_range=(low, high), n=16)
        xs = sorted({p.x for p in current.points} | {p.x for p in colours.points})
        alphas = current.opacity_at(np.asarray(xs)) if opacity is None else np.interp(
            xs, np.linspace(low, high, len(opacity)), opacity)
        tf = TransferFunction([(x, tuple(float(c) for c in colours.color_at(x)), float(a)) for x, a in zip(xs, alphas)],
                              units="HU")
        self.set(tf=tf)

    def add_light_sliders(self) -> list:
        """Sliders for the light's azimuth, elevation (degrees from the viewer) and intensity."""
        specs = (("azimuth", (-90.0, 90.0)), ("elevation", (-90.0, 90.0)), ("intensity", (0.0, 2.0)))
        sliders = []
        for n, (name, span) in enumerate(specs):
            def apply(value, name=name):
                self.set_light(**{**self.light, name: value})
            sliders.append(self._add_slider(apply, span, self.light[name], f"light {name}"))
        return sliders

    def next_preset(self) -> str:
        from .transfer import transfer_presets

        names = transfer_presets()
        self._preset = names[(names.index(self._preset) + 1) % len(names)] if self._preset in names else names[0]
        self.set_preset(self._preset)
        return self._preset

    def add_transfer_function_editor(self, viewport=None) -> "TransferFunctionEditor":
        """The transfer-function editor in a strip of this window (no Qt needed): by default its
        own strip under the 3D view (the layout's), else ``viewport`` (fractions of the window)."""
        self._editor_in_layout = viewport is None
        self.editor = TransferFunctionEditor(self, viewport or (0.0, 0.0, 1.0, 0.25))
        if self._editor_in_layout:
            self.editor.renderer.SetLayer(0)  # a strip of its own: it clears its background
            self.apply_layout()
        return self.editor

    # ------------------------------------------------------------- level of detail
    def start_interaction(self) -> None:
        """While the mouse moves: the cheaper parameters of ``interactive_quality``."""
        if self._still_quality is None:
            self._still_quality = {name: self.volume.get(name) for name in self.interactive_quality}
            self.volume.set(**self.interactive_quality)

    def end_interaction(self) -> None:
        """Back to full quality, and one still frame."""
        if self._still_quality is not None:
            still, self._still_quality = self._still_quality, None
            self.volume.set(**still)
            self.plotter.render()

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
        return text if self._hovered is None else f"{text}\n{_describe_voxel(self._hovered)}"

    def probe(self, point) -> dict | None:
        """The voxel nearest a patient position (LPS mm): its index (i, j, k), its centre in mm
        and its value (HU for CT); None outside the image."""
        point = np.asarray(vec3(point, "point"))
        origin, axes = _index_axes(self.image)
        index = np.rint(np.linalg.solve(axes, point - origin)).astype(int)
        if (index < 0).any() or (index > np.asarray(self.image.dimensions) - 1).any():
            return None
        centre, value = origin + axes @ index, _values_at(self.image, index[None])[0]
        return {"index": tuple(int(v) for v in index), "position_mm": tuple(float(v) for v in centre),
                "value": float(value), "units": self.image.active_scalars_name or "value"}

    def readout_at(self, x: int, y: int) -> dict | None:
        """:meth:`probe` at the first visible point under display pixel (x, y): where the
        volume's opacity passes 0.05 (clipping respected), or a slice or surface hit first."""
        if self._picker is None:
            from vtkmodules.vtkRenderingVolume import vtkVolumePicker

            self._picker = vtkVolumePicker()
            self._picker.SetVolumeOpacityIsovalue(0.05)
            self._picker.PickClippingPlanesOff()
        if not self._picker.Pick(x, y, 0, self.plotter.renderer):
            return None
        point = np.asarray(self._picker.GetPickPosition())
        if self._picker.GetProp3D() is not self.volume.actor:
            return self.probe(point)  # a slice or the surface
        # The picker interpolates opacity, not values, so it stops early in the cell where the
        # surface starts: name the visible corner of that cell nearest the hit.
        corners = np.asarray(self._picker.GetCellIJK()) + np.array(list(np.ndindex(2, 2, 2)))
        image = self.volume.image  # the grid the mapper draws (a block-averaged copy if too large)
        corners = np.minimum(corners, np.asarray(image.dimensions) - 1)
        origin, axes = _index_axes(image)
        centres = origin + corners @ axes.T
        shown = self.volume._effective_tf()  # the density threshold included
        visible = shown.opacity_at(_values_at(image, corners)) > 0
        distance = np.linalg.norm(centres - point, axis=1)
        if visible.any():
            distance[~visible] = np.inf
        return self.probe(centres[int(np.argmin(distance))])

    def _hover(self, interactor, event) -> None:
        if (self._readout is None and self._status is None) or self._still_quality is not None:
            return  # nothing shows it, or the camera is moving
        x, y = interactor.GetEventPosition()
        hovered = self.readout_at(x, y) if self.plotter.renderer.IsInViewport(x, y) else None
        if hovered != self._hovered:
            self._hovered = hovered
            if self._readout is not None:
                self._readout.SetText(0, self._readout_text())
            self.plotter.render()

    def pixels(self) -> np.ndarray:
        """Render the scene as it is now and return its RGB pixels."""
        self.plotter.render()
        pixels = self.plotter.screenshot(None, return_img=True)
        self.volume.check()
        return pixels

    def screenshot(self, path) -> np.ndarray:
        """Render and write a PNG atomically; returns the pixels."""
        from .render.offscreen import _write_png

        pixels = self.pixels()
        with atomic_path(path) as tmp:
            _write_png(tmp, pixels)
        return pixels

    # ------------------------------------------------------------- sessions
    def state(self) -> dict:
        """Everything needed to draw the same picture again, as plain JSON-able data."""
        camera = self.plotter.renderer.GetActiveCamera()
        return {
            "version": 1,
            "camera": {"position": list(camera.GetPosition()), "focal_point": list(camera.GetFocalPoint()),
                       "view_up": list(camera.GetViewUp()), "view_angle": camera.GetViewAngle(),
                       "parallel": bool(camera.GetParallelProjection()), "parallel_scale": camera.GetParallelScale()},
            "mode": self.volume.mode.name,
            "transfer_function": self.volume.transfer_function.to_dict(),
            "parameters": {**{p.name: self.volume.get(p.name) for p in self.volume.parameters},
                           **(self._still_quality or {}), "brightness": self._brightness},
            "slices": list(self.slice_point),
            "skip": self.volume._skip,
            "clip_plane": None if self.clip_plane is None else [list(v) for v in self.clip_plane],
            "crop": None if self.crop_bounds is None else list(self.crop_bounds),
            "layers": {name: self.layer_visible(name) for name in LAYERS if name in self.actors},
            "lens": self.volume.lens,
            "light": dict(self.light),
            "window_size": list(self.plotter.window_size),
            "user_set": sorted(self.volume._explicit),  # the rest follows each mode's defaults
        }

    def save_state(self, path) -> None:
        with atomic_path(path) as tmp:
            Path(tmp).write_text(json.dumps(self.state(), indent=2))

    def apply_state(self, state) -> None:
        """Restore a :meth:`state` (a dict, or a path to a saved JSON file).

        All or nothing: a session that cannot be applied raises ParameterError and leaves the
        viewer as it was.
        """
        if not isinstance(state, dict):
            state = load_session(state)
        previous = self.state()
        try:
            self._apply_state(state)
        except (SpinevtkError, KeyError, TypeError, IndexError, ValueError, AttributeError) as exc:
            self._apply_state(previous)
            problem = f": {exc}" if isinstance(exc, SpinevtkError) else f" lacks or mangles {exc!r}"
            raise ParameterError(f"the session{problem}") from None

    def _apply_state(self, state: dict) -> None:
        saved = state["camera"]
        camera_values = [_numbers(saved[key], 3, key) for key in ("position", "focal_point", "view_up")]
        view_angle, parallel_scale = float(saved["view_angle"]), float(saved["parallel_scale"])
        self.volume.set(mode=state["mode"], tf=TransferFunction.from_dict(state["transfer_function"]),
                        skip=state.get("skip", "auto"))
        lens = state.get("lens")  # before the parameters: they include the lens mode's own
        if lens:
            self.set_lens(lens["center"], lens["radius"], lens["mode"], lens["context_opacity"],
                          lens["context_saturation"], lens.get("edge_weight"))
        else:
            self.clear_lens()
        parameters = dict(state["parameters"])
        self.set(**parameters)  # through the viewer: the light's gain, the still frame while moving
        user_set = set(state.get("user_set", parameters))
        self.volume._explicit = {name for name in self.volume._explicit if name in user_set}
        if state.get("slices"):
            self.move_slices(state["slices"])
        plane = state.get("clip_plane")
        if plane is None:
            self.clip_plane = None
            self._apply_clipping()
        else:
            self.set_clip_plane(plane[0], plane[1])
        self.set_crop(state.get("crop"))
        for name, visible in state.get("layers", {}).items():
            if name in self.actors:
                self.show_layer(name, bool(visible))
        camera = self.plotter.renderer.GetActiveCamera()
        camera.SetPosition(*camera_values[0])
        camera.SetFocalPoint(*camera_values[1])
        camera.SetViewUp(*camera_values[2])
        camera.SetViewAngle(view_angle)
        camera.SetParallelProjection(bool(saved["parallel"]))
        camera.SetParallelScale(parallel_scale)
        self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.camera_set = True
        self.set_light(**state.get("light", _HEADLIGHT))

    # ------------------------------------------------------------- wiring
    def _bind(self) -> None:
        toggles = {"k": self._toggle_clip, "x": self._toggle_crop, "n": lambda: self._toggle("slices"),
                   "o": lambda: self._toggle("outline"), "g": lambda: self._toggle("surface"),
                   "u": lambda: self._toggle("volume"), "i": self.toggle_readout, "m": self.next_mode,
                   "h": self.toggle_help, "question": self.toggle_help,
                   "t": self.next_preset,
                   "L": lambda: self.clear_lens() if self.volume.lens else self.set_lens(),
                   "P": lambda: self.screenshot(f"spinevtk-{time.strftime('%Y%m%d-%H%M%S')}.png")}
        toggles.update({key: (lambda name=name: self.set_view(name)) for key, name in _VIEW_KEYS.items()})
        for key, action in toggles.items():
            self.plotter.add_key_event(key, _rendering(self.plotter, action))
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
        style = interactor.GetInteractorStyle() if interactor is not None else None
        if style is not None:
            style.AddObserver("StartInteractionEvent", lambda *_: self.start_interaction())
            style.AddObserver("EndInteractionEvent", lambda *_: self.end_interaction())
        self.plotter.renderer.AddObserver("EndEvent", self._record_frame)
        self.plotter.renderer.AddObserver("StartEvent", self._before_frame)

    def _before_frame(self, renderer, event) -> None:
        if self.light["azimuth"] or self.light["elevation"]:  # the light turns with the camera
            self._aim_light()

    def _record_frame(self, renderer, event) -> None:
        self._frame_times = (self._frame_times + [renderer.GetLastRenderTimeInSeconds()])[-20:]
        if self._readout is not None:
            self._readout.SetText(0, self._readout_text())

    def _toggle(self, name: str) -> None:
        if name in self.actors:
            self.show_layer(name, not self.layer_visible(name))

    def _toggle_clip(self) -> None:
        self.clip_plane = None if self.clip_plane else (tuple(self.image.center), (1.0, 0.0, 0.0))
        self._apply_clipping()

    def _toggle_crop(self) -> None:
        if self.crop_bounds:
            self.set_crop(None)
        else:
            b = np.asarray(self.image.bounds, dtype=float).reshape(3, 2)
            quarter = (b[:, 1] - b[:, 0]) / 4
            self.set_crop(np.column_stack([b[:, 0] + quarter, b[:, 1] - quarter]).ravel())

    def show(self, **kwargs):
        return self.plotter.show(**kwargs)


def load_image(path_or_image=None, series=None):
    """An ImageData as it is, a DICOM path or list of files read, or (None) the built-in phantom.

    ``series`` chooses the volume of a DICOM path (see :func:`spinevtk.read_dicom`).
    """
    from .data import spine_phantom
    from .io import read_dicom

    if path_or_image is None or isinstance(path_or_image, pv.ImageData):
        if series is not None:
            raise ParameterError("series= chooses among DICOM series; it needs a DICOM path")
        return spine_phantom(seed=0)[0] if path_or_image is None else path_or_image
    return read_dicom(path_or_image, series=series)


def view(path_or_image=None, state=None, series=None, **options) -> Viewer:
    """Open a viewer window on a DICOM path, an ImageData, or (None) the built-in phantom.

    Parameters
    ----------
    path_or_image : str, os.PathLike, pyvista.ImageData or None
        A DICOM folder or file, an image, or None for the built-in phantom.
    state : dict, str or os.PathLike, optional
        A saved session (a dict or a JSON path) to start from.
    series : int or str, optional
        Chooses the volume of a DICOM path (as for :func:`read_dicom`).
    **options
        Passed to :class:`Viewer`; a segmentation of the image is the default ``mask``.
    """
    from .segment import segment_spine

    image = load_image(path_or_image, series=series)
    options.setdefault("mask", segment_spine(image).mask)
    viewer = Viewer(image, **options)
    if state is not None:
        viewer.apply_state(state)
    viewer.add_parameter_sliders()
    viewer.add_light_sliders()
    viewer.add_transfer_function_editor()
    viewer.add_status_line()
    viewer.show()
    return viewer


def window_title(image) -> str:
    """The window's title: the series it shows (the phantom or an image without DICOM header: so)."""
    from .io import get_metadata

    series = get_metadata(image).get("series")
    return f"spinevtk - {series}" if series else "spinevtk - image (no DICOM series)"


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


def load_session(path) -> dict:
    """A session saved by :meth:`Viewer.save_state`, read from its JSON file."""
    try:
        state = json.loads(Path(path).read_text())
    except (OSError, ValueError, TypeError) as exc:
        raise ParameterError(f"cannot read the session {path}: {exc}") from None
    if not isinstance(state, dict):
        raise ParameterError(f"the session {path} must be a JSON object")
    return state


def _index_axes(image: pv.ImageData) -> tuple[np.ndarray, np.ndarray]:
    """Origin and the 3x3 matrix whose columns are the i, j, k steps in patient mm."""
    axes = np.asarray(image.direction_matrix, dtype=float) * np.asarray(image.spacing)
    return np.asarray(image.origin, dtype=float), axes


def _values_at(image: pv.ImageData, indices: np.ndarray) -> np.ndarray:
    """The stored values at integer (i, j, k) rows of ``indices``."""
    nx, ny, _ = image.dimensions
    flat = (indices[:, 2] * ny + indices[:, 1]) * nx + indices[:, 0]
    return np.asarray(image.active_scalars)[flat]


def _describe_voxel(voxel: dict) -> str:
    x, y, z = voxel["position_mm"]
    i, j, k = voxel["index"]
    return (f"LPS {x:.1f}, {y:.1f}, {z:.1f} mm  voxel ({i}, {j}, {k})  "
            f"{voxel['value']:.0f} {voxel['units']}")


def _numbers(value, count: int, name: str) -> tuple[float, ...]:
    """``count`` finite numbers, or a ParameterError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.size != count or not np.isfinite(array).all():
        raise ParameterError(f"{name} must be {count} finite numbers, got {value!r}")
    return tuple(float(v) for v in array)


def oriented_outline(image: pv.ImageData) -> pv.PolyData:
    """The 12 edges of the image's voxel-centre box in patient mm, along its own axes (a tilted
    or oblique image gets a tilted box, not the axis-aligned box around it)."""
    box = pv.ImageData(dimensions=image.dimensions, spacing=image.spacing).outline()
    direction = np.asarray(image.direction_matrix, dtype=float)
    box.points = np.asarray(box.points) @ direction.T + np.asarray(image.origin, dtype=float)
    return box


def _plane(origin, normal) -> vtkPlane:
    plane = vtkPlane()
    plane.SetOrigin(*np.asarray(origin, dtype=float))
    plane.SetNormal(*np.asarray(normal, dtype=float))
    return plane


def _window(image) -> tuple[float, float]:
    """Grey window from the DICOM header (centre, width) if known, else the data range."""
    from .io import get_metadata

    window = get_metadata(image).get("window")
    if window:
        centre, width = window
        return centre - width / 2, centre + width / 2
    low, high = image.get_data_range()
    return float(low), float(high)


def _rendering(plotter, action):
    def run():
        action()
        plotter.render()

    return run


def _rss_mb() -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


class TransferFunctionEditor:
    """Opacity and colour control points over the image's histogram, in a strip of the window.

    VTK's chart items do the mouse work (click adds a point, drag moves it, Delete removes
    it); every change is read back into the volume's :class:`TransferFunction`, so skipping
    and sessions follow.

    Parameters
    ----------
    viewer : Viewer
    viewport : (xmin, ymin, xmax, ymax)
        Where the chart goes, as fractions of the window.
    """

    def __init__(self, viewer: Viewer, viewport=(0.0, 0.0, 1.0, 0.25)):
        import vtkmodules.vtkRenderingContextOpenGL2  # noqa: F401  (the chart's OpenGL back end)
        from vtkmodules.vtkChartsCore import (
            vtkChartXY,
            vtkColorTransferFunctionItem,
            vtkPiecewiseControlPointsItem,
            vtkPiecewiseFunctionItem,
        )
        from vtkmodules.vtkRenderingContext2D import vtkContextActor, vtkContextScene
        from vtkmodules.vtkRenderingCore import vtkRenderer

        self.viewer = viewer
        volume = viewer.volume
        self.renderer = vtkRenderer()
        self.renderer.SetViewport(*viewport)
        self.renderer.SetBackground(0.1, 0.1, 0.1)
        viewer.plotter.ren_win.SetNumberOfLayers(max(2, viewer.plotter.ren_win.GetNumberOfLayers()))
        self.renderer.SetLayer(1)
        viewer.plotter.ren_win.AddRenderer(self.renderer)
        self.chart = vtkChartXY()
        self.chart.SetAutoSize(True)
        colours = vtkColorTransferFunctionItem()
        colours.SetColorTransferFunction(volume._color_function)
        self.chart.AddPlot(colours)
        self._add_histogram()  # over the colour band, so that it shows
        opacity = vtkPiecewiseFunctionItem()
        opacity.SetPiecewiseFunction(volume._opacity_function)
        self.points = vtkPiecewiseControlPointsItem()
        self.points.SetPiecewiseFunction(volume._opacity_function)
        for item in (opacity, self.points):
            self.chart.AddPlot(item)
        scene = vtkContextScene()
        scene.AddItem(self.chart)
        actor = vtkContextActor()
        actor.SetScene(scene)
        self.renderer.AddActor(actor)
        scene.SetRenderer(self.renderer)
        self._syncing = False
        volume._opacity_function.AddObserver("ModifiedEvent", self._read_back)

    def _add_histogram(self) -> None:
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkChartsCore import vtkChart
        from vtkmodules.vtkCommonDataModel import vtkTable

        values = np.asarray(self.viewer.image.active_scalars)
        counts, edges = np.histogram(values[:: max(1, values.size // 2_000_000)], bins=128,
                                     range=self.viewer.volume.scalar_range)
        heights = np.log1p(counts) / max(np.log1p(counts).max(), 1)  # log counts, scaled to the 0..1 axis
        table = vtkTable()
        for name, column in (("value", (edges[:-1] + edges[1:]) / 2), ("log count", heights)):
            array = numpy_to_vtk(np.ascontiguousarray(column, dtype=np.float64), deep=True)
            array.SetName(name)
            table.AddColumn(array)
        self._histogram_table = table
        bars = self.chart.AddPlot(vtkChart.BAR)
        bars.SetInputData(table, 0, 1)
        bars.SetColor(40, 90, 200, 170)

    def _read_back(self, *_):
        """The chart changed a VTK function: rebuild the TransferFunction from it (image units).

        The volume's own refills of the functions (any parameter change) are not edits."""
        if self._syncing or self.viewer.volume._writing_functions:
            return
        self._syncing = True
        try:
            volume = self.viewer.volume
            tf = transfer_function_from_vtk(volume._color_function, volume._opacity_function)
            volume.set(tf=tf, density_threshold=0.0)
        finally:
            self._syncing = False


def transfer_function_from_vtk(color_function, opacity_function) -> TransferFunction:
    """A TransferFunction (image units) with a point at every node of either VTK function."""
    xs = set()
    node = [0.0] * 4
    for index in range(opacity_function.GetSize()):
        opacity_function.GetNodeValue(index, node)
        xs.add(node[0])
    colour_node = [0.0] * 6
    for index in range(color_function.GetSize()):
        color_function.GetNodeValue(index, colour_node)
        xs.add(colour_node[0])
    points = [(x, tuple(color_function.GetColor(x)), float(np.clip(opacity_function.GetValue(x), 0, 1)))
              for x in sorted(xs)]
    if len(points) < 2:
        raise ParameterError("the transfer function needs at least two control points")
    return TransferFunction(points, units="HU")
