"""
Every rendering mode on one scene
=================================

The modes are plugins (``sv.modes()`` lists what is installed, the package's own and any other
package's). Each one here draws the same phantom from the same camera with its own defaults;
``spine_color`` gets the segmentation as ``mask=``. The pictures are rendered off-screen.
"""

import matplotlib.pyplot as plt

import spinevtk as sv

image, truth = sv.data.spine_phantom(shape=(24, 128, 128), seed=0, spacing=(1.5, 1.5, 3.0))
names = sorted(sv.modes())
print(len(names), "modes:", ", ".join(names))

columns = 4
rows = -(-len(names) // columns)
fig, axes = plt.subplots(rows, columns, figsize=(2.6 * columns, 2.8 * rows))
for ax in axes.ravel():
    ax.set_axis_off()
for ax, name in zip(axes.ravel(), names):
    pixels = sv.render_png(
        image, None, mode=name, tf="ct-bone", mask=truth, view="anterior", size=(200, 200), zoom=1.3
    )
    ax.imshow(pixels)
    ax.set_title(name)
fig.tight_layout()
plt.show()
