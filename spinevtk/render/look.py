"""The default look: the one place that says what a picture looks like when nothing is asked for.

:func:`render_png`, :func:`add_volume`, ``spinevtk render``, the desktop viewer and the web
page all start from :func:`default_look`: the mode (when none is given), its transfer-function
preset, its lighting and the background. A session saved in one front end carries the mode,
transfer function, parameters and light, so it opens identically in the others.

Why ``ct-bone``
---------------
The paper's ``spine`` preset is normalized: 0.2..0.5 of the image's value range is soft tissue,
blue, at opacity 0.08 a sample. On a phantom that is a thin veil; through the 20..40 cm of soft
tissue of a real body CT the veil integrates to an opaque blue block that hides the spine.
``ct-bone`` is in HU: transparent below 150 HU (air, fat, muscle, organs, most of the blood), a
ramp to opacity 0.9 at 1200 HU (cortical bone), so on any CT in HU the rays through soft tissue
reach the background and the bones are drawn. ``spine`` stays a preset (``tf="spine"``) and
:class:`~spinevtk.SpineVolume`'s own default.

Why a light kit
---------------
The viewers draw into PyVista plotters, whose default lighting is VTK's light kit (a key, a
fill, a back light and a headlight); :func:`render_png` draws into a bare VTK window, which
without lights of its own gets one headlight (with the presets that differed too, the two were
about 14 dB apart; the lights alone, more than 5 dB below the 40 dB the front ends now agree to:
``tests/test_one_look.py``). The light kit stays the lighting of every front end: VTK's own
shading (``phong``) gets the soft fill it was tuned with, and the modes spinevtk shades take their
light direction from the viewer either way (:meth:`spinevtk.viewer.Scene.set_light`).
"""

from __future__ import annotations

from typing import NamedTuple

from ..errors import ParameterError

__all__ = ["Look", "default_look", "default_mode", "apply_lighting", "DEFAULT_PRESET", "LIGHTINGS"]

#: The transfer-function preset every mode starts from (see the module docstring).
DEFAULT_PRESET = "ct-bone"
#: Modes that start from another preset than :data:`DEFAULT_PRESET` (none today).
MODE_PRESETS: dict[str, str] = {}
#: The lightings :func:`apply_lighting` knows.
LIGHTINGS = ("light kit", "headlight")
#: The lighting every mode starts from.
DEFAULT_LIGHTING = "light kit"
#: The background, RGB in 0..1.
BACKGROUND = (0.0, 0.0, 0.0)


class Look(NamedTuple):
    """What a picture looks like by default.

    Attributes
    ----------
    mode : str or Mode
        The rendering mode.
    preset : str
        Its transfer-function preset (:func:`spinevtk.transfer_presets`).
    lighting : str
        One of :data:`LIGHTINGS`, as :func:`apply_lighting` sets it up.
    background : tuple of 3 float
        RGB in 0..1.
    parameters : dict
        Mode parameters the look sets (``levels=1`` for ``spine_color`` over vertebra levels).
    """

    mode: str
    preset: str
    lighting: str
    background: tuple
    parameters: dict

    def volume_options(self, options: dict) -> dict:
        """:class:`~spinevtk.SpineVolume` keywords: ``options`` over this look's mode, preset and
        parameters (a ``tf`` or ``mode`` of None is the look's)."""
        given = {k: v for k, v in options.items() if not (k in ("tf", "mode") and v is None)}
        return {"mode": self.mode, "tf": self.preset, **self.parameters, **given}


def default_mode(mask=None) -> str:
    """``"spine_color"`` (the spine in colour) where a mask or vertebra levels mark some voxel,
    else ``"phong"`` (the bones, shaded): an empty mask (no spine in the scan) has nothing to
    colour, and its shader would only cost time."""
    return "spine_color" if _marks_a_voxel(mask) else "phong"


def _marks_a_voxel(mask) -> bool:
    import numpy as np

    if mask is None:
        return False
    image = getattr(mask, "image", mask)  # VertebraLevels hold their label image
    values = getattr(image, "active_scalars", None)
    return values is None or bool(np.any(np.asarray(values)))


def default_look(mode: str | None = None, mask=None) -> Look:
    """The look of ``mode`` (:func:`default_mode` of ``mask`` when None).

    Parameters
    ----------
    mode : str or Mode, optional
        A registered mode's name or a :class:`~spinevtk.render.Mode`; None picks
        :func:`default_mode`.
    mask : optional
        The segmentation the picture is given: a mask, a label image, or
        :class:`~spinevtk.VertebraLevels` (whose levels ``spine_color`` then colours).

    Returns
    -------
    Look

    Examples
    --------
    >>> default_look().preset, default_look().mode
    ('ct-bone', 'phong')
    """
    if mode is None:
        mode = default_mode(mask)
    name = getattr(mode, "name", mode)  # a Mode object of one's own goes to SpineVolume as it is
    parameters = {"levels": 1.0} if name == "spine_color" and _is_level_map(mask) else {}
    preset = MODE_PRESETS.get(name, DEFAULT_PRESET) if isinstance(name, str) else DEFAULT_PRESET
    return Look(mode, preset, DEFAULT_LIGHTING, BACKGROUND, parameters)


def apply_lighting(renderer, lighting: str = DEFAULT_LIGHTING) -> None:
    """Give ``renderer`` (a ``vtkRenderer`` or PyVista's) exactly the lights of ``lighting``.

    ``"light kit"`` is VTK's ``vtkLightKit`` as PyVista's plotters add it; ``"headlight"`` one
    light at the camera. Lights already there are removed.
    """
    from vtkmodules.vtkRenderingCore import vtkLight, vtkLightKit

    if lighting not in LIGHTINGS:
        raise ParameterError(f"lighting must be one of {LIGHTINGS}, got {lighting!r}")
    renderer.RemoveAllLights()
    if lighting == "light kit":
        vtkLightKit().AddLightsToRenderer(renderer)
    else:
        light = vtkLight()
        light.SetLightTypeToHeadlight()
        renderer.AddLight(light)


def _is_level_map(mask) -> bool:
    """Vertebra levels (a VertebraLevels, or a label image with values above 1), not a 0/1 mask."""
    import numpy as np

    if mask is None:
        return False
    if hasattr(mask, "names") and hasattr(mask, "image"):
        return True
    values = getattr(mask, "active_scalars", mask)
    try:
        values = np.asarray(values)
    except (TypeError, ValueError):
        return False
    return bool(np.issubdtype(values.dtype, np.integer) and values.size and values.max() > 1)
