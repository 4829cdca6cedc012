"""Who may open ``spinevtk serve``'s page: on 127.0.0.1 this machine's users, beyond it only those
with the token.

Listening beyond the loopback interface (``--host``), the server makes a random token (or reads one
from ``--token-file``) and prints the page's URL with it (``...?token=...``). Every HTTP request and
websocket without the token (in the query, or the cookie the first page sets) is refused: 401 when
none is given, 403 for a wrong one. The check is an aiohttp middleware on the web server wslink
(trame's) makes, so it sees the static files and the websocket upgrade alike.
"""

from __future__ import annotations

import hmac
import secrets
import sys

from .._files import read_private_lines
from ..errors import ParameterError

__all__ = ["TOKEN_PARAM", "TOKEN_COOKIE", "LOOPBACK_HOSTS", "needs_token", "make_token", "read_token_file"]

TOKEN_PARAM = "token"  # the query parameter of the printed URL
TOKEN_COOKIE = "spinevtk_token"  # set by the first page opened with the token: the page's own requests
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
TOKEN_BYTES = 32  # of randomness: 43 URL-safe characters


def needs_token(host: str) -> bool:
    """Whether a server on ``host`` must ask for a token (anything but 127.0.0.1, localhost, ::1)."""
    return host not in LOOPBACK_HOSTS


def make_token() -> str:
    """A new random token (:data:`TOKEN_BYTES` bytes from :mod:`secrets`, URL-safe)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def read_token_file(path) -> str:
    """The token on the first line of ``path`` (at least 16 characters, no spaces).

    Raises
    ------
    ParameterError
        The file cannot be read, or its first line is not a token (its content never quoted).
    """
    lines, shared = read_private_lines(path, "--token-file")
    token = lines[0].strip() if lines else ""
    if len(token) < 16 or any(c.isspace() for c in token) or not token.isascii():
        raise ParameterError(
            f"--token-file {path}: the first line must be a token of 16 or more ASCII characters"
        )
    if shared:
        print(f"spinevtk serve: warning: --token-file {path} is readable by other users", file=sys.stderr)
    return token


def _matches(given: str | None, token: str) -> bool:
    return given is not None and hmac.compare_digest(given.encode(), token.encode())


def token_middleware(token: str):
    """An aiohttp middleware refusing every request without ``token`` (query or cookie)."""
    from aiohttp import web

    refusal = "spinevtk serve: this page needs its token: open the URL spinevtk serve printed\n"

    @web.middleware
    async def spinevtk_token(request, handler):
        in_query = _matches(request.query.get(TOKEN_PARAM), token)
        if not (in_query or _matches(request.cookies.get(TOKEN_COOKIE), token)):
            given = TOKEN_PARAM in request.query or TOKEN_COOKIE in request.cookies
            return web.Response(status=403 if given else 401, text=refusal)
        try:
            response = await handler(request)
        except web.HTTPException as redirect:  # "/" answers with a redirect to index.html
            if in_query:
                _set_cookie(redirect, token)
            raise
        if in_query and not response.prepared:
            _set_cookie(response, token)
        return response

    return spinevtk_token


def _set_cookie(response, token: str) -> None:
    response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="Strict", path="/")


def guard(wslink_server, token: str) -> None:
    """Put the token check in front of everything the web server serves (before it starts)."""
    from aiohttp import web

    app = getattr(wslink_server, "app", None)
    if not isinstance(app, web.Application):
        raise ParameterError("a token needs trame's aiohttp web server (wslink's default backend)")
    app.middlewares.insert(0, token_middleware(token))
