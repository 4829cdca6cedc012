"""Writing files so that an interrupted run never leaves a half-written one behind, and reading the
files that hold secrets."""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path

from .errors import ParameterError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path, mode=None):
    """Yield a temporary path next to ``path``; on success it is renamed to ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was. The file gets
    the usual permissions (0666 less the umask), or ``mode`` (0o600: the user's only).

    Examples
    --------
    >>> with atomic_path("out.png") as tmp:   # doctest: +SKIP
    ...     write_png(tmp)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(handle)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask() if mode is None else mode)  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        full = _no_room(exc)
        if full is not None:
            from .errors import FormatError

            raise FormatError(
                f"cannot write: {full} (a full disk, a quota or a file size limit; nothing was written)", path
            ) from None
        raise


_NO_ROOM = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}  # full, too large, quota


def _no_room(exc: BaseException) -> str | None:
    """What a full disk (or a file size limit, a quota) looks like in ``exc`` or its causes, else
    None. Libraries re-raise the OSError with a message of their own (pydicom: "With tag ... got
    exception: [Errno 27] ..."), so its text is read too."""
    seen = 0
    while exc is not None and seen < 8:
        if isinstance(exc, OSError):
            if exc.errno in _NO_ROOM:
                return os.strerror(exc.errno)
            for number in _NO_ROOM:
                if f"[Errno {number}]" in str(exc):
                    return os.strerror(number)
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return None


def read_private_lines(path, option):
    """The lines of a file that holds a secret (a password, a token), and whether other users may
    read it (its group or others bits set), for ``option`` (the command-line option that named it).

    Raises
    ------
    ParameterError
        The file cannot be read; the message names the option and the path, never the content.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise ParameterError(f"{option} {path}: cannot be read ({exc.strerror or exc})") from None
    return lines, bool(mode & (stat.S_IRGRP | stat.S_IROTH))
