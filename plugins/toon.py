"""Toon shading: diffuse light quantised into a few flat bands."""

from spinevtk.render.modes import Mode, Parameter

from ._common import NORMAL_GLSL

MODE = Mode(
    name="toon",
    doc="Lambert light quantised into `levels` flat bands over an ambient floor.",
    parameters=(Parameter("levels", 4, 2, 12, "number of light bands"),),
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float lambert = abs(dot(n, toLight));
  float band = min(floor(lambert * u_levels) + 1.0, u_levels) / u_levels;
  return vec4(color * (u_ambient + (1.0 - u_ambient) * band), alpha);
""",
)
