"""The scene's light: a direction relative to the viewer and an intensity, for VTK's own lighting
(the renderer's key light turned there) and for the modes spinevtk shades (a uniform)."""

from __future__ import annotations

import numpy as np
from vtkmodules.vtkRenderingCore import VTK_LIGHT_TYPE_SCENE_LIGHT

from ..errors import ParameterError

__all__ = ["set_scene_light", "aim_light", "apply_brightness", "renderer_lights"]


def set_scene_light(scene, azimuth: float, elevation: float, intensity: float) -> None:
    """:meth:`Scene.set_light <spinevtk.viewer.Scene.set_light>` of ``scene``."""
    try:
        values = np.array([azimuth, elevation, intensity], dtype=float)
    except (TypeError, ValueError):
        values = np.array([np.nan])
    if not (np.isfinite(values).all() and values[-1] >= 0):
        raise ParameterError("light: azimuth and elevation in degrees, intensity >= 0")
    scene.light = {"azimuth": float(azimuth), "elevation": float(elevation), "intensity": float(intensity)}
    for light, base in zip(renderer_lights(scene.plotter.renderer), scene._light_intensities):
        light.SetIntensity(base * intensity)
    turn_renderer_lights(scene)
    apply_brightness(scene)
    aim_light(scene)


def turn_renderer_lights(scene) -> None:
    """The same direction for VTK's own lighting (phong, slices, surface): the key light (the
    brightest of the viewer's lights; the fill, back and head lights stay) is put at that
    direction from the viewer, in camera space (x right, y up, z toward the viewer)."""
    lights = renderer_lights(scene.plotter.renderer)
    movable = [n for n, (kind, _, _) in enumerate(scene._light_setups) if kind != VTK_LIGHT_TYPE_SCENE_LIGHT]
    if not movable or len(lights) != len(scene._light_setups):
        return
    key = max(movable, key=lambda n: scene._light_intensities[n])
    light, (kind, position, focal) = lights[key], scene._light_setups[key]
    if scene.light["azimuth"] == 0 and scene.light["elevation"] == 0:
        light.SetLightType(kind)  # the renderer's own lights, as they were
        light.SetPosition(*position)
        light.SetFocalPoint(*focal)
        return
    az, el = np.radians(scene.light["azimuth"]), np.radians(scene.light["elevation"])
    light.SetLightTypeToCameraLight()
    light.SetFocalPoint(0.0, 0.0, 0.0)
    light.SetPosition(np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az))


def apply_brightness(scene) -> None:
    """Effective brightness: the user's, times the light intensity in the modes spinevtk shades."""
    gain = scene.light["intensity"] if scene.volume.mode.shade is not None else 1.0
    scene.volume.set(brightness=min(4.0, scene._brightness * gain))


def renderer_lights(renderer) -> list:
    """The renderer's lights, in order."""
    lights = renderer.GetLights()
    lights.InitTraversal()
    return [lights.GetNextItem() for _ in range(lights.GetNumberOfItems())]


def aim_light(scene, *_) -> None:
    """The light's direction for the modes spinevtk shades: a headlight, or turned from the camera."""
    if scene.light["azimuth"] == 0 and scene.light["elevation"] == 0:
        scene.volume.set_light(None)  # a headlight: exactly the view direction
        return
    camera = scene.plotter.renderer.GetActiveCamera()
    back = -np.asarray(camera.GetDirectionOfProjection())
    up = np.asarray(camera.GetViewUp())
    right = np.cross(-back, up)
    az, el = np.radians(scene.light["azimuth"]), np.radians(scene.light["elevation"])
    scene.volume.set_light(np.cos(el) * (np.cos(az) * back + np.sin(az) * right) + np.sin(el) * up)
