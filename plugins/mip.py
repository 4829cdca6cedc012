"""Maximum intensity projection."""

from spinevtk.render.modes import Mode

MODE = Mode(
    name="mip",
    doc="Maximum intensity along each ray, coloured by the transfer function.",
    blend="maximum",
    vtk_shading=False,
    skip_rule="above_visible",
)
