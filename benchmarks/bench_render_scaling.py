"""Thin wrapper: the benchmark lives in spinevtk.bench.scaling so that `spinevtk bench` can run it too."""

import sys

from spinevtk.bench.scaling import main

if __name__ == "__main__":
    sys.exit(main())
