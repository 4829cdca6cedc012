"""Thin wrapper: the benchmark lives in spinevtk.bench.pareto so that `spinevtk bench` can run it too."""

import sys

from spinevtk.bench.pareto import main

if __name__ == "__main__":
    sys.exit(main())
