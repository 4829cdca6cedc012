"""Phong: VTK's own gradient shading (paper eq. 10) with ambient, diffuse, specular and shininess."""

from spinevtk.render.modes import Mode

MODE = Mode(
    name="phong",
    doc="VTK's Blinn-Phong shading on the gradient normal; ambient/diffuse/specular/shininess apply.",
)
