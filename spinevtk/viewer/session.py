"""Sessions: a scene's state as plain JSON-able data, and that state applied to a scene."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..transfer import TransferFunction, transfer_presets
from .layers import LAYERS

__all__ = ["scene_state", "apply_scene_state", "HEADLIGHT"]

HEADLIGHT = {"azimuth": 0.0, "elevation": 0.0, "intensity": 1.0}  # the light along the view


def scene_state(scene) -> dict:
    """:meth:`Scene.state <spinevtk.viewer.Scene.state>` of ``scene``."""
    camera = scene.plotter.renderer.GetActiveCamera()
    return {
        "version": 1,
        "camera": {
            "position": list(camera.GetPosition()),
            "focal_point": list(camera.GetFocalPoint()),
            "view_up": list(camera.GetViewUp()),
            "view_angle": camera.GetViewAngle(),
            "parallel": bool(camera.GetParallelProjection()),
            "parallel_scale": camera.GetParallelScale(),
        },
        "mode": scene.volume.mode.name,
        "transfer_function": scene.volume.transfer_function.to_dict(),
        "parameters": {
            **{p.name: scene.volume.get(p.name) for p in scene.volume.parameters},
            **(scene._still_quality or {}),
            "brightness": scene._brightness,
        },
        "slices": list(scene.slice_point),
        "skip": scene.volume._skip,
        "clip_plane": None if scene.clip_plane is None else [list(v) for v in scene.clip_plane],
        "crop": None if scene.crop_bounds is None else list(scene.crop_bounds),
        "layers": {name: scene.layer_visible(name) for name in LAYERS if name in scene.actors},
        "lens": scene.volume.lens,
        "light": dict(scene.light),
        "window_size": list(scene.plotter.window_size),
        "cpr_view": list(scene.cpr_view),
        "cpr_shown": bool(getattr(scene, "cpr_panel_shown", False)),
        "user_set": sorted(scene.volume._explicit),  # the rest follows each mode's defaults
    }


def apply_scene_state(scene, state: dict) -> None:
    """Apply a :func:`scene_state` to ``scene`` (no rollback: :meth:`Scene.apply_state
    <spinevtk.viewer.Scene.apply_state>` restores the previous state when this raises)."""
    saved = state["camera"]
    camera_values = [_numbers(saved[key], 3, key) for key in ("position", "focal_point", "view_up")]
    view_angle, parallel_scale = float(saved["view_angle"]), float(saved["parallel_scale"])
    tf = TransferFunction.from_dict(state["transfer_function"])
    scene.volume.set(mode=state["mode"], tf=tf, skip=state.get("skip", "auto"))
    # the status line and the page's preset name the preset the session holds, if it is one
    scene._preset = next((name for name in transfer_presets() if TransferFunction.preset(name) == tf), None)
    lens = state.get("lens")  # before the parameters: they include the lens mode's own
    if lens:
        scene.set_lens(
            lens["center"],
            lens["radius"],
            lens["mode"],
            lens["context_opacity"],
            lens["context_saturation"],
            lens.get("edge_weight"),
        )
    else:
        scene.clear_lens()
    parameters = dict(state["parameters"])
    scene.set(**parameters)  # through the viewer: the light's gain, the still frame while moving
    user_set = set(state.get("user_set", parameters))
    scene.volume._explicit = {name for name in scene.volume._explicit if name in user_set}
    if state.get("slices"):
        scene.move_slices(state["slices"])
    plane = state.get("clip_plane")
    if plane is None:
        scene.clip_plane = None
        scene._apply_clipping()
    else:
        scene.set_clip_plane(plane[0], plane[1])
    scene.set_crop(state.get("crop"))
    for name, visible in state.get("layers", {}).items():
        if name in scene.actors:
            scene.show_layer(name, bool(visible))
    camera = scene.plotter.renderer.GetActiveCamera()
    camera.SetPosition(*camera_values[0])
    camera.SetFocalPoint(*camera_values[1])
    camera.SetViewUp(*camera_values[2])
    camera.SetViewAngle(view_angle)
    camera.SetParallelProjection(bool(saved["parallel"]))
    camera.SetParallelScale(parallel_scale)
    scene.plotter.renderer.ResetCameraClippingRange()
    scene.plotter.camera_set = True
    scene.set_light(**state.get("light", HEADLIGHT))
    scene.cpr_view = tuple(state.get("cpr_view", ("sagittal", "thin")))
    shown = bool(state.get("cpr_shown", False))
    if hasattr(scene, "show_cpr_panel") and scene.levels is not None and shown != scene.cpr_panel_shown:
        scene.show_cpr_panel(shown)  # the desktop's panel


def _numbers(value, count: int, name: str) -> tuple[float, ...]:
    """``count`` finite numbers, or a ParameterError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.size != count or not np.isfinite(array).all():
        raise ParameterError(f"{name} must be {count} finite numbers, got {value!r}")
    return tuple(float(v) for v in array)
