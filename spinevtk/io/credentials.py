"""Credentials for a DICOMweb server: HTTP basic, a bearer token, extra headers, certificates.

The secrets live in one :class:`Credentials` object that never shows them: its ``repr`` hides them
(Dask logs a failed task's arguments), and :meth:`Credentials.scrub` takes them out of any text
before it becomes an error message.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from .._files import read_private_lines
from ..errors import ParameterError, SpinevtkWarning

__all__ = ["Credentials", "TOKEN_ENV", "read_auth_file"]

TOKEN_ENV = "SPINEVTK_DICOMWEB_TOKEN"
HIDDEN = "***"


class Credentials:
    """How to authenticate to a DICOMweb server and check its certificate.

    Parameters
    ----------
    auth : (str, str), optional
        User name and password for HTTP basic authentication.
    token : str, optional
        A bearer token (``Authorization: Bearer ...``). Without ``auth`` and ``token``,
        ``$SPINEVTK_DICOMWEB_TOKEN`` when it is set.
    headers : dict of str to str, optional
        Extra request headers (an API key); their values are treated as secrets too.
    verify : bool or str
        Check the server's HTTPS certificate (True, the default: the system's trusted
        authorities), against a CA bundle (a PEM file's path), or not at all (False: warns).
    """

    def __init__(self, auth=None, token=None, headers=None, verify=True):
        if auth is not None and not (
            isinstance(auth, (tuple, list)) and len(auth) == 2 and all(isinstance(v, str) for v in auth)
        ):
            raise ParameterError("auth must be (user, password), two strings")
        if token is not None and not (isinstance(token, str) and token.strip()):
            raise ParameterError("token must be a non-empty string")
        if auth is not None and token is not None:
            raise ParameterError("pass auth= (HTTP basic) or token= (bearer), not both")
        if auth is None and token is None and os.environ.get(TOKEN_ENV, "").strip():
            token = os.environ[TOKEN_ENV].strip()
        headers = dict(headers or {})
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in headers.items()):
            raise ParameterError("headers must map header names to string values")
        if not isinstance(verify, (bool, str, os.PathLike)):
            raise ParameterError(
                f"verify must be True, False or a CA bundle's path, got {type(verify).__name__}"
            )
        if isinstance(verify, (str, os.PathLike)):
            verify = str(verify)
            if not Path(verify).is_file():
                raise ParameterError(f"verify: no CA bundle at {verify}")
        self.auth = tuple(auth) if auth is not None else None
        self.token = token.strip() if token is not None else None
        self.headers = headers
        self.verify = verify

    @property
    def given(self) -> bool:
        """Whether any credential (password, token or header) will be sent."""
        return bool(self.auth or self.token or self.headers)

    def secrets(self) -> list[str]:
        """Every secret value, longest first (what :meth:`scrub` hides)."""
        values = [self.token] if self.token else []
        if self.auth:
            values.append(self.auth[1])
        values += list(self.headers.values())
        if self.auth:  # the Basic header's base64 of "user:password", should a library echo it
            import base64

            values.append(base64.b64encode(f"{self.auth[0]}:{self.auth[1]}".encode()).decode())
        return sorted((v for v in values if v), key=len, reverse=True)

    def scrub(self, text: str) -> str:
        """``text`` with every secret replaced by ``***``."""
        for secret in self.secrets():
            text = text.replace(secret, HIDDEN)
        return text

    def session(self):
        """A ``requests.Session`` that sends these credentials and checks certificates so."""
        import requests

        session = requests.Session()
        if self.auth:
            session.auth = requests.auth.HTTPBasicAuth(*self.auth)
        if self.token:
            session.headers["Authorization"] = f"Bearer {self.token}"
        session.headers.update(self.headers)
        if self.verify is False:
            warnings.warn(
                "HTTPS certificate verification is off (verify=False): anyone between here and the "
                "server can read and change what is sent, credentials included",
                SpinevtkWarning,
                stacklevel=4,
            )
            import urllib3

            urllib3.disable_warnings(urllib3.exceptions.InsecureRequestWarning)  # said once, above
        session.verify = self.verify
        if self.verify is not True:
            # requests lets $REQUESTS_CA_BUNDLE / $CURL_CA_BUNDLE override a session's verify (its
            # issue 3829): the adapters below send every request with the verify asked for here
            adapter = _VerifyingAdapter(self.verify)
            session.mount("https://", adapter)
            session.mount("http://", adapter)
        return session

    def __repr__(self) -> str:
        kinds = [k for k, v in (("basic", self.auth), ("token", self.token), ("headers", self.headers)) if v]
        return f"Credentials({', '.join(kinds) or 'none'}; secrets hidden; verify={self.verify!r})"

    __str__ = __repr__

    def __reduce__(self):  # picklable for Dask workers, with the values themselves
        return (_rebuild, (self.auth, self.token, self.headers, self.verify))


def _verifying_adapter_class():
    from requests.adapters import HTTPAdapter

    class VerifyingAdapter(HTTPAdapter):
        """An adapter that checks certificates as it was told, whatever the environment says."""

        def __init__(self, verify):
            super().__init__()
            self._verify = verify

        def send(self, request, **kwargs):
            kwargs["verify"] = self._verify
            return super().send(request, **kwargs)

    return VerifyingAdapter


def _VerifyingAdapter(verify):  # noqa: N802 - made on first use: requests is imported lazily
    return _verifying_adapter_class()(verify)


def _rebuild(auth, token, headers, verify) -> Credentials:
    credentials = Credentials.__new__(Credentials)
    credentials.auth, credentials.token, credentials.headers, credentials.verify = (
        auth,
        token,
        headers,
        verify,
    )
    return credentials


def read_auth_file(path) -> dict:
    """The credentials in an auth file, as keyword arguments of :class:`Credentials`.

    The file's first line is ``user:password`` (HTTP basic) or ``Bearer <token>``. Passwords are
    never taken from the command line (``ps`` shows every process's arguments); a file readable by
    other users is used with a warning.

    Raises
    ------
    ParameterError
        The file is missing, empty or neither form (the message never quotes its content).
    """
    lines, shared = read_private_lines(path, "--auth-file")
    if shared:
        warnings.warn(
            f"--auth-file {path} is readable by other users (chmod 600 it)", SpinevtkWarning, stacklevel=2
        )
    line = lines[0].strip() if lines else ""
    if line.lower().startswith("bearer "):
        return {"token": line[7:].strip()}
    user, colon, password = line.partition(":")
    if not colon or not user or not password:
        raise ParameterError(f"--auth-file {path}: the first line must be user:password or 'Bearer <token>'")
    return {"auth": (user, password)}
