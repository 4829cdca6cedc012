"""Thin wrapper: the benchmark lives in spinevtk.bench.levels."""

import sys

from spinevtk.bench.levels import main

if __name__ == "__main__":
    sys.exit(main())
