"""Progress bars that appear only where someone is watching."""

from __future__ import annotations

import sys


def show_progress(progress: bool | None) -> bool:
    """True to draw a bar: ``progress`` itself, or (None) whether stderr is a terminal."""
    if progress is None:
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    return bool(progress)


def progress_bar(iterable, description: str, progress: bool | None, total: int | None = None):
    """Wrap ``iterable`` in a tqdm bar when :func:`show_progress` says so."""
    if not show_progress(progress):
        return iterable
    from tqdm.auto import tqdm

    return tqdm(iterable, desc=description, total=total, leave=False, unit="file")
