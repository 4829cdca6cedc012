"""
Clip, crop and the magic lens
=============================

The viewer's tools, driven from a script on an off-screen window: a clip plane (the half its
normal points to stays), a crop box in patient millimetres, and the magic lens, which draws
another mode inside a sphere and fades the rest. Clipping uses the mapper's own planes, so no
copy of the volume is made; the layers (slices, outline, surface) are switched off to show the
volume alone.
"""

import matplotlib.pyplot as plt
import numpy as np

import spinevtk as sv

image, truth = sv.data.spine_phantom(shape=(24, 128, 128), seed=0, spacing=(1.5, 1.5, 3.0))
viewer = sv.Viewer(image, mask=truth, tf="ct-bone", mode="toon", off_screen=True, window_size=(320, 320))
for layer in ("slices", "outline", "surface"):
    if layer in viewer.actors:
        viewer.show_layer(layer, False)
viewer.set_view("anterior", zoom=1.3)
pictures = {"as it is": viewer.pixels()}

x_min, x_max, y_min, y_max, z_min, z_max = image.bounds
centre = np.asarray(image.center)
viewer.set_clip_plane(origin=centre, normal=(1.0, 0.0, 0.0))  # keep the patient's left half
pictures["clip plane: x > %.0f mm kept" % centre[0]] = viewer.pixels()
viewer.clear_clipping()

# a box around the column: 35 mm either side of the midline, the belly in front cut away
viewer.set_crop((centre[0] - 35.0, centre[0] + 35.0, centre[1], y_max, z_min, z_max))
pictures["crop box: |x| < 35 mm, y > %.0f mm" % centre[1]] = viewer.pixels()
viewer.clear_clipping()

spine_points = np.asarray(truth.points)[np.asarray(truth.active_scalars) > 0]
viewer.set_lens(center=spine_points.mean(axis=0), radius=30.0, mode="edge")
pictures["lens: edge inside, toon faded"] = viewer.pixels()
viewer.plotter.close()

fig, axes = plt.subplots(1, len(pictures), figsize=(3.2 * len(pictures), 3.6))
for ax, (title, pixels) in zip(axes, pictures.items()):
    ax.imshow(pixels)
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()
fig.tight_layout()
plt.show()
