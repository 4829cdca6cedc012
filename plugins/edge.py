"""Edge enhancement: boundaries (strong gradients) brightened and made more opaque."""

from spinevtk.render.modes import Mode

from ._common import NORMAL_GLSL

MODE = Mode(
    name="edge",
    doc="Lambert shading with the common edge enhancement turned up: where the gradient exceeds "
    "`gradient_threshold` the colour moves toward white by `edge_weight` (0.6 here) and the "
    "opacity grows by `edge_enhancement`.",
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float lambert = abs(dot(n, toLight));
  return vec4(color * (u_ambient + (1.0 - u_ambient) * lambert), alpha);
""",
    defaults=(("edge_weight", 0.6),),
    controls=("edge_weight", "gradient_threshold", "edge_enhancement"),
)
