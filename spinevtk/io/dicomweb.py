"""DICOMweb input: studies and series listed with QIDO-RS, instances fetched with WADO-RS.

Fetched instances are kept as DICOM files in a local cache keyed by SOPInstanceUID and then read
by the folder reader, so a series from a PACS gets exactly the grouping, geometry, values and
error rules of the same files on disk.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from .._files import atomic_path
from .._progress import progress_bar
from ..errors import DicomError, ParameterError, SpinevtkError
from .credentials import TOKEN_ENV, Credentials

__all__ = ["DicomwebServer", "is_dicomweb_url", "default_cache_dir", "CACHE_ENV", "DEFAULT_CACHE_MAX_BYTES"]

CACHE_ENV = "SPINEVTK_DICOMWEB_CACHE"
DEFAULT_CACHE_MAX_BYTES = 20 << 30  # 20 GiB: some fifty 500-slice CT series
CACHE_FILE_MODE, CACHE_DIR_MODE = 0o600, 0o700  # patient data: the user's only
_UID = re.compile(r"^[0-9]+(\.[0-9]+)*$")


def is_dicomweb_url(path) -> bool:
    """True when ``path`` is an ``http://`` or ``https://`` address (or a :class:`DicomwebServer`)."""
    return isinstance(path, DicomwebServer) or (
        isinstance(path, str) and path.lower().startswith(("http://", "https://"))
    )


def default_cache_dir() -> Path:
    """``$SPINEVTK_DICOMWEB_CACHE``, else ``$XDG_CACHE_HOME/spinevtk/dicomweb`` (``~/.cache`` by default)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "spinevtk" / "dicomweb"


class _HttpStatusError(DicomError):
    """The server answered with an HTTP error status."""


class FetchedFiles(list):
    """Cached DICOM files of one fetch; its text names the server and study, for error messages.

    Attributes
    ----------
    fetched, from_cache : int
        Instances downloaded by this fetch, and instances found in the cache.
    """

    def __init__(self, files, label: str, fetched: int, from_cache: int):
        super().__init__(files)
        self.label, self.fetched, self.from_cache = label, fetched, from_cache

    def __str__(self) -> str:
        return self.label

    __repr__ = __str__


class DicomwebServer:
    """A DICOMweb root (QIDO-RS, WADO-RS, STOW-RS) with a local instance cache.

    Parameters
    ----------
    url : str
        The DICOMweb root, such as ``https://pacs.example.org/dicom-web``. A ``user:password@``
        in it is taken out of the URL and used as ``auth``.
    cache_dir : str or os.PathLike, optional
        Folder of the cached instances, one ``<SOPInstanceUID>.dcm`` each (default
        :func:`default_cache_dir`). Files are made readable by the user only (0600, the folder
        0700).
    timeout_s : float
        Seconds to wait for the server to connect or answer, per request.
    workers : int
        Instances fetched at once.
    auth : (str, str), optional
        User and password for HTTP basic authentication.
    token : str, optional
        A bearer token; without ``auth`` and ``token``, ``$SPINEVTK_DICOMWEB_TOKEN`` if set.
    headers : dict, optional
        Extra request headers (an API key).
    verify : bool or str
        HTTPS certificate verification: True (default), a CA bundle's path, or False (warns).
    cache_max_bytes : int, optional
        Size limit of the cache (default :data:`DEFAULT_CACHE_MAX_BYTES`); after each fetch the
        least recently used instances go first, never those of the fetch itself.
    max_reply_bytes : int, optional
        Largest reply accepted (default: the reader's memory budget); a longer one is cut off
        and refused, whatever its Content-Length claims.

    Passwords and tokens never appear in an error, a log, the cache or the ``repr``.

    Examples
    --------
    >>> server = DicomwebServer("http://127.0.0.1:8042/dicom-web")   # doctest: +SKIP
    >>> [s["StudyInstanceUID"] for s in server.studies()]             # doctest: +SKIP
    """

    def __init__(
        self,
        url: str,
        cache_dir=None,
        timeout_s: float = 30.0,
        workers: int = 8,
        *,
        auth=None,
        token=None,
        headers=None,
        verify=True,
        cache_max_bytes=None,
        max_reply_bytes=None,
    ):
        if not (isinstance(url, str) and url.lower().startswith(("http://", "https://"))):
            raise ParameterError("a DICOMweb root must be an http:// or https:// address")
        url, auth = _split_user_info(url, auth)
        if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
            raise ParameterError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
        if not (isinstance(workers, int) and workers >= 1):
            raise ParameterError(f"workers must be a positive integer, got {workers!r}")
        for name, value in (("cache_max_bytes", cache_max_bytes), ("max_reply_bytes", max_reply_bytes)):
            if value is not None and not (
                isinstance(value, int) and not isinstance(value, bool) and value > 0
            ):
                raise ParameterError(f"{name} must be a positive number of bytes, got {value!r}")
        try:
            import dicomweb_client  # noqa: F401
        except ImportError:
            raise DicomError(
                "reading from DICOMweb needs dicomweb-client: pip install 'spinevtk[pacs]'", url
            ) from None
        self.url = url.rstrip("/")
        self.credentials = Credentials(auth=auth, token=token, headers=headers, verify=verify)
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self.cache_max_bytes = DEFAULT_CACHE_MAX_BYTES if cache_max_bytes is None else cache_max_bytes
        self.max_reply_bytes = max_reply_bytes
        self.timeout_s = float(timeout_s)
        self.workers = workers
        self._local = threading.local()
        self._origin = _origin(self.url)

    def __repr__(self) -> str:
        return f"DicomwebServer({self.url!r})"

    __str__ = __repr__

    @property
    def client(self):
        """The ``dicomweb_client.DICOMwebClient`` of this thread (a requests session is not shared across threads)."""
        if getattr(self._local, "client", None) is None:
            from dicomweb_client import DICOMwebClient

            session = self.credentials.session()
            session.hooks["response"].append(self._check_reply)
            client = DICOMwebClient(self.url, session=session, timeout=self.timeout_s)
            client.set_http_retry_params(retry=False)  # a down server is said at once, not after back-offs
            self._local.client = client
        return self._local.client

    def _check_reply(self, response, *args, **kwargs):
        """Every reply (redirects too): no redirect off the server, and no body beyond the limit."""
        if response.is_redirect:
            target = response.headers.get("Location", "")
            from urllib.parse import urljoin

            if _origin(urljoin(response.url, target)) != self._origin:
                response.close()
                raise DicomError(
                    f"the server redirects to another host ({_origin(urljoin(response.url, target))}): "
                    "refused, credentials are sent to this server only",
                    self.url,
                )
        limit = self.max_reply_bytes or _default_reply_limit()
        claimed = response.headers.get("Content-Length", "")
        if claimed.isdigit() and int(claimed) > limit:
            response.close()
            raise DicomError(
                f"the server's reply claims {int(claimed)} bytes, more than the {limit} accepted "
                "(max_reply_bytes=)",
                self.url,
            )
        _bound_body(response, limit, self.url)
        return response

    @contextmanager
    def _calls(self, what: str):
        """Turn the HTTP and DICOM errors of a request into one-line DicomErrors naming the URL,
        with every secret taken out."""
        try:
            yield
        except SpinevtkError as exc:  # ours already (a cut reply, a full disk): scrubbed, one line
            raise type(exc)(self.credentials.scrub(_one_line(str(exc)))) from None
        except Exception as exc:  # noqa: BLE001 - each kind below, anything else said by its name
            raise DicomError(self.credentials.scrub(_one_line(self._explain(what, exc))), self.url) from None

    def _explain(self, what: str, exc: Exception) -> str:
        import requests
        from pydicom.errors import InvalidDicomError

        if isinstance(exc, requests.exceptions.HTTPError):
            status = exc.response.status_code if exc.response is not None else "?"
            reason = exc.response.reason if exc.response is not None else str(exc)
            if status in (401, 403) and self.credentials.given:
                message = (
                    f"{what}: the server refused the credentials (HTTP {status} {reason}); check the "
                    "user, password or token"
                )
            elif status == 401:
                message = (
                    f"{what}: the server asks for credentials (HTTP {status} {reason}): pass auth=(user, "
                    f"password) or token= (or set ${TOKEN_ENV}; spinevtk --auth-file FILE)"
                )
            else:
                message = f"{what}: HTTP {status} {reason}"
            raise _HttpStatusError(self.credentials.scrub(message), self.url) from None
        if isinstance(exc, requests.exceptions.SSLError):
            return (
                f"{what}: the server's HTTPS certificate cannot be verified ({_ssl_reason(exc)}); pass "
                "verify= the CA bundle that signed it"
            )
        if isinstance(exc, requests.exceptions.Timeout) or "timed out" in str(exc).lower():
            # a body that stops mid-way reaches requests as a ConnectionError around a read timeout
            return f"{what}: no answer within {self.timeout_s:g} s (timeout)"
        if isinstance(exc, requests.exceptions.ConnectionError):
            return f"{what}: cannot connect to the DICOMweb server (is it running?)"
        if isinstance(exc, requests.exceptions.JSONDecodeError):
            return f"{what}: the server's reply cannot be read (not JSON: {exc})"
        if isinstance(exc, requests.exceptions.RequestException):
            return f"{what}: {type(exc).__name__}: {exc}"
        if isinstance(exc, (InvalidDicomError, ValueError, KeyError, EOFError, TypeError, AttributeError)):
            return f"{what}: the server's reply cannot be read ({type(exc).__name__}: {exc})"
        return f"{what}: {type(exc).__name__}: {exc}"

    def studies(self) -> list[dict]:
        """Every study on the server (QIDO-RS): UIDs, patient, date, description, counts."""
        with self._calls("listing studies"):
            found = self.client.search_for_studies(
                fields=["NumberOfStudyRelatedSeries", "NumberOfStudyRelatedInstances", "StudyDescription"]
            )
        return sorted(
            (_attributes(item) for item in found),
            key=lambda s: (s.get("StudyDate", ""), s["StudyInstanceUID"]),
        )

    def series(self, study: str) -> list[dict]:
        """The series of ``study`` (QIDO-RS), each with its number of instances."""
        _check_uid(study, "study")
        with self._calls(f"listing the series of study {study}"):
            found = self.client.search_for_series(
                study, fields=["NumberOfSeriesRelatedInstances", "SeriesDescription"]
            )
        if not found:
            raise DicomError(f"no study {study} on the server (HTTP 404 or an empty answer)", self.url)
        return sorted(
            (_attributes(item) for item in found),
            key=lambda s: (s.get("SeriesNumber") or 0, s["SeriesInstanceUID"]),
        )

    def instances(self, study: str, series: str) -> list[str]:
        """SOPInstanceUIDs of one series (QIDO-RS)."""
        _check_uid(study, "study")
        _check_uid(series, "series")
        with self._calls(f"listing the instances of series {series}"):
            found = self.client.search_for_instances(study, series, fields=["SOPInstanceUID"])
        return [_attributes(item)["SOPInstanceUID"] for item in found]

    def only_study(self) -> str:
        """The StudyInstanceUID when the server holds exactly one study; otherwise a ParameterError."""
        studies = self.studies()
        if len(studies) != 1:
            raise ParameterError(
                f"{self.url} holds {len(studies)} studies; pass study= (spinevtk info {self.url} lists them)"
            )
        return studies[0]["StudyInstanceUID"]

    def fetch(self, study: str, series=None, progress=None) -> FetchedFiles:
        """The cached files of a study, or of one of its series (WADO-RS for what is not cached).

        Parameters
        ----------
        study : str
            StudyInstanceUID.
        series : str, optional
            SeriesInstanceUID; None fetches every series of the study.
        progress : bool or None
            A progress bar; None shows it only on a terminal.

        Raises
        ------
        DicomError
            The server is down, does not answer in time, does not hold the study or series, or
            lists instances it then does not deliver (a partial series).
        """
        listed = self.series(study)
        if series is not None:
            _check_uid(series, "series")
            listed = [s for s in listed if s["SeriesInstanceUID"] == series]
            if not listed:
                raise DicomError(f"no series {series} in study {study}", self.url)
        wanted: list[tuple[str, str]] = []
        for entry in listed:
            uid = entry["SeriesInstanceUID"]
            sops = self.instances(study, uid)
            expected = entry.get("NumberOfSeriesRelatedInstances")
            if expected is not None and len(sops) < int(expected):
                raise DicomError(
                    f"partial series {uid}: the server counts {expected} instances but lists {len(sops)}",
                    self.url,
                )
            wanted.extend((uid, sop) for sop in sops)
        for _, sop in wanted:
            _check_uid(sop, "SOP instance")
        self._prepare_cache()
        missing: dict[str, list[str]] = {}
        for uid, sop in wanted:
            cached = self._cached(sop)
            try:
                os.utime(cached)  # used now: the last to go when the cache is trimmed
            except FileNotFoundError:
                missing.setdefault(uid, []).append(sop)
        counts = {uid: sum(1 for u, _ in wanted if u == uid) for uid in missing}
        failures: list[str] = []
        bar = progress_bar(None, "fetching instances", progress, total=sum(map(len, missing.values())))
        bar_update = getattr(bar, "update", lambda n=1: None)

        def fetch_series(uid):
            # one streamed WADO-RS request per series: Orthanc serves a 140-slice series that way
            # in 0.8 s, one request per instance took 11-18 s whatever the number of threads
            sops = missing[uid]
            if len(sops) == counts[uid] and len(sops) > 1:
                # a server that refuses whole series gets them one by one below
                with contextlib.suppress(_HttpStatusError):
                    for sop in self._download_series(study, uid, set(sops)):
                        bar_update()
            return [(uid, sop) for sop in sops if not self._cached(sop).exists()]

        def fetch_instance(item):
            try:
                self._download(study, *item)
                bar_update()
            except DicomError as exc:
                failures.append(f"{item[1]}: {exc}")

        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            left = [item for items in pool.map(fetch_series, list(missing)) for item in items]
            list(pool.map(fetch_instance, left))
        getattr(bar, "close", lambda: None)()
        label = f"{self.url} study {study}" + (f" series {series}" if series else "")
        if failures:
            raise DicomError(
                f"partial series: {len(failures)} of {len(wanted)} instances could not be fetched "
                f"(first: {sorted(failures)[0]})",
                label,
            )
        n_missing = sum(map(len, missing.values()))
        self.trim_cache(keep={sop for _, sop in wanted})
        return FetchedFiles(
            [str(self._cached(sop)) for _, sop in wanted],
            label,
            fetched=n_missing,
            from_cache=len(wanted) - n_missing,
        )

    def _cached(self, sop: str) -> Path:
        return self.cache_dir / f"{sop}.dcm"

    def _prepare_cache(self) -> None:
        """The cache folder, made if need be, and readable by the user only."""
        self.cache_dir.mkdir(parents=True, exist_ok=True, mode=CACHE_DIR_MODE)
        with contextlib.suppress(OSError):
            if self.cache_dir.stat().st_mode & 0o077:
                os.chmod(self.cache_dir, CACHE_DIR_MODE)

    def trim_cache(self, keep=()) -> int:
        """Remove the least recently used instances until the cache is within ``cache_max_bytes``.

        Parameters
        ----------
        keep : iterable of str
            SOPInstanceUIDs never removed (those just fetched, about to be read).

        Returns
        -------
        int
            Bytes removed.
        """
        keep = {f"{sop}.dcm" for sop in keep}
        entries = []
        with contextlib.suppress(FileNotFoundError):
            for entry in os.scandir(self.cache_dir):
                if entry.name.endswith(".dcm") and entry.is_file(follow_symlinks=False):
                    info = entry.stat(follow_symlinks=False)
                    entries.append((info.st_mtime_ns, info.st_size, entry.name))
        total = sum(size for _, size, _ in entries)
        removed = 0
        for _, size, name in sorted(entries):
            if total - removed <= self.cache_max_bytes:
                break
            if name in keep:
                continue
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.cache_dir / name)
                removed += size
        return removed

    def _download(self, study: str, series: str, sop: str) -> None:
        import pydicom

        with self._calls(f"fetching instance {sop}"):
            ds = self.client.retrieve_instance(study, series, sop, media_types=(("application/dicom", "*"),))
        if str(ds.get("SOPInstanceUID", "")) != sop:
            raise DicomError(
                f"asked for instance {sop}, the server sent {ds.get('SOPInstanceUID', 'none')!r}", self.url
            )
        _check_complete(ds, sop, self.url)
        with atomic_path(self._cached(sop), mode=CACHE_FILE_MODE) as tmp:
            pydicom.dcmwrite(tmp, ds, enforce_file_format=False)

    def _download_series(self, study: str, series: str, wanted: set[str]):
        """Stream one series (WADO-RS) into the cache; yields each SOPInstanceUID written."""
        import pydicom

        with self._calls(f"fetching series {series}"):
            for ds in self.client.iter_series(study, series, media_types=(("application/dicom", "*"),)):
                sop = str(ds.get("SOPInstanceUID", ""))
                if sop in wanted:
                    _check_complete(ds, sop, self.url)
                    with atomic_path(self._cached(sop), mode=CACHE_FILE_MODE) as tmp:
                        pydicom.dcmwrite(tmp, ds, enforce_file_format=False)
                    yield sop

    def store(self, datasets, study: str) -> None:
        """Send ``datasets`` to the server into ``study`` (STOW-RS)."""
        _check_uid(study, "study")
        with self._calls(f"storing {len(datasets)} instances into study {study}"):
            reply = self.client.store_instances(list(datasets), study_instance_uid=study)
        failed = reply.get("FailedSOPSequence") if reply is not None else None
        if failed:
            reasons = sorted({str(item.get("FailureReason", "?")) for item in failed})
            raise DicomError(
                f"the server refused {len(failed)} of {len(datasets)} instances (failure reasons {reasons})",
                self.url,
            )


def as_server(source, cache_dir=None, **connection) -> DicomwebServer:
    """``source`` itself when it is a :class:`DicomwebServer`, else a server for the URL
    (``connection``: ``auth``, ``token``, ``headers``, ``verify`` and the other keywords of
    :class:`DicomwebServer`)."""
    if isinstance(source, DicomwebServer):
        if connection:
            raise ParameterError(
                f"{sorted(connection)} go to DicomwebServer(...), not beside a DicomwebServer already made"
            )
        return source
    return DicomwebServer(source, cache_dir=cache_dir, **connection)


def fetch_for_reading(source, study, series, progress=None, **connection) -> FetchedFiles:
    """The files :func:`spinevtk.read_dicom` reads for a DICOMweb source: one series when its UID is given."""
    server = as_server(source, **connection)
    if study is None:
        study = server.only_study()
    uid = series if isinstance(series, str) else getattr(series, "series_uid", None)
    return server.fetch(study, uid or None, progress=progress)


def _check_uid(uid, what: str) -> None:
    if not (isinstance(uid, str) and len(uid) <= 64 and _UID.match(uid)):
        raise ParameterError(f"{what} must be a DICOM UID (digits and dots, at most 64), got {uid!r}")


def _attributes(item: dict) -> dict:
    """A QIDO-RS JSON item as {keyword: value} of its single-valued attributes."""
    from pydicom.datadict import keyword_for_tag

    out = {}
    for tag, element in item.items():
        values = element.get("Value") or []
        if not values:
            continue
        value = values[0]
        if isinstance(value, dict):  # person names
            value = value.get("Alphabetic", "")
        out[keyword_for_tag(int(tag, 16)) or tag] = value
    return out


def public_name(source) -> str:
    """``source`` as it may be shown and written down: a server's URL without any
    ``user:password@`` (a folder's path as it is)."""
    if isinstance(source, DicomwebServer):
        return source.url
    if is_dicomweb_url(source):
        try:
            return _split_user_info(source, None)[0]
        except ParameterError:
            return "(a DICOMweb URL)"
    return str(source)


def connection_arguments(auth=None, token=None, headers=None, verify=None) -> dict:
    """The connection keywords actually given (``verify=None``: the default, True)."""
    given = {"auth": auth, "token": token, "headers": headers, "verify": verify}
    return {k: v for k, v in given.items() if v is not None}


def _split_user_info(url: str, auth):
    """``http://user:password@host/...`` -> the URL without them, and (user, password) as auth."""
    from urllib.parse import unquote, urlsplit, urlunsplit

    parts = urlsplit(url)
    if parts.username is None and parts.password is None:
        return url, auth
    if auth is not None:
        raise ParameterError("the URL holds a user and password and auth= is given too: pass one")
    host = parts.hostname or ""
    netloc = f"[{host}]" if ":" in host else host
    if parts.port:
        netloc += f":{parts.port}"
    clean = urlunsplit((parts.scheme, netloc, parts.path, parts.query, parts.fragment))
    return clean, (unquote(parts.username or ""), unquote(parts.password or ""))


def _origin(url: str) -> tuple:
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    default = {"http": 80, "https": 443}.get(parts.scheme.lower())
    return parts.scheme.lower(), (parts.hostname or "").lower(), parts.port or default


def _default_reply_limit() -> int:
    from ..io.limits import default_memory_budget

    return default_memory_budget()


def _bound_body(response, limit: int, url: str) -> None:
    """Make reading ``response``'s body stop, and raise, past ``limit`` bytes; and a multipart
    body that ends before its closing boundary (a cut connection) raise instead of handing on
    its last, partial part."""
    raw = getattr(response, "raw", None)
    original = getattr(raw, "stream", None)
    if original is None:
        return
    match = re.search(r'boundary="?([^";]+)"?', response.headers.get("Content-Type", ""))
    closing = f"--{match.group(1)}--".encode() if match else None

    def stream(*args, **kwargs):
        total, tail = 0, b""
        for chunk in original(*args, **kwargs):
            total += len(chunk)
            if total > limit:
                response.close()
                raise DicomError(f"the server's reply runs past {limit} bytes: cut off and refused", url)
            if closing is not None:
                tail = (tail + chunk)[-(len(closing) + 8) :]
            yield chunk
        if closing is not None and closing not in tail:
            raise DicomError(
                f"the server's multipart reply ends after {total} bytes without its closing boundary "
                "(truncated): its last part is not kept",
                url,
            )

    raw.stream = stream


def _check_complete(ds, sop: str, url: str) -> None:
    """Refuse an instance whose native pixel data is shorter than its header says (a cut reply)."""
    if "PixelData" not in ds or ds["PixelData"].is_undefined_length:
        return
    syntax = getattr(getattr(ds, "file_meta", None), "TransferSyntaxUID", None)
    if syntax is not None and syntax.is_compressed:
        return
    rows, columns = int(ds.get("Rows", 0) or 0), int(ds.get("Columns", 0) or 0)
    samples, bits = int(ds.get("SamplesPerPixel", 1) or 1), int(ds.get("BitsAllocated", 0) or 0)
    frames = int(ds.get("NumberOfFrames", 1) or 1)
    expected = (rows * columns * samples * bits * frames + 7) // 8
    found = len(ds.PixelData)
    if found < expected:
        raise DicomError(f"instance {sop} arrived truncated ({found} of {expected} pixel bytes)", url)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _ssl_reason(exc) -> str:
    text = str(exc)
    match = re.search(r"certificate verify failed: ([^(')\]]+)", text)
    return match.group(1).strip() if match else "SSL error"
