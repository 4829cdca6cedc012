"""Red-blue contrast (the paper's Fig. 12): densities below a centre value blue, above it red."""

from spinevtk.render.modes import Mode, Parameter

from ._common import NORMAL_GLSL

MODE = Mode(
    name="red_blue",
    doc="A diverging colour by value: blue below `center` (image units, HU for CT), red above, "
    "blended over +-`width`; Lambert-shaded. The transfer function still sets opacity.",
    parameters=(
        Parameter("center", 400.0, -1024.0, 3071.0, "value between the blue and the red side (HU)"),
        Parameter("width", 300.0, 1.0, 2000.0, "half width of the blend (HU)"),
    ),
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float light = u_ambient + (1.0 - u_ambient) * abs(dot(n, toLight));
  float w = smoothstep(u_center - u_width, u_center + u_width, value);
  vec3 rgb = mix(vec3(0.15, 0.35, 1.0), vec3(1.0, 0.15, 0.1), w) * light;
  return vec4(rgb, alpha);
""",
)
