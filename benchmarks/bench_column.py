"""Thin wrapper: the benchmark lives in spinevtk.bench.column."""

import sys

from spinevtk.bench.column import main

if __name__ == "__main__":
    sys.exit(main())
