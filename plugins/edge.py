"""Edge enhancement: boundaries (strong gradients) brightened and made more opaque."""

from spinevtk.render.modes import Mode, Parameter

from ._common import NORMAL_GLSL

MODE = Mode(
    name="edge",
    doc="Lambert shading; where the gradient exceeds the threshold the colour moves toward white "
        "by `edge_weight` and the opacity grows by `edge_enhancement`.",
    parameters=(
        Parameter("edge_weight", 0.6, 0.0, 1.0, "how far edge samples move toward white"),
        Parameter("gradient_threshold", 100.0, 0.0, 5000.0, "gradient magnitude (HU/mm) where edges start"),
        Parameter("edge_enhancement", 2.0, 0.0, 10.0, "opacity gain on edges (1 + enhancement at full edge)"),
    ),
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float lambert = abs(dot(n, toLight));
  float edge = clamp((length(gradient) - u_gradient_threshold) / max(u_gradient_threshold, 1.0), 0.0, 1.0);
  vec3 lit = color * (u_ambient + (1.0 - u_ambient) * lambert);
  return vec4(mix(lit, vec3(1.0), u_edge_weight * edge), clamp(alpha * (1.0 + u_edge_enhancement * edge), 0.0, 1.0));
""",
)
