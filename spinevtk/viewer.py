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

from ._files import atomic_path
from .errors import ParameterError
from .render import SpineVolume, modes, set_view
from .transfer import TransferFunction

__all__ = ["Viewer", "view", "KEYS"]

# keys the viewer binds (PyVista keeps its own: q quit, r reset camera, v isometric, ...)
KEYS = {
    "m": "next rendering mode",
    "k": "clip plane on/off",
    "x": "crop box on/off",
    "n": "slices on/off",
    "o": "outline on/off",
    "g": "segmentation surface on/off",
    "h": "volume on/off (slices alone)",
    "i": "fps and memory readout on/off",
    "P": "screenshot (spinevtk-<time>.png)",
    "1": "anterior view", "2": "posterior view", "3": "left view", "4": "right view",
    "5": "superior view", "6": "inferior view",
}
_VIEW_KEYS = dict(zip("123456", ("anterior", "posterior", "left", "right", "superior", "inferior")))
LAYERS = ("volume", "surface", "slices", "outline")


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
        others. Default: step 2 voxels, image sample distance 4.
    window_size, off_screen
        For a new plotter.
    """

    def __init__(self, image, plotter=None, *, mask=None, tf="ct-bone", mode="phong", skip="auto",
                 view="anterior", interactive_quality=None, window_size=(800, 800), off_screen=None, **params):
        self.image = image
        self.plotter = plotter or pv.Plotter(window_size=tuple(window_size), off_screen=off_screen)
        self.plotter.set_background("black")
        self.mask = mask
        self.volume = SpineVolume(image, tf=tf, mode=mode, mask=mask, skip=skip, **params)
        self.plotter.renderer.AddVolume(self.volume.actor)
        self.actors = {"volume": self.volume.actor}
        self._add_layers()
        # measured on llvmpipe at 800x800, 40x512x512: 22 fps while moving (spinevtk bench)
        self.interactive_quality = dict(interactive_quality or {"step_size": 2.0, "image_sample_distance": 4.0})
        self._still_quality: dict | None = None
        self.clip_plane: tuple | None = None
        self.crop_bounds: tuple | None = None
        self._readout = None
        self._frame_times: list[float] = []
        self.plotter.add_axes(xlabel="L", ylabel="P", zlabel="S")  # the world is patient LPS
        self.set_view(view)
        self._bind()

    # ------------------------------------------------------------- layers and views
    def _add_layers(self) -> None:
        outline = self.plotter.add_mesh(self.image.outline(), color="white", line_width=1)
        slices = self.image.slice_orthogonal()
        window = _window(self.image)
        slice_actors = self.plotter.add_mesh(slices, cmap="gray", clim=window, show_scalar_bar=False,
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

    def layer_visible(self, name: str) -> bool:
        return name in self.actors and bool(self.actors[name].GetVisibility())

    def set_view(self, name: str, zoom: float = 1.0) -> None:
        """A named view in patient terms: anterior, posterior, left, right, superior, inferior."""
        set_view(self.plotter.renderer, self.volume.actor.GetBounds(), name, zoom)
        self.plotter.camera_set = True

    # ------------------------------------------------------------- clipping
    def set_clip_plane(self, origin=None, normal=(1.0, 0.0, 0.0)) -> None:
        """Cut the volume with a plane (patient mm); the half the normal points to stays."""
        origin = np.asarray(self.image.center if origin is None else origin, dtype=float)
        normal = np.asarray(normal, dtype=float)
        if normal.shape != (3,) or not np.isfinite(normal).all() or np.linalg.norm(normal) == 0:
            raise ParameterError(f"normal must be a non-zero 3-vector, got {normal!r}")
        self.clip_plane = (tuple(origin), tuple(normal / np.linalg.norm(normal)))
        self._apply_clipping()

    def set_crop(self, bounds=None) -> None:
        """Keep only a box (xmin, xmax, ymin, ymax, zmin, zmax) in patient mm; None removes it."""
        if bounds is not None:
            bounds = tuple(float(v) for v in bounds)
            if len(bounds) != 6 or any(bounds[2 * i] >= bounds[2 * i + 1] for i in range(3)):
                raise ParameterError(f"bounds must be (xmin, xmax, ymin, ymax, zmin, zmax), got {bounds!r}")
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
        if self._still_quality is not None:  # moving: remember still-frame values, keep the LOD ones
            for name in self.interactive_quality:
                if name in kwargs:
                    self._still_quality[name] = kwargs.pop(name)
        self.volume.set(**kwargs)

    def next_mode(self) -> str:
        names = modes()
        if self.mask is None:
            names = [n for n in names if n != "spine_color"]
        current = self.volume.mode.name
        following = names[(names.index(current) + 1) % len(names)] if current in names else names[0]
        self.set(mode=following)
        return following

    def add_parameter_sliders(self) -> list:
        """One slider per parameter of the current mode, from the plugin's own specification."""
        sliders = []
        for n, parameter in enumerate(self.volume.mode.parameters):
            sliders.append(self.plotter.add_slider_widget(
                lambda value, name=parameter.name: self.set(**{name: value}),
                (parameter.minimum, parameter.maximum), value=self.volume.get(parameter.name),
                title=parameter.name, pointa=(0.02, 0.92 - 0.09 * n), pointb=(0.3, 0.92 - 0.09 * n),
                style="modern"))
        return sliders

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
        return f"{self.volume.mode.name}  {fps:.1f} fps  {rss:.0f} MB"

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
            "parameters": {p.name: self.volume.get(p.name) for p in self.volume.parameters},
            "skip": self.volume._skip,
            "clip_plane": None if self.clip_plane is None else [list(v) for v in self.clip_plane],
            "crop": None if self.crop_bounds is None else list(self.crop_bounds),
            "layers": {name: self.layer_visible(name) for name in LAYERS if name in self.actors},
            "window_size": list(self.plotter.window_size),
        }

    def save_state(self, path) -> None:
        with atomic_path(path) as tmp:
            Path(tmp).write_text(json.dumps(self.state(), indent=2))

    def apply_state(self, state) -> None:
        """Restore a :meth:`state` (a dict, or a path to a saved JSON file)."""
        if not isinstance(state, dict):
            try:
                state = json.loads(Path(state).read_text())
            except (OSError, ValueError) as exc:
                raise ParameterError(f"cannot read the session {state}: {exc}") from None
        try:
            self.volume.set(mode=state["mode"], tf=TransferFunction.from_dict(state["transfer_function"]),
                            skip=state.get("skip", "auto"))
            self.volume.set(**state["parameters"])
            plane = state.get("clip_plane")
            self.clip_plane = None if plane is None else (tuple(plane[0]), tuple(plane[1]))
            self.crop_bounds = None if state.get("crop") is None else tuple(state["crop"])
            self._apply_clipping()
            for name, visible in state.get("layers", {}).items():
                if name in self.actors:
                    self.show_layer(name, visible)
            camera, saved = self.plotter.renderer.GetActiveCamera(), state["camera"]
        except (KeyError, TypeError, IndexError) as exc:
            raise ParameterError(f"the session lacks or mangles {exc}") from None
        camera.SetPosition(*saved["position"])
        camera.SetFocalPoint(*saved["focal_point"])
        camera.SetViewUp(*saved["view_up"])
        camera.SetViewAngle(saved["view_angle"])
        camera.SetParallelProjection(saved["parallel"])
        camera.SetParallelScale(saved["parallel_scale"])
        self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.camera_set = True

    # ------------------------------------------------------------- wiring
    def _bind(self) -> None:
        toggles = {"k": self._toggle_clip, "x": self._toggle_crop, "n": lambda: self._toggle("slices"),
                   "o": lambda: self._toggle("outline"), "g": lambda: self._toggle("surface"),
                   "h": lambda: self._toggle("volume"), "i": self.toggle_readout, "m": self.next_mode,
                   "P": lambda: self.screenshot(f"spinevtk-{time.strftime('%Y%m%d-%H%M%S')}.png")}
        toggles.update({key: (lambda name=name: self.set_view(name)) for key, name in _VIEW_KEYS.items()})
        for key, action in toggles.items():
            self.plotter.add_key_event(key, _rendering(self.plotter, action))
        style = self.plotter.iren.interactor.GetInteractorStyle() if self.plotter.iren else None
        if style is not None:
            style.AddObserver("StartInteractionEvent", lambda *_: self.start_interaction())
            style.AddObserver("EndInteractionEvent", lambda *_: self.end_interaction())
        self.plotter.renderer.AddObserver("EndEvent", self._record_frame)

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


def view(path_or_image=None, **options) -> Viewer:
    """Open a viewer window on a DICOM path, an ImageData, or (None) the built-in phantom."""
    from .data import spine_phantom
    from .io import read_dicom
    from .segment import segment_spine

    if path_or_image is None:
        image = spine_phantom(seed=0)[0]
    elif isinstance(path_or_image, pv.ImageData):
        image = path_or_image
    else:
        image = read_dicom(path_or_image)
    options.setdefault("mask", segment_spine(image).mask)
    viewer = Viewer(image, **options)
    viewer.add_parameter_sliders()
    viewer.show()
    return viewer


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
