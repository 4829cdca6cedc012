"""Average intensity projection, with the grayscale enhancement of the paper's Fig. 6."""

from spinevtk.render.modes import Mode

MODE = Mode(
    name="aip",
    doc="Mean of the samples inside the transfer function's visible range; brightness and contrast "
    "stretch the grey levels.",
    blend="average",
    vtk_shading=False,
    skip_rule="visible_span",  # VTK averages every sample in that span, gaps between bands included
)
