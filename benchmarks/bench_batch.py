"""Thin wrapper: the benchmark lives in spinevtk.bench.batch."""

import sys

from spinevtk.bench.batch import main

if __name__ == "__main__":
    sys.exit(main())
