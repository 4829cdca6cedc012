"""
Save a session and render it again
==================================

A viewer session is plain JSON: camera, transfer function, mode and every parameter, clip
plane, crop box, lens, light and layers. Saved from one viewer and applied to a fresh one (or
given to ``spinevtk render --state session.json``), it draws the same picture; the difference
between the two is printed below.
"""

import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import spinevtk as sv

image, truth = sv.data.spine_phantom(shape=(24, 128, 128), seed=0, spacing=(1.5, 1.5, 3.0))

first = sv.Viewer(image, mask=truth, off_screen=True, window_size=(320, 320))
first.set(mode="cel", levels=4)
first.set_colormap("bone")
first.set_view("posterior", zoom=1.4)
first.set_clip_plane(origin=image.center, normal=(0.0, 1.0, 0.0))
first.set_light(azimuth=30.0, elevation=20.0)
session = Path(tempfile.mkdtemp()) / "session.json"
first.save_state(session)
before = first.pixels()
first.plotter.close()
state = json.loads(session.read_text())
print("saved:", ", ".join(sorted(state)))
print("mode", state["mode"], "| levels", state["parameters"]["levels"], "| clip plane", state["clip_plane"])

# %%
# A new viewer, with other settings, takes the session and draws the picture again.
second = sv.Viewer(image, mask=truth, off_screen=True, window_size=(320, 320), mode="mip")
second.apply_state(session)
after = second.pixels()
second.plotter.close()
difference = np.abs(before.astype(int) - after.astype(int))
print("largest pixel difference between the two pictures:", difference.max(), "of 255")

fig, axes = plt.subplots(1, 2, figsize=(7, 3.8))
for ax, pixels, title in zip(axes, (before, after), ("saved", "re-rendered from session.json")):
    ax.imshow(pixels)
    ax.set_title(title)
    ax.set_axis_off()
fig.tight_layout()
plt.show()
