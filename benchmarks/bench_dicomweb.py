"""Thin wrapper: the benchmark lives in spinevtk.bench.dicomweb."""

import sys

from spinevtk.bench.dicomweb import main

if __name__ == "__main__":
    sys.exit(main())
