"""Cel shading: toon bands plus dark outlines where a surface turns away from the viewer."""

from spinevtk.render.modes import Mode, Parameter

from ._common import NORMAL_GLSL

MODE = Mode(
    name="cel",
    doc="Toon bands with black silhouettes on surfaces seen edge-on (strong gradients only).",
    parameters=(
        Parameter("levels", 3, 2, 12, "number of light bands"),
        Parameter("outline_width", 0.3, 0.0, 1.0, "|n . view| below which a surface is drawn as outline"),
    ),
    controls=("gradient_threshold",),  # the common one: the gradient (HU/mm) a surface needs for outlines
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float lambert = abs(dot(n, toLight));
  float band = min(floor(lambert * u_levels) + 1.0, u_levels) / u_levels;
  vec3 lit = color * (u_ambient + (1.0 - u_ambient) * band);
  bool outline = length(gradient) > u_gradient_threshold && abs(dot(n, toEye)) < u_outline_width;
  return vec4(outline ? vec3(0.0) : lit, alpha);
""",
)
