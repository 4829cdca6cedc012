"""Render one small picture per rendering mode into docs/modes/ (the README's gallery).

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
        sv.render_png(image, OUT / f"{mode}.png", mode=mode, tf="ct-bone", mask=mask, view="anterior",
                      size=(args.size, args.size), zoom=1.7)
        print(f"wrote {OUT / f'{mode}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
