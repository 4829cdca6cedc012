"""Serving the web viewer: trame (the ``web`` extra), ports, the warning when the page is
reachable beyond this machine, and trame kept off spinevtk's own command line."""

from __future__ import annotations

import contextlib
import sys

from ..errors import ParameterError, SpinevtkError
from .access import needs_token

__all__ = ["free_port", "LOCAL_HOST"]

LOCAL_HOST = "127.0.0.1"


def _trame():
    try:
        from trame.app import get_server
        from trame.ui.vuetify3 import SinglePageWithDrawerLayout
        from trame.widgets import html, vuetify3
        from trame.widgets import vtk as vtk_widgets
    except ImportError as exc:
        raise SpinevtkError(
            f"the web viewer needs the web extra (pip install 'spinevtk[web]'): {exc}"
        ) from None
    return get_server, SinglePageWithDrawerLayout, html, vuetify3, vtk_widgets


def free_port(host: str = LOCAL_HOST) -> int:
    """A TCP port nobody listens on now."""
    import socket

    with socket.socket() as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


def _warn_if_exposed(host: str, with_token: bool) -> None:
    """Said on stderr at once (not a deferred warning): the server runs until interrupted."""
    if needs_token(host):
        print(
            f"spinevtk serve: warning: listening on {host}, not only on this machine: whoever has the "
            "printed URL (its token) sees the images and can drive the viewer; the token travels unencrypted "
            "(plain HTTP): use it on a network you trust, or behind an HTTPS proxy",
            file=sys.stderr,
            flush=True,
        )
    elif with_token:
        print("spinevtk serve: the page asks for the token of the printed URL", file=sys.stderr, flush=True)


def _check_port(host: str, port: int) -> None:
    """A port already taken or a host that is not this machine's, named before the volume is read."""
    import socket

    if not 0 <= int(port) <= 65535:
        raise ParameterError(f"port must be 0..65535, got {port!r}")
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
            probe.bind((host, int(port)))
    except OSError as exc:
        raise SpinevtkError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def _argv_of_our_own():
    """trame's server parses sys.argv for its own options (--port, --host, ...): hide ours from it."""
    saved = sys.argv
    sys.argv = saved[:1]
    try:
        yield
    finally:
        sys.argv = saved
