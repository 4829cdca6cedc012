"""
Writing a mode plugin
=====================

A mode is data: a :class:`spinevtk.render.Mode` holding the body of a GLSL function and the
parameters it reads (each one a uniform ``u_<name>``). This one is Gooch shading, cool-to-warm
light, the style of technical illustration. Passed as ``mode=`` it works at once; registered in
the ``spinevtk.modes`` entry-point group of your package it gets a name everywhere, the command
line and the viewer included (:doc:`/plugins` has the whole contract).
"""

import matplotlib.pyplot as plt

import spinevtk as sv
from spinevtk.render import Mode, Parameter

GOOCH = Mode(
    name="gooch",
    doc="Gooch shading: surfaces facing the light warm, surfaces turned away cool.",
    parameters=(
        Parameter("warmth", 0.6, 0.0, 1.0, "how far the lit side moves toward yellow-orange"),
        Parameter("coolness", 0.6, 0.0, 1.0, "how far the unlit side moves toward blue"),
    ),
    shade="""
  float magnitude = length(gradient);
  vec3 n = magnitude > 1e-6 ? -gradient / magnitude : toEye;   // a flat region faces the eye
  float facing = 0.5 * (1.0 + dot(n, toLight));                 // 0 turned away .. 1 lit
  vec3 cool = mix(color, vec3(0.1, 0.2, 0.9), u_coolness);
  vec3 warm = mix(color, vec3(1.0, 0.75, 0.2), u_warmth);
  return vec4(mix(cool, warm, facing), alpha);
""",
)

image, truth = sv.data.spine_phantom(shape=(24, 128, 128), seed=0, spacing=(1.5, 1.5, 3.0))
settings = [
    ("phong", {}),
    ("gooch", {"warmth": 0.6, "coolness": 0.6}),
    ("gooch", {"warmth": 1.0, "coolness": 0.2}),
]
fig, axes = plt.subplots(1, len(settings), figsize=(10, 3.8))
for ax, (name, values) in zip(axes, settings):
    mode = GOOCH if name == "gooch" else name
    pixels = sv.render_png(
        image, None, mode=mode, tf="ct-bone", view="left", size=(280, 280), zoom=1.3, **values
    )
    ax.imshow(pixels)
    ax.set_title(name + "".join(f", {k} {v}" for k, v in values.items()), fontsize=9)
    ax.set_axis_off()
fig.tight_layout()
plt.show()
