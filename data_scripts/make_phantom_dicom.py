"""Write the spinevtk phantom as a CT DICOM series, optionally with the hard cases real data has.

    python data_scripts/make_phantom_dicom.py OUT [--size 40x512x512] [--seed 0] [--tilt 18.5]
        [--positions 0,3,6,10,...] [--drop 5,9] [--shuffle] [--localizer] [--capture]
        [--compression rle|jpeg2000] [--multiframe] [--storage uint12|int16] [--padding -2000]
        [--no-preamble]

Every option maps to a parameter of ``spinevtk.data.write_dicom_series``; see its docstring.
"""

from __future__ import annotations

import argparse
import sys

import spinevtk as sv
from spinevtk.cli import _parse_size


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "out", help="folder to write (created; existing files with the same names are replaced)"
    )
    parser.add_argument("--size", default="40x512x512", help="slices x rows x columns")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tilt", type=float, default=0.0, help="gantry tilt in degrees")
    parser.add_argument("--positions", help="comma-separated slice distances in mm (irregular spacing)")
    parser.add_argument("--drop", default="", help="comma-separated slice indices to leave out")
    parser.add_argument("--shuffle", action="store_true", help="random file names and instance numbers")
    parser.add_argument("--localizer", action="store_true", help="add a localizer in the same series")
    parser.add_argument("--capture", action="store_true", help="add a secondary capture")
    parser.add_argument("--compression", choices=["rle", "jpeg2000"])
    parser.add_argument("--multiframe", action="store_true", help="one enhanced CT file")
    parser.add_argument("--storage", choices=["uint12", "int16"], default="uint12")
    parser.add_argument("--padding", type=int, help="PixelPaddingValue written outside the scan circle")
    parser.add_argument("--no-preamble", action="store_true")
    args = parser.parse_args(argv)
    try:
        image, _ = sv.data.spine_phantom(shape=_parse_size(args.size), seed=args.seed)
        files = sv.data.write_dicom_series(
            image,
            args.out,
            seed=args.seed,
            tilt_degrees=args.tilt,
            slice_positions_mm=[float(v) for v in args.positions.split(",")] if args.positions else None,
            drop_slices=[int(v) for v in args.drop.split(",") if v],
            shuffle_names=args.shuffle,
            localizer=args.localizer,
            secondary_capture=args.capture,
            compression=args.compression,
            multiframe=args.multiframe,
            storage=args.storage,
            padding_value=args.padding,
            preamble=not args.no_preamble,
        )
    except sv.SpinevtkError as exc:
        print(f"make_phantom_dicom: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(files)} image file(s) to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
