"""Thin wrapper: the benchmark lives in spinevtk.bench.focus."""

import sys

from spinevtk.bench.focus import main

if __name__ == "__main__":
    sys.exit(main())
