"""Render one small picture per rendering mode into docs/modes/, and viewer pictures into docs/viewer/.

    python data_scripts/make_docs_pictures.py [--size 320]

Phantom 40x256x256 at 1.5 x 1.5 x 3 mm, the "ct-bone" transfer function, the anterior view,
the bone segmentation as mask (for spine_color), each mode with its default parameters.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import spinevtk as sv

OUT = Path(__file__).resolve().parents[1] / "docs" / "modes"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=320)
    args = parser.parse_args(argv)
    image, _ = sv.data.spine_phantom(shape=(40, 256, 256), spacing=(1.5, 1.5, 3.0), seed=0)
    mask = sv.segment_spine(image).mask
    OUT.mkdir(parents=True, exist_ok=True)
    for mode in sv.modes():
        sv.render_png(
            image,
            OUT / f"{mode}.png",
            mode=mode,
            tf="ct-bone",
            mask=mask,
            view="anterior",
            size=(args.size, args.size),
            zoom=1.7,
        )
        print(f"wrote {OUT / f'{mode}.png'}")
    # the paper's Fig. 4: Phong shading with edge enhancement
    sv.render_png(
        image,
        OUT / "phong_edges.png",
        mode="phong",
        tf="ct-bone",
        view="anterior",
        size=(args.size, args.size),
        zoom=1.7,
        edge_weight=0.6,
        gradient_threshold=400.0,
    )
    print(f"wrote {OUT / 'phong_edges.png'}")
    viewer_pictures(image, mask, args.size)
    return 0


def viewer_pictures(image, mask, size):
    """The viewer off-screen: the editor strip, the magic lens, a clip plane with slices."""
    from spinevtk.viewer import Viewer

    folder = OUT.parent / "viewer"
    folder.mkdir(parents=True, exist_ok=True)
    scenes = {
        "editor": lambda v: (v.add_transfer_function_editor(), v.set_view("anterior", zoom=1.5)),
        "lens": lambda v: (
            v.set(mode="toon"),
            v.set_lens(center=(0.0, 30.0, 0.0), radius=35.0, mode="edge"),
            v.set_view("anterior", zoom=1.5),
        ),
        "clip_and_slices": lambda v: (
            v.set_clip_plane(normal=(0.0, 0.0, -1.0)),
            v.show_layer("slices", True),
            v.set_view("superior", zoom=1.3),
        ),
    }
    for name, arrange in scenes.items():
        viewer = Viewer(image, mask=mask, mode="phong", off_screen=True, window_size=(int(size * 1.5), size))
        arrange(viewer)
        viewer.screenshot(folder / f"{name}.png")
        viewer.plotter.close()
        print(f"wrote {folder / f'{name}.png'}")


if __name__ == "__main__":
    sys.exit(main())
