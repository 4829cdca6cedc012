"""
The volume in a plain VTK application
=====================================

:class:`spinevtk.SpineVolume` is a ``vtkVolume``: its ``actor`` goes into any ``vtkRenderer``
beside your own props, with no PyVista plotter. Here it shares a scene with a VTK sphere
source and an axes actor, on an off-screen render window; ``volume.check()`` raises a
:class:`spinevtk.errors.RenderError` with the compiler's message if a shader failed.
"""

import matplotlib.pyplot as plt
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the OpenGL classes behind vtkRenderWindow)
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkFiltersSources import vtkSphereSource
from vtkmodules.vtkRenderingAnnotation import vtkAxesActor
from vtkmodules.vtkRenderingCore import (
    vtkActor,
    vtkPolyDataMapper,
    vtkRenderer,
    vtkRenderWindow,
    vtkWindowToImageFilter,
)

import spinevtk as sv

image, truth = sv.data.spine_phantom(shape=(24, 128, 128), seed=0, spacing=(1.5, 1.5, 3.0))
volume = sv.SpineVolume(image, tf="ct-bone", mode="pbr", mask=truth, roughness=0.3)

# a marker ball 40 mm in front of the column, in the same patient millimetres as the volume
spine_centre = truth.extract_points(truth.active_scalars > 0).center
sphere = vtkSphereSource()
sphere.SetCenter(spine_centre[0], spine_centre[1] - 40.0, spine_centre[2])
sphere.SetRadius(8.0)
sphere.SetThetaResolution(32)
sphere.SetPhiResolution(32)
ball_mapper = vtkPolyDataMapper()
ball_mapper.SetInputConnection(sphere.GetOutputPort())
ball = vtkActor()
ball.SetMapper(ball_mapper)
ball.GetProperty().SetColor(0.2, 0.6, 1.0)
axes = vtkAxesActor()
axes.SetTotalLength(30.0, 30.0, 30.0)
axes.SetAxisLabels(False)

renderer = vtkRenderer()
renderer.SetBackground(0.1, 0.1, 0.12)
renderer.AddVolume(volume.actor)
renderer.AddActor(ball)
renderer.AddActor(axes)
window = vtkRenderWindow()
window.SetOffScreenRendering(1)
window.SetSize(480, 400)
window.AddRenderer(renderer)
camera = renderer.GetActiveCamera()
camera.SetPosition(spine_centre[0] + 250.0, spine_centre[1] - 400.0, spine_centre[2] + 120.0)
camera.SetFocalPoint(*spine_centre)
camera.SetViewUp(0.0, 0.0, 1.0)
renderer.ResetCamera()
camera.Zoom(1.4)
window.Render()
volume.check()

grab = vtkWindowToImageFilter()
grab.SetInput(window)
grab.SetInputBufferTypeToRGB()
grab.ReadFrontBufferOff()
grab.Update()
width, height = window.GetSize()
pixels = vtk_to_numpy(grab.GetOutput().GetPointData().GetScalars()).reshape(height, width, 3)[::-1]
window.Finalize()

plt.figure(figsize=(6, 5))
plt.imshow(pixels)
plt.title("pbr volume, a VTK sphere and axes in one vtkRenderer")
plt.axis("off")
plt.show()
