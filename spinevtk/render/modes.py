"""Rendering modes as data: GLSL snippets and parameter specifications, found through entry points.

A mode is a :class:`Mode`; packages register theirs under the entry-point group
``spinevtk.modes`` (``name = "package.module:MODE"``). The renderer knows no mode by name.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from importlib.metadata import entry_points

from ..errors import ParameterError, SpinevtkWarning

__all__ = ["Parameter", "Mode", "modes", "get_mode", "COMMON_PARAMETERS", "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "spinevtk.modes"


@dataclass(frozen=True)
class Parameter:
    """One user-facing rendering parameter.

    Attributes
    ----------
    name : str
        Keyword used in ``SpineVolume(..., name=value)`` and ``vol.set(name=value)``.
    default, minimum, maximum : float
        Default value and the closed range accepted.
    doc : str
        What it does, with its unit.
    target : str
        "uniform": only the GLSL uniform ``u_<name>`` (changed without recompiling); "python":
        also handled by the volume object (transfer function, property, mapper). Every
        parameter is available to shaders as ``u_<name>``.
    """

    name: str
    default: float
    minimum: float
    maximum: float
    doc: str
    target: str = "uniform"

    def check(self, value) -> float:
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"{self.name} must be a number, got {value!r}") from None
        if not (self.minimum <= number <= self.maximum):
            raise ParameterError(
                f"{self.name} must lie in [{self.minimum:g}, {self.maximum:g}], got {value!r}"
            )
        return number

    @property
    def uniform(self) -> str:
        return f"u_{self.name}"


@dataclass(frozen=True)
class Mode:
    """A rendering mode.

    Attributes
    ----------
    name, doc : str
    parameters : tuple of Parameter
        The mode's own parameters (the common ones are added by the renderer).
    shade : str or None
        GLSL body of ``vec4 spinevtk_shade(vec3 color, float alpha, vec3 gradient,
        float value, vec3 toEye, vec3 toLight)`` returning the sample's colour and opacity
        (not premultiplied). ``gradient`` is the central-difference gradient of the scalar in HU
        per mm (the zero vector in flat regions), ``value`` the sample in image units, ``toEye``
        and ``toLight`` unit vectors in the volume's data frame. None keeps VTK's own shading.
    declarations : str
        Extra GLSL functions the body uses.
    blend : {"composite", "maximum", "average"}
        VTK blend mode.
    vtk_shading : bool
        Whether VTK computes gradients (``gradient`` is zero without). VTK's own lighting, with the
        ambient/diffuse/specular/shininess parameters, is used only by modes without ``shade``;
        a mode with ``shade`` reads the ``u_`` uniforms it wants.
    skip_rule : {"opacity", "above_visible", "visible_span", "none"}
        Which samples empty-space skipping may leap over: those with zero opacity (composite),
        those below the lowest visible value (maximum projections), those outside the span from
        the lowest to the highest visible value (average projections), or none.
    """

    name: str
    doc: str
    parameters: tuple[Parameter, ...] = ()
    shade: str | None = None
    declarations: str = ""
    blend: str = "composite"
    vtk_shading: bool = True
    skip_rule: str = "opacity"
    uses_mask: bool = False
    """The shade function reads ``g_spinevtkInMask`` (1.0 inside the segmentation, else 0.0);
    the volume then needs ``mask=``."""
    defaults: tuple[tuple[str, float], ...] = ()
    """This mode's defaults for common parameters, e.g. ``(("edge_weight", 0.6),)``."""
    controls: tuple[str, ...] = ()
    """Common parameters this mode is about: the viewer gives them sliders beside its own."""

    def default(self, parameter: Parameter) -> float:
        """The value ``parameter`` takes in this mode until the user sets it."""
        return dict(self.defaults).get(parameter.name, parameter.default)


COMMON_PARAMETERS = (
    Parameter("step_size", 0.5, 0.05, 4.0, "ray step in voxels of the finest spacing", "python"),
    Parameter("image_sample_distance", 1.0, 0.5, 16.0, "pixels per ray along each screen axis", "python"),
    Parameter("max_steps", 4096, 1, 100000, "largest number of samples per ray"),
    Parameter(
        "termination_opacity",
        1.0 - 1.0 / 255.0,
        0.5,
        1.0,
        "accumulated opacity at which a ray stops (early ray termination; VTK's own is 1 - 1/255)",
    ),
    Parameter(
        "density_threshold",
        0.0,
        0.0,
        1.0,
        "normalized intensity (0..1 of the image's range) below which samples are transparent",
        "python",
    ),
    Parameter(
        "ambient", 0.2, 0.0, 1.0, "ambient light coefficient (every mode that lights samples)", "python"
    ),
    Parameter("diffuse", 0.8, 0.0, 2.0, "diffuse light coefficient (phong, max_lighting)", "python"),
    Parameter("specular", 0.3, 0.0, 2.0, "specular light coefficient (phong, max_lighting)", "python"),
    Parameter("shininess", 20.0, 1.0, 128.0, "specular exponent (phong, max_lighting)", "python"),
    Parameter("brightness", 1.0, 0.0, 4.0, "multiplies the shaded colour"),
    Parameter("contrast", 1.0, 0.0, 4.0, "scales the colour about mid grey"),
    Parameter("saturation", 1.0, 0.0, 2.0, "0 grey, 1 unchanged, 2 doubled"),
    Parameter("color_shift", 0.0, -0.5, 0.5, "hue rotation in turns"),
    Parameter("translucency", 0.0, 0.0, 0.95, "fraction of every sample's opacity taken away"),
    # the paper's edge enhancement, on top of any mode with a gradient (not unshaded, mip, aip)
    Parameter(
        "edge_weight", 0.0, 0.0, 1.0, "how far edge samples move toward white (0: no edge enhancement)"
    ),
    Parameter("gradient_threshold", 100.0, 0.0, 5000.0, "gradient magnitude (HU/mm) where edges start"),
    Parameter("edge_enhancement", 2.0, 0.0, 10.0, "opacity gain on edges (1 + enhancement at a full edge)"),
)


def modes() -> list[str]:
    """Names of the registered rendering modes, sorted."""
    return sorted(_registry())


def get_mode(name: str) -> Mode:
    """The :class:`Mode` registered as ``name``.

    Parameters
    ----------
    name : str
        A name from :func:`modes` (an entry point of the ``spinevtk.modes`` group).
    """
    registry = _registry()
    if name not in registry:
        raise ParameterError(f"unknown mode {name!r}; registered modes: {', '.join(sorted(registry))}")
    return registry[name]


_CACHE: dict[str, Mode] | None = None


def _registry() -> dict[str, Mode]:
    """Every mode registered under the entry-point group; a broken plugin is left out with a
    warning that names it, so that one bad package does not take every mode down with it."""
    global _CACHE
    if _CACHE is None:
        found = {}
        for point in entry_points(group=ENTRY_POINT_GROUP):
            try:
                mode = point.load()
            except Exception as exc:  # a third-party import error of any kind
                _warn_plugin(point, f"could not be imported ({type(exc).__name__}: {exc})")
                continue
            if not isinstance(mode, Mode):
                _warn_plugin(point, f"is a {type(mode).__name__}, not a spinevtk Mode")
            elif mode.name != point.name:
                _warn_plugin(
                    point, f"holds the mode {mode.name!r}; the entry point's name must be the mode's"
                )
            else:
                found[point.name] = mode
        _CACHE = found
    return _CACHE


def _warn_plugin(point, problem: str) -> None:
    warnings.warn(
        f"rendering mode {point.name!r} ({point.value}, entry point group {ENTRY_POINT_GROUP}) "
        f"{problem}; it is left out",
        SpinevtkWarning,
        stacklevel=3,
    )
