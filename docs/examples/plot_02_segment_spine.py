"""
Segment the spine on a real CT, with precision and recall
=========================================================

:func:`spinevtk.segment_spine` finds the vertebral column from its spinal canal. Where the
shared data of the project is beside the checkout (``../shared/data/real/ts_abdomen``: a real
abdomen CT with TotalSegmentator's spine labels) this example segments that CT and scores the
mask against the reference; elsewhere it uses the built-in phantom and its known vertebrae.
The text printed below says which one this build used.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import spinevtk as sv


def _find_real_ct():
    here = Path(__file__).resolve() if "__file__" in globals() else Path.cwd()
    for folder in [here, *here.parents]:
        candidate = folder / "shared" / "data" / "real" / "ts_abdomen"
        if (candidate / "reference_spine.npz").is_file():
            return candidate
    return None


real_ct = _find_real_ct()
if real_ct is not None:
    image = sv.read_dicom(real_ct / "dicom", progress=False)
    reference = np.load(real_ct / "reference_spine.npz")["labels"] > 0
    source = f"the real abdomen CT ({real_ct.name}), reference: TotalSegmentator's spine labels"
else:
    image, truth = sv.data.spine_phantom(shape=(40, 160, 160), seed=0, spacing=(2.4, 2.4, 3.0))
    reference = np.asarray(truth.active_scalars).reshape(image.dimensions[::-1]) > 0
    source = "the built-in phantom (the shared real CT is absent), reference: its vertebra mask"
print("data:", source)
print("dimensions (columns, rows, slices):", image.dimensions, "spacing mm:", np.round(image.spacing, 2))

# %%
# Segment with the spine method (the default) and the plain bone method, and score both.
hu = np.asarray(image["HU"]).reshape(image.dimensions[::-1])
rows = []
masks = {}
for method in ("spine", "bone"):
    seg = sv.segment_spine(image, method=method)
    mask = np.asarray(seg.mask.active_scalars).reshape(hu.shape) > 0
    both = np.count_nonzero(mask & reference)
    precision = both / max(1, np.count_nonzero(mask))
    recall = both / np.count_nonzero(reference)
    masks[method] = mask
    rows.append((method, sv.dice(mask, reference), precision, recall))
    print(f"{method:6s} Dice {rows[-1][1]:.3f}  precision {precision:.3f}  recall {recall:.3f}")

# %%
# The masks over a mid-sagittal slice and an axial slice through the column: the reference in
# green, the spine method in orange, both in yellow.
column = np.nonzero(reference.any(axis=(0, 1)))[0]
x = int(np.median(column))
z = int(np.argmax(reference.sum(axis=(1, 2))))


def overlay(ax, slice_hu, slice_ref, slice_mask, title, aspect, origin):
    ax.imshow(slice_hu, cmap="gray", vmin=-300, vmax=1200, aspect=aspect, origin=origin)
    colours = np.zeros((*slice_hu.shape, 4))
    colours[slice_ref] = (0.1, 0.9, 0.2, 0.5)
    colours[slice_mask] = (1.0, 0.55, 0.1, 0.5)
    colours[slice_ref & slice_mask] = (1.0, 0.95, 0.2, 0.5)
    ax.imshow(colours, aspect=aspect, origin=origin)
    ax.set_title(title)
    ax.set_axis_off()


dx, dy, dz = image.spacing
fig, axes = plt.subplots(1, 2, figsize=(9, 5))
# sagittal: the head up, the back to the right; axial: the front up, as radiologists read
overlay(axes[0], hu[:, :, x], reference[:, :, x], masks["spine"][:, :, x], "mid-sagittal", dz / dy, "lower")
overlay(axes[1], hu[z], reference[z], masks["spine"][z], f"axial slice {z}", dy / dx, "upper")
fig.suptitle(f"spine method: Dice {rows[0][1]:.3f}, precision {rows[0][2]:.3f}, recall {rows[0][3]:.3f}")
fig.tight_layout()
plt.show()
