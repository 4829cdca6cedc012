"""Pictures of the vertebra levels, into docs/segment/.

    python data_scripts/make_levels_pictures.py

``real_ct_levels.png``: on the shared real CT, a sagittal slice through the column with
TotalSegmentator's levels and ``label_vertebrae``'s, each level in its palette colour and named.
``real_ct_levels_3d.png``: ``spine_color`` with ``levels=1`` from the front and from the left, the
names written beside the levels. ``phantom_levels_3d.png``: the same on the levels phantom. The
real-CT pictures need ../shared/data/real/ts_abdomen beside the checkout.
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
from spinevtk.segment.levels.result import level_colours  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / ".." / "shared" / "data" / "real" / "ts_abdomen"
OUT = ROOT / "docs" / "segment"
CODES = sv.segment.levels.CODES


def overlay(ax, hu_slice, labels_slice, names, title):
    """A sagittal slice (rows superior up, columns anterior to the left) with coloured levels."""
    ax.imshow(np.clip(hu_slice, -250, 900), cmap="gray", origin="lower")
    rgba = np.zeros(labels_slice.shape + (4,))
    colours = level_colours(names)
    for value, name in names.items():
        where = labels_slice == value
        if where.any():
            rgba[where] = (*colours[value], 0.55)
            rows, cols = np.nonzero(where)
            ax.text(
                cols.max() + 3,
                rows.mean(),
                name or str(value),
                color=colours[value],
                fontsize=9,
                va="center",
                weight="bold",
            )
    ax.imshow(rgba, origin="lower")
    ax.set_title(title, fontsize=10)
    ax.set_axis_off()


def real_ct():
    image = sv.read_dicom(REAL / "dicom", progress=False)
    reference = np.load(REAL / "reference_spine.npz")
    nx, ny, nz = image.dimensions
    hu = np.asarray(image.active_scalars).reshape(nz, ny, nx)
    levels = sv.label_vertebrae(image)
    column = int(np.median(np.nonzero(levels.array)[2]))
    ref_names = {i: str(n) for i, n in enumerate(reference["names"]) if i > 0}
    # the reference in our values, so that a level has the same colour in both panels
    ref = np.zeros_like(reference["labels"])
    for value, name in ref_names.items():
        ref[reference["labels"] == value] = CODES[name]
    fig, axes = plt.subplots(1, 2, figsize=(9, 6.2))
    overlay(
        axes[0],
        hu[:, :, column],
        ref[:, :, column],
        {CODES[n]: n for n in ref_names.values()},
        "TotalSegmentator (reference)",
    )
    overlay(axes[1], hu[:, :, column], levels.array[:, :, column], levels.names, "spinevtk label_vertebrae")
    fig.suptitle(
        f"real abdomen CT, sagittal slice {column}: Dice per level against TotalSegmentator "
        + ", ".join(
            f"{n} {sv.dice(levels.mask(n), reference['labels'] == v):.2f}"
            for v, n in ref_names.items()
            if n in levels.voxels
        ),
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(OUT / "real_ct_levels.png", dpi=90)
    plt.close(fig)
    views(image, levels, OUT / "real_ct_levels_3d.png")


def views(image, levels, path):
    pictures = [
        sv.render_png(
            image,
            None,
            mode="spine_color",
            mask=levels,
            levels=1,
            labels=levels,
            view=view,
            size=(420, 560),
            tf="ct-bone",
            zoom=1.5,
        )
        for view in ("anterior", "left")
    ]
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 5.6))
    for ax, picture, title in zip(axes, pictures, ("from the front", "from the left")):
        ax.imshow(picture)
        ax.set_title(title, fontsize=10)
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main() -> int:
    warnings.simplefilter("ignore", sv.SpinevtkWarning)
    OUT.mkdir(parents=True, exist_ok=True)
    img, _ = sv.data.spine_levels_phantom(spacing=(3.0, 3.0, 3.0))
    views(img, sv.label_vertebrae(img), OUT / "phantom_levels_3d.png")
    if not REAL.is_dir():
        print(f"{REAL} is absent; only the phantom drawn", file=sys.stderr)
        return 1
    real_ct()
    return 0


if __name__ == "__main__":
    sys.exit(main())
