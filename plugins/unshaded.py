"""Unshaded emission-absorption compositing: the transfer function's colours, no lighting."""

from spinevtk.render.modes import Mode

MODE = Mode(
    name="unshaded",
    doc="Front-to-back emission-absorption with the transfer function's colour and opacity only.",
    shade="  return vec4(color, alpha);",
    vtk_shading=False,
)
