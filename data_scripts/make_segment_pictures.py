"""Pictures of the spine segmentation on the shared real CT, into docs/segment/.

    python data_scripts/make_segment_pictures.py

``real_ct_slices.png``: axial slices from the coccyx to T11 and a sagittal and a coronal slice
through the column, with the outline of TotalSegmentator's reference (green), of
``method="spine"`` (orange) and of ``method="bone"`` (blue). ``real_ct_spine_color.png``: the
``spine_color`` mode with the spine method's mask, from the front and from the left.
Needs ../shared/data/real/ts_abdomen beside the checkout.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import spinevtk as sv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / ".." / "shared" / "data" / "real" / "ts_abdomen"
OUT = ROOT / "docs" / "segment"
OUTLINES = (("TotalSegmentator", "#3ddc84"), ("spine", "#ff9a2e"), ("bone", "#4aa3ff"))


def main() -> int:
    if not REAL.is_dir():
        print(f"{REAL} is absent; nothing drawn", file=sys.stderr)
        return 1
    warnings.simplefilter("ignore", sv.SpinevtkWarning)
    image = sv.read_dicom(REAL / "dicom", progress=False)
    nx, ny, nz = image.dimensions
    hu = np.asarray(image.active_scalars).reshape(nz, ny, nx)
    masks = [np.load(REAL / "reference_spine.npz")["labels"] > 0]
    spine = sv.segment_spine(image)
    masks += [spine.array.astype(bool), sv.segment_spine(image, method="bone").array.astype(bool)]
    OUT.mkdir(parents=True, exist_ok=True)
    slices(hu, masks, OUT / "real_ct_slices.png", image.spacing)
    sides = [
        sv.render_png(
            image, None, mode="spine_color", tf="ct-bone", mask=spine.mask, view=view, size=(420, 420)
        )
        for view in ("anterior", "left")
    ]
    plt.imsave(OUT / "real_ct_spine_color.png", np.concatenate(sides, axis=1))
    for name in ("real_ct_slices.png", "real_ct_spine_color.png"):
        print(f"wrote {OUT / name}")
    return 0


def slices(hu, masks, path, spacing):
    truth = masks[0]
    zs = np.flatnonzero(truth.any(axis=(1, 2)))
    picks = np.linspace(zs[0] + 4, zs[-1] - 2, 6).astype(int)
    zc, yc, xc = (int(np.median(a)) for a in np.nonzero(truth))
    views = [(f"axial z={z}", hu[z], [m[z] for m in masks], 1.0) for z in picks]
    views.append((f"sagittal x={xc}", hu[:, :, xc], [m[:, :, xc] for m in masks], spacing[2] / spacing[1]))
    views.append((f"coronal y={yc}", hu[:, yc, :], [m[:, yc, :] for m in masks], spacing[2] / spacing[0]))
    fig, axes = plt.subplots(2, 4, figsize=(16, 8.5))
    for ax, (title, picture, outlines, aspect) in zip(axes.ravel(), views):
        origin = "lower" if title.startswith(("sagittal", "coronal")) else "upper"
        ax.imshow(picture, cmap="gray", vmin=-250, vmax=900, origin=origin, aspect=aspect)
        for outline, (_, colour) in zip(outlines, OUTLINES):
            if outline.any():
                ax.contour(outline, [0.5], colors=colour, linewidths=0.9)
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    handles = [plt.Line2D([], [], color=colour, label=label) for label, colour in OUTLINES]
    fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=70)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
