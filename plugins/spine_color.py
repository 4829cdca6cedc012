"""Coloured spine (the paper's Fig. 9): the segmentation in its own colour, the rest faded around it;
with ``levels=1`` and a vertebra level map as the mask, each vertebra in its own colour."""

from spinevtk.render.modes import Mode, Parameter
from spinevtk.segment.levels.result import PALETTE

from ._common import NORMAL_GLSL

PALETTE_GLSL = "const vec3 spinevtk_level_palette[{n}] = vec3[{n}]({colours});\n".format(
    n=len(PALETTE), colours=", ".join("vec3({:.3f}, {:.3f}, {:.3f})".format(*c) for c in PALETTE)
)

MODE = Mode(
    name="spine_color",
    doc="Samples inside the segmentation (mask=) take a warm bone colour, or with `levels` and a "
    "level map (mask=label_vertebrae(img)) their vertebra's colour; the context keeps the "
    "transfer function's colour at `context_opacity` of its opacity. Lambert-shaded.",
    parameters=(
        Parameter("highlight", 1.0, 0.0, 1.0, "how far segmented samples move to the spine colour"),
        Parameter("context_opacity", 0.25, 0.0, 1.0, "opacity factor outside the segmentation"),
        Parameter("levels", 0.0, 0.0, 1.0, "1: each vertebra in its own colour (the mask a level map)"),
    ),
    declarations=NORMAL_GLSL + PALETTE_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float light = u_ambient + (1.0 - u_ambient) * abs(dot(n, toLight));
  vec3 spine = vec3(1.0, 0.62, 0.25);
  if (u_levels > 0.5 && g_spinevtkLevel >= 0)
  {
    spine = spinevtk_level_palette[g_spinevtkLevel];
  }
  vec3 rgb = mix(color, spine, u_highlight * g_spinevtkInMask) * light;
  return vec4(rgb, alpha * mix(u_context_opacity, 1.0, g_spinevtkInMask));
""",
    uses_mask=True,
)
