"""Thin wrapper: the benchmark lives in spinevtk.bench.web (the browser tests share its helpers)."""

import sys

from spinevtk.bench.web import main

if __name__ == "__main__":
    sys.exit(main())
