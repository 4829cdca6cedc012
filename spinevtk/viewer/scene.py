"""The viewer's scene: a SpineVolume and its layers, clipping, slicing, lens, light, named
views, level of detail while the camera moves, the voxel under a point, and sessions, in a
PyVista plotter's renderer. It knows no GUI: the desktop window (:mod:`.desktop`) and the web
page (:mod:`.web`) are front ends over it, so a feature is written once.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from vtkmodules.vtkCommonDataModel import vtkPlane, vtkPlaneCollection

from .._files import atomic_path
from ..errors import ParameterError, SpinevtkError
from ..render import SpineVolume, modes, set_view
from ..render.look import apply_lighting, default_look
from ..render.volume import vec3
from ..transfer import TransferFunction
from . import cpr_link
from .detail import INTERACTIVE_FPS, MovingDetail
from .layers import LAYERS, _binary, _is_levels, _window, oriented_outline
from .lighting import aim_light, apply_brightness, renderer_lights, set_scene_light
from .probe import describe_voxel, pick_voxel, probe_voxel
from .session import HEADLIGHT, _numbers, apply_scene_state, scene_state
from .sources import load_session

__all__ = [
    "Scene",
    "LAYERS",
    "VIEWS",
    "INTERACTIVE_QUALITY",
    "BUSY_SIGN",
    "describe_voxel",
    "oriented_outline",
]

VIEWS = ("anterior", "posterior", "left", "right", "superior", "inferior")  # patient LPS
INTERACTIVE_QUALITY = {"step_size": 3.0, "image_sample_distance": 4.0}  # while the camera moves
BUSY_SIGN = "rendering..."  # first in the status line while the picture is stale


class Scene:
    """A volume, its segmentation surface, three slices and an outline in a plotter's renderer.

    Parameters
    ----------
    image : pyvista.ImageData
        HU volume, e.g. from :func:`spinevtk.read_dicom`.
    plotter : pyvista.Plotter
        Where the scene is drawn (its renderer and render window).
    mask : pyvista.ImageData or VertebraLevels, optional
        A segmentation; gives the "surface" layer, the modes that colour it, and the label
        :meth:`probe` reports. Vertebra levels (:func:`~spinevtk.label_vertebrae`) also give
        the level's name under the mouse, and ``spine_color`` shows each level in its colour.
    tf, mode, skip, **params
        As for :class:`spinevtk.SpineVolume`; without ``tf`` and ``mode`` the default look
        (:func:`spinevtk.render.look.default_look`, as :func:`spinevtk.render_png` has it): the
        bones through transparent soft tissue, the spine in colour where ``mask`` is given, under
        the light kit (the plotter's lights are replaced by it).
    view : str
        Initial named view (see :data:`spinevtk.render.VIEWS`).
    interactive_quality : dict
        Parameters used while the camera moves (level of detail); the still frame uses the
        others. Default: step 3 voxels, image sample distance 4 to start from.
    interactive_fps : float or None
        The frame rate the moving frames are held to: the image sample distance follows the
        measured frame time (:mod:`spinevtk.viewer.detail`); None keeps ``interactive_quality``.
    """

    def __init__(
        self,
        image,
        plotter,
        *,
        mask=None,
        tf=None,
        mode=None,
        skip="auto",
        view="anterior",
        interactive_quality=None,
        interactive_fps=INTERACTIVE_FPS,
        **params,
    ):
        self.image = image
        self.plotter = plotter
        self.levels = mask if _is_levels(mask) else None
        self._straightened: dict = {}  # the CPR panel's straightened spine per width: made when first shown
        self._cpr_panels: dict = {}
        self._cpr_view = cpr_link.CPR_VIEWS[0]
        self.mask = mask.image if self.levels is not None else mask
        look = default_look(mode, mask)
        self.plotter.set_background(look.background)
        apply_lighting(self.plotter.renderer, look.lighting)
        if self.levels is not None and look.mode == "spine_color":
            params.setdefault("levels", 1.0)
        options = look.volume_options({"tf": tf, "mode": mode, "mask": self.mask, "skip": skip, **params})
        self.volume = SpineVolume(image, **options)
        self.plotter.renderer.AddVolume(self.volume.actor)
        self.actors = {"volume": self.volume.actor}
        self._add_layers()
        self._detail = MovingDetail(
            self.plotter.ren_win,
            self.volume,
            dict(interactive_quality or INTERACTIVE_QUALITY),
            interactive_fps,
        )
        self._still_quality: dict | None = None
        self.render_when_still = True
        self.busy = False  # the picture is stale (a change is being drawn): the status lines say so
        self.clip_plane: tuple | None = None
        self.crop_bounds: tuple | None = None
        self._hovered: dict | None = None  # the voxel under the mouse, where a front end shows it
        self._picker = None
        self._frame_times: list[float] = []
        self._watched_styles: list = []
        self._preset = options["tf"] if isinstance(options["tf"], str) else None
        self._brightness = self.volume.get("brightness")
        self._light_intensities = [light.GetIntensity() for light in self._lights()]
        self._light_setups = [
            (light.GetLightType(), light.GetPosition(), light.GetFocalPoint()) for light in self._lights()
        ]
        self.light = dict(HEADLIGHT)
        self.plotter.add_axes(xlabel="L", ylabel="P", zlabel="S")  # the world is patient LPS
        self.set_view(view)
        self.plotter.renderer.AddObserver("EndEvent", self._record_frame)
        self.plotter.renderer.AddObserver("StartEvent", self._before_frame)

    def attach_interactor(self, interactor) -> None:
        """Lower quality while the interactor's style moves the camera, full quality after
        (once per interactor: a second call changes nothing)."""
        style = interactor.GetInteractorStyle() if interactor is not None else None
        if style is not None and style not in self._watched_styles:
            self._watched_styles.append(style)
            style.AddObserver("StartInteractionEvent", lambda *_: self.start_interaction())
            style.AddObserver("EndInteractionEvent", lambda *_: self.end_interaction())

    # ------------------------------------------------------------- layers and views
    def _add_layers(self) -> None:
        outline = self.plotter.add_mesh(oriented_outline(self.image), color="white", line_width=1)
        self._slices = self.image.slice_orthogonal()
        self.slice_point = tuple(self.image.center)
        window = _window(self.image)
        slice_actors = self.plotter.add_mesh(
            self._slices, cmap="gray", clim=window, show_scalar_bar=False, lighting=False
        )  # grey levels as the window gives them, unlit
        self.actors["outline"], self.actors["slices"] = outline, slice_actors
        if self.mask is not None:
            from ..segment import mask_to_surface

            mask = self.mask if self.levels is None else _binary(self.mask)
            self.actors["surface"] = self.plotter.add_mesh(
                mask_to_surface(mask), color=(1.0, 0.75, 0.45), opacity=0.6, smooth_shading=True
            )
        for name in ("outline", "slices", "surface"):
            if name in self.actors:
                self.actors[name].SetVisibility(name == "outline")

    def show_level_names(self, visible: bool = True) -> None:
        """Write each vertebra's name beside it for the current camera (``mask=`` vertebra levels;
        see :func:`spinevtk.render.labels.add_level_labels`); False removes them."""
        from ..render.labels import add_level_labels

        for actor in self.actors.pop("level_names", []):
            self.plotter.renderer.RemoveActor(actor)
        if not visible:
            return
        if self.levels is None:
            raise ParameterError("level names need mask= vertebra levels (spinevtk.label_vertebrae)")
        self.actors["level_names"] = add_level_labels(self.plotter.renderer, self.levels)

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

    # ------------------------------------------------------------- the CPR panel, linked
    @property
    def straightened(self):
        """The straightened spine of the scene's levels (:func:`spinevtk.straighten`), made on
        first use: only the few mm across the canal that the CPR panel's thin sagittal plane
        needs (:data:`~spinevtk.viewer.cpr_link.CPR_WIDTH_MM`), as wide as the bodies for its
        other views. Needs ``mask=`` vertebra levels."""
        return cpr_link.straightened_for(self)

    @property
    def cpr_view(self) -> tuple:
        """The CPR panel's view: (plane, slab), plane "sagittal" or "coronal", slab "thin", "mip"
        or "average" (:data:`~spinevtk.render.cpr.SLAB_MM` across the plane)."""
        return self._cpr_view

    @cpr_view.setter
    def cpr_view(self, view) -> None:
        try:
            plane, slab = view
        except (TypeError, ValueError):
            plane, slab = view, None
        view = cpr_link.view_of(plane, slab)
        if view != self._cpr_view:
            self._cpr_view = view
            self._cpr_view_changed()

    def _cpr_view_changed(self) -> None:
        """A front end's panel shows the new view (the desktop's redraws its picture)."""

    def next_cpr_view(self) -> tuple:
        """The CPR panel's next view of :data:`~spinevtk.viewer.cpr_link.CPR_VIEWS` (after the
        last, the first); returns it."""
        views = cpr_link.CPR_VIEWS
        self.cpr_view = views[(views.index(self._cpr_view) + 1) % len(views)]
        return self._cpr_view

    def cpr_panel(self, height_px: int = cpr_link.CPR_PANEL_HEIGHT_PX):
        """The CPR panel's picture: the straightened plane of :attr:`cpr_view` with the level
        names (:class:`~spinevtk.render.cpr.CprPanel`; made once per view and height)."""
        return cpr_link.panel_for(self, height_px)

    def cpr_pick(self, pixel=None, cpr_mm=None, height_px: int = cpr_link.CPR_PANEL_HEIGHT_PX) -> dict:
        """What lies under a click on the CPR panel.

        Parameters
        ----------
        pixel : (float, float), optional
            (column, row) of the panel's picture at ``height_px`` (rows from the top).
        cpr_mm : (float, float, float), optional
            Or the straightened image's (x, y, z) mm.

        Returns
        -------
        dict
            ``cpr_mm``, ``patient_mm`` (LPS) and ``level``: the level's name (its label value
            where unnamed) under the click, or in the names' gutter the name nearest it; None
            off the levels.
        """
        return cpr_link.pick(self, pixel, cpr_mm, height_px)

    def click_cpr(self, pixel=None, cpr_mm=None, height_px: int = cpr_link.CPR_PANEL_HEIGHT_PX) -> dict:
        """A click on the CPR panel: :meth:`focus_level` on the level under it, else
        :meth:`focus_point` on the patient point under it. Returns :meth:`cpr_pick`'s dict."""
        picked = self.cpr_pick(pixel, cpr_mm, height_px)
        if picked["level"] is not None:
            self.focus_level(picked["level"])
        else:
            self.focus_point(picked["patient_mm"])
        return picked

    def cpr_focus_pixel(self, height_px: int = cpr_link.CPR_PANEL_HEIGHT_PX) -> tuple:
        """The (column, row) of the CPR panel's picture where the slices cross (their point
        carried onto the straightened plane): where the front ends mark the focus."""
        cpr_point = self.straightened.from_patient(self.slice_point)
        return self.cpr_panel(height_px).to_pixel(cpr_point)

    def focus_level(self, name) -> None:
        """Centre the camera on a level (its centroid, patient mm) and put the slices through it."""
        self.focus_point(cpr_link.level_centre(self, name))

    def focus_point(self, point_mm) -> None:
        """Centre the camera on ``point_mm`` (patient mm; its direction and distance kept) and put
        the three slices through it (held inside the image's bounds)."""
        cpr_link.focus_point(self, point_mm)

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

    def remove_clip_plane(self) -> None:
        """No clip plane (the crop box stays)."""
        self.clip_plane = None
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
        if self.levels is not None and kwargs.get("mode") == "spine_color":
            kwargs.setdefault("levels", 1.0)  # a level map: each vertebra in its colour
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

    # ------------------------------------------------------------- lens, light, transfer function
    def set_lens(
        self,
        center=None,
        radius=None,
        mode="edge",
        context_opacity=None,
        context_saturation=None,
        edge_weight=None,
    ):
        """The magic lens: ``mode`` inside a sphere (patient mm), the main mode faded outside."""
        self.volume.set_lens(center, radius, mode, context_opacity, context_saturation, edge_weight)

    def clear_lens(self) -> None:
        self.volume.clear_lens()

    def set_light(self, azimuth: float = 0.0, elevation: float = 0.0, intensity: float = 1.0) -> None:
        """Light direction relative to the viewer (degrees) and intensity, applied on every frame.

        Modes spinevtk shades take the direction as their light; for VTK's own lighting (phong,
        the slices, the surface) the renderer's key light is put there, the other lights stay.
        ``intensity`` scales the renderer's lights, and the shaded colour (``brightness``) in the
        modes spinevtk shades. Azimuth and elevation 0 give back the renderer's own lights.
        """
        set_scene_light(self, azimuth, elevation, intensity)

    def _apply_brightness(self) -> None:
        apply_brightness(self)

    def _lights(self):
        return renderer_lights(self.plotter.renderer)

    def _aim_light(self, *_):
        aim_light(self)

    def set_preset(self, name: str) -> None:
        """A transfer-function preset by name (see :func:`spinevtk.transfer_presets`)."""
        self.set(tf=name)
        self._preset = name

    def set_transfer_function(self, tf: TransferFunction) -> None:
        """A transfer function of one's own (the status line then says preset "custom")."""
        self.set(tf=tf)
        self._preset = None

    @property
    def preset(self) -> str | None:
        """The preset shown, or None for a transfer function of one's own."""
        return self._preset

    def set_colormap(self, name: str, opacity=None) -> None:
        """Colours from a colour map by name (grayscale, rainbow, bone, any matplotlib map), keeping
        the current opacity curve unless ``opacity`` is given: a sequence of opacities in [0, 1]
        spread evenly over the image's value range."""
        if opacity is not None:
            try:
                opacity = np.asarray(opacity, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                opacity = np.array([np.nan])
            if opacity.size < 2 or not (
                np.isfinite(opacity).all() and (opacity >= 0).all() and (opacity <= 1).all()
            ):
                raise ParameterError("opacity must be a sequence of at least two opacities in [0, 1]")
        current = self.volume.transfer_function.in_units(self.volume.scalar_range)
        low, high = self.volume.scalar_range
        colours = TransferFunction.from_colormap(name, units="HU", scalar_range=(low, high), n=16)
        xs = sorted({p.x for p in current.points} | {p.x for p in colours.points})
        alphas = (
            current.opacity_at(np.asarray(xs))
            if opacity is None
            else np.interp(xs, np.linspace(low, high, len(opacity)), opacity)
        )
        tf = TransferFunction(
            [(x, tuple(float(c) for c in colours.color_at(x)), float(a)) for x, a in zip(xs, alphas)],
            units="HU",
        )
        self.set(tf=tf)

    def next_preset(self) -> str:
        from ..transfer import transfer_presets

        names = transfer_presets()
        self._preset = (
            names[(names.index(self._preset) + 1) % len(names)] if self._preset in names else names[0]
        )
        self.set_preset(self._preset)
        return self._preset

    # ------------------------------------------------------------- level of detail
    @property
    def interactive_quality(self) -> dict:
        """The moving frames' parameters now (the sample distance as the frame rate has set it)."""
        return self._detail.quality

    @interactive_quality.setter
    def interactive_quality(self, quality: dict) -> None:
        self._detail.reset(quality)

    @property
    def interactive_fps(self) -> float | None:
        """The frame rate the moving frames are held to (None: fixed ``interactive_quality``)."""
        return self._detail.target_fps

    @property
    def moving_frame_times_s(self) -> list[float]:
        """How long the last moving frames took (seconds, latest last)."""
        return list(self._detail.frame_times_s)

    @property
    def moving(self) -> bool:
        """Whether the camera is moving: between :meth:`start_interaction` and
        :meth:`end_interaction`, the frames drawn at the moving quality."""
        return self._still_quality is not None

    def start_interaction(self) -> None:
        """While the mouse moves: the cheaper parameters of ``interactive_quality``, held to
        ``interactive_fps``, without multisampling."""
        if self._still_quality is None:
            self._still_quality = self._detail.start()

    def end_interaction(self) -> None:
        """Back to full quality, and one still frame (unless :attr:`render_when_still` is off:
        the web front end's server renders the still frame itself, at full size)."""
        if self._still_quality is not None:
            still, self._still_quality = self._still_quality, None
            self._detail.stop(still)
            if self.render_when_still:
                self.plotter.render()

    # ------------------------------------------------------------- stale frames: the busy sign
    def mark_stale(self) -> None:
        """A change under way (a transfer function dragged, a window resized): the busy sign in
        the status line and the moving quality's quick frames until :meth:`end_stale`."""
        if not self.busy:
            self.busy = True
            self.start_interaction()

    def end_stale(self) -> None:
        """The change is done: the sign goes, and the still frame is drawn (as after a move)."""
        if self.busy:
            self.busy = False
            self.end_interaction()

    def redraw_stale(self) -> None:
        """After a change that makes the picture stale (a mode switch, a preset): first a quick
        frame at the moving quality with the busy sign, then the still frame."""
        if self._still_quality is not None:  # the camera is moving: its own frames follow
            self.plotter.render()
            return
        self.mark_stale()
        self.plotter.render()
        self.end_stale()
        if not self.render_when_still:
            self.plotter.render()

    # ------------------------------------------------------------- the voxel under a point, pictures
    def probe(self, point) -> dict | None:
        """The voxel nearest a patient position (LPS mm).

        Returns
        -------
        dict or None
            ``index`` (i, j, k), ``position_mm`` (its centre), ``value`` and ``units`` (HU for
            CT), ``label``: the segmentation's value there (0 outside it; None without
            ``mask=``), and with vertebra levels ``level``: the level's name ("L3"; its number
            where unnamed; None outside the spine). None outside the image. Both front ends' status lines show this dict
            through :func:`describe_voxel`.
        """
        return probe_voxel(self, point)

    def readout_at(self, x: int, y: int) -> dict | None:
        """:meth:`probe` at the first visible point under display pixel (x, y): where the
        volume's opacity passes 0.05 (clipping respected), or a slice or surface hit first."""
        return pick_voxel(self, x, y)

    def status_text(self) -> str:
        """What the status line says now."""
        parts = [
            f"mode {self.volume.mode.name}",
            f"preset {self._preset or 'custom'}",
            f"step {self.volume.get('step_size'):g}  sampling {self.volume.get('image_sample_distance'):g}",
        ]
        if self._still_quality is not None and self._frame_times:
            parts.append(f"{1.0 / np.median(self._frame_times[-5:]):.1f} fps")
        if self._hovered is not None:
            parts.append(describe_voxel(self._hovered, index=False))
        if self.busy:
            parts.insert(0, BUSY_SIGN)
        return "   |   ".join(parts)

    def pixels(self) -> np.ndarray:
        """Render the scene as it is now and return its RGB pixels."""
        self.plotter.render()
        pixels = self.plotter.screenshot(None, return_img=True)
        self.volume.check()
        return pixels

    def screenshot(self, path) -> np.ndarray:
        """Render and write a PNG atomically; returns the pixels."""
        from ..render.offscreen import _write_png

        pixels = self.pixels()
        with atomic_path(path) as tmp:
            _write_png(tmp, pixels)
        return pixels

    # ------------------------------------------------------------- sessions
    def state(self) -> dict:
        """Everything needed to draw the same picture again, as plain JSON-able data."""
        return scene_state(self)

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
        apply_scene_state(self, state)

    # ------------------------------------------------------------- wiring
    def _before_frame(self, renderer, event) -> None:
        if self.light["azimuth"] or self.light["elevation"]:  # the light turns with the camera
            self._aim_light()

    def _record_frame(self, renderer, event) -> None:
        self._frame_times = (self._frame_times + [renderer.GetLastRenderTimeInSeconds()])[-20:]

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


def _plane(origin, normal) -> vtkPlane:
    plane = vtkPlane()
    plane.SetOrigin(*np.asarray(origin, dtype=float))
    plane.SetNormal(*np.asarray(normal, dtype=float))
    return plane
