"""
A transfer function from a colour map
=====================================

:meth:`spinevtk.TransferFunction.from_colormap` samples any matplotlib colour map into control
points, with an opacity ramp of your choosing. In Hounsfield units the function can be read
directly: the ramp starts at 0 at 150 HU, so soft tissue stays transparent, and bone goes
from blue to yellow. The same
function then colours the volume, and its curves are drawn from :meth:`~spinevtk.TransferFunction.color_at`
and :meth:`~spinevtk.TransferFunction.opacity_at`, the values VTK's functions give.
"""

import matplotlib.pyplot as plt
import numpy as np

import spinevtk as sv

image, truth = sv.data.spine_phantom(shape=(24, 128, 128), seed=0, spacing=(1.5, 1.5, 3.0))
hu_range = (150.0, 1200.0)  # the colour map spans the bone
tf = sv.TransferFunction.from_colormap(
    "viridis", opacity=(0.0, 0.05, 0.6, 0.9), units="HU", scalar_range=hu_range, n=12
)
print(tf)

hu = np.linspace(-200.0, 1400.0, 400)
fig, (curve, picture) = plt.subplots(1, 2, figsize=(9, 4))
curve.scatter(hu, tf.opacity_at(hu), c=tf.color_at(hu), s=8)
curve.set(xlabel="HU", ylabel="opacity", title="viridis from 150 to 1200 HU")
picture.imshow(sv.render_png(image, None, mode="unshaded", tf=tf, view="anterior", size=(320, 320), zoom=1.3))
picture.set_title("unshaded with this function")
picture.set_axis_off()
fig.tight_layout()
plt.show()
