"""The transfer-function editor of the desktop window: VTK's chart items over the histogram."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..transfer import TransferFunction

__all__ = ["TransferFunctionEditor", "transfer_function_from_vtk"]


class TransferFunctionEditor:
    """Opacity and colour control points over the image's histogram, in a strip of the window.

    VTK's chart items do the mouse work (click adds a point, drag moves it, Delete removes
    it); every change is read back into the volume's :class:`TransferFunction`, so skipping
    and sessions follow.

    Parameters
    ----------
    viewer : Viewer
    viewport : (xmin, ymin, xmax, ymax)
        Where the chart goes, as fractions of the window.
    """

    def __init__(self, viewer, viewport=(0.0, 0.0, 1.0, 0.25)):
        import vtkmodules.vtkRenderingContextOpenGL2  # noqa: F401  (the chart's OpenGL back end)
        from vtkmodules.vtkChartsCore import (
            vtkChartXY,
            vtkColorTransferFunctionItem,
            vtkPiecewiseControlPointsItem,
            vtkPiecewiseFunctionItem,
        )
        from vtkmodules.vtkRenderingContext2D import vtkContextActor, vtkContextScene
        from vtkmodules.vtkRenderingCore import vtkRenderer

        self.viewer = viewer
        volume = viewer.volume
        self.renderer = vtkRenderer()
        self.renderer.SetViewport(*viewport)
        self.renderer.SetBackground(0.1, 0.1, 0.1)
        viewer.plotter.ren_win.SetNumberOfLayers(max(2, viewer.plotter.ren_win.GetNumberOfLayers()))
        self.renderer.SetLayer(1)
        viewer.plotter.ren_win.AddRenderer(self.renderer)
        self.chart = vtkChartXY()
        self.chart.SetAutoSize(True)
        colours = vtkColorTransferFunctionItem()
        colours.SetColorTransferFunction(volume._color_function)
        self.chart.AddPlot(colours)
        self._add_histogram()  # over the colour band, so that it shows
        opacity = vtkPiecewiseFunctionItem()
        opacity.SetPiecewiseFunction(volume._opacity_function)
        self.points = vtkPiecewiseControlPointsItem()
        self.points.SetPiecewiseFunction(volume._opacity_function)
        for item in (opacity, self.points):
            self.chart.AddPlot(item)
        self._title_axes()
        scene = vtkContextScene()
        scene.AddItem(self.chart)
        actor = vtkContextActor()
        actor.SetScene(scene)
        self.renderer.AddActor(actor)
        scene.SetRenderer(self.renderer)
        self._syncing = False
        volume._opacity_function.AddObserver("ModifiedEvent", self._read_back)

    def _title_axes(self) -> None:
        """The axes in the image's units (HU for CT) and opacity (VTK would say X and Y Axis)."""
        from vtkmodules.vtkChartsCore import vtkAxis

        units = self.viewer.image.active_scalars_name or "value"
        self.chart.GetAxis(vtkAxis.BOTTOM).SetTitle(units)
        self.chart.GetAxis(vtkAxis.LEFT).SetTitle("opacity")
        for side in (vtkAxis.BOTTOM, vtkAxis.LEFT):
            self.chart.GetAxis(side).GetTitleProperties().SetColor(0.85, 0.85, 0.85)
            self.chart.GetAxis(side).GetLabelProperties().SetColor(0.85, 0.85, 0.85)

    def _add_histogram(self) -> None:
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkChartsCore import vtkChart
        from vtkmodules.vtkCommonDataModel import vtkTable

        values = np.asarray(self.viewer.image.active_scalars)
        counts, edges = np.histogram(
            values[:: max(1, values.size // 2_000_000)], bins=128, range=self.viewer.volume.scalar_range
        )
        heights = np.log1p(counts) / max(np.log1p(counts).max(), 1)  # log counts, scaled to the 0..1 axis
        table = vtkTable()
        for name, column in (("value", (edges[:-1] + edges[1:]) / 2), ("log count", heights)):
            array = numpy_to_vtk(np.ascontiguousarray(column, dtype=np.float64), deep=True)
            array.SetName(name)
            table.AddColumn(array)
        self._histogram_table = table
        bars = self.chart.AddPlot(vtkChart.BAR)
        bars.SetInputData(table, 0, 1)
        bars.SetColor(40, 90, 200, 170)

    def _read_back(self, *_):
        """The chart changed a VTK function: rebuild the TransferFunction from it (image units).

        The volume's own refills of the functions (any parameter change) are not edits."""
        if self._syncing or self.viewer.volume._writing_functions:
            return
        self._syncing = True
        try:
            volume = self.viewer.volume
            tf = transfer_function_from_vtk(volume._color_function, volume._opacity_function)
            volume.set(tf=tf, density_threshold=0.0)
            if self.viewer.on_screen():  # a mouse drags the points
                self.viewer.mark_stale()  # quick frames with the busy sign until the mouse lets go
        finally:
            self._syncing = False


def transfer_function_from_vtk(color_function, opacity_function) -> TransferFunction:
    """A TransferFunction (image units) with a point at every node of either VTK function."""
    xs = set()
    node = [0.0] * 4
    for index in range(opacity_function.GetSize()):
        opacity_function.GetNodeValue(index, node)
        xs.add(node[0])
    colour_node = [0.0] * 6
    for index in range(color_function.GetSize()):
        color_function.GetNodeValue(index, colour_node)
        xs.add(colour_node[0])
    points = [
        (x, tuple(color_function.GetColor(x)), float(np.clip(opacity_function.GetValue(x), 0, 1)))
        for x in sorted(xs)
    ]
    if len(points) < 2:
        raise ParameterError("the transfer function needs at least two control points")
    return TransferFunction(points, units="HU")
