"""Coloured spine (the paper's Fig. 9): the segmentation in its own colour, the rest faded around it."""

from spinevtk.render.modes import Mode, Parameter

from ._common import NORMAL_GLSL

MODE = Mode(
    name="spine_color",
    doc="Samples inside the segmentation (mask=) take a warm bone colour; the context keeps the "
        "transfer function's colour at `context_opacity` of its opacity. Lambert-shaded.",
    parameters=(
        Parameter("highlight", 1.0, 0.0, 1.0, "how far segmented samples move to the spine colour"),
        Parameter("context_opacity", 0.25, 0.0, 1.0, "opacity factor outside the segmentation"),
    ),
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float light = u_ambient + (1.0 - u_ambient) * abs(dot(n, toLight));
  vec3 spine = vec3(1.0, 0.62, 0.25);
  vec3 rgb = mix(color, spine, u_highlight * g_spinevtkInMask) * light;
  return vec4(rgb, alpha * mix(u_context_opacity, 1.0, g_spinevtkInMask));
""",
    uses_mask=True,
)
