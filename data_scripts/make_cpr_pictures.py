"""Pictures of the straightened spine, into docs/measure/.

    python data_scripts/make_cpr_pictures.py

``cpr_<scan>.png`` for each shared real CT: ``sv.straighten`` along the canal of spinevtk's own
levels (``sv.label_vertebrae``), the sagittal and coronal planes thin, as a 10 mm MIP and as a 10 mm
average, the level names beside them (``spinevtk.render.cpr.cpr_png``). Needs ../shared/data/real.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import spinevtk as sv  # noqa: E402
from spinevtk.bench.variants import shared_cases  # noqa: E402
from spinevtk.render.cpr import cpr_png  # noqa: E402

OUT = ROOT / "docs" / "measure"


def main():
    warnings.simplefilter("ignore")
    OUT.mkdir(parents=True, exist_ok=True)
    for case in shared_cases():
        levels = sv.label_vertebrae(case.image)
        cpr = sv.straighten(case.image, levels, width_mm=120.0)
        path = cpr_png(cpr, OUT / f"cpr_{case.label}.png", levels, height_px=420)
        print(f"wrote {OUT / f'cpr_{case.label}.png'} {path.shape[1]}x{path.shape[0]}")


if __name__ == "__main__":
    main()
