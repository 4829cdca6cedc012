"""Maximum lighting (the paper's Fig. 8): strong fill light, gained diffuse and a bright highlight."""

from spinevtk.render.modes import Mode, Parameter

from ._common import NORMAL_GLSL

MODE = Mode(
    name="max_lighting",
    doc="Every light term turned up: a fill light of at least `fill`, diffuse and specular "
    "scaled by `light_gain`, two-sided so no surface falls into shadow.",
    parameters=(
        Parameter("light_gain", 1.6, 0.0, 4.0, "multiplies the diffuse and specular light"),
        Parameter("fill", 0.5, 0.0, 1.0, "lowest ambient light"),
    ),
    declarations=NORMAL_GLSL,
    shade="""
  vec3 n = spinevtk_normal(gradient, toEye);
  float lambert = abs(dot(n, toLight));
  float highlight = pow(abs(dot(n, normalize(toLight + toEye))), u_shininess);
  vec3 rgb = color * (max(u_ambient, u_fill) + u_light_gain * u_diffuse * lambert)
           + vec3(u_light_gain * u_specular * highlight);
  return vec4(rgb, alpha);
""",
)
