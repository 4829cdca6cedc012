"""
Split the spine into vertebrae and name them
============================================

:func:`spinevtk.label_vertebrae` separates the vertebrae at the intervertebral discs and names
them from the anatomy's own landmarks: the sacrum (both iliac bones touching the column) and the
lowest rib-bearing vertebra (T12). This example uses the built-in levels phantom (sacrum to T10,
tilted discs, ribs on the thoracic vertebrae), whose true level of every voxel is known, then
shows the levels coloured in 3-D with their names beside them.
"""

import matplotlib.pyplot as plt
import numpy as np

import spinevtk as sv

image, truth = sv.data.spine_levels_phantom(spacing=(3.0, 3.0, 3.0))
levels = sv.label_vertebrae(image)
print(levels)
print("anchors:", levels.anchors)

# %%
# Each level against the phantom's truth (same label values: the VerSe convention).
true = np.asarray(truth["level"]).reshape(levels.array.shape)
for value, name in sorted(levels.names.items()):
    score = sv.dice(levels.array == value, true == value)
    print(f"{name:7s} value {value:2d}  {levels.volumes_ml[name]:5.1f} mL  Dice {score:.3f}")

# %%
# ``spine_color`` with ``levels=1`` colours each vertebra; ``labels=`` writes the names.
pictures = [
    sv.render_png(
        image,
        None,
        mode="spine_color",
        mask=levels,
        levels=1,
        labels=levels,
        view=view,
        size=(360, 480),
        tf="ct-bone",
        zoom=1.5,
    )
    for view in ("anterior", "left")
]
fig, axes = plt.subplots(1, 2, figsize=(7.2, 4.8))
for ax, picture, title in zip(axes, pictures, ("from the front", "from the left")):
    ax.imshow(picture)
    ax.set_title(title)
    ax.set_axis_off()
fig.tight_layout()
plt.show()
