"""A private Orthanc PACS for tests and benchmarks: its own process, port and storage folder.

Debian's ``orthanc`` and ``orthanc-dicomweb`` packages provide the server and its DICOMweb
plugin; :class:`OrthancServer` starts the binary for 127.0.0.1 only with a generated configuration,
loads instances through the REST API and stops it again. Nothing of a system Orthanc is used.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

from ..errors import SpinevtkError

__all__ = ["OrthancServer", "orthanc_missing", "free_port"]

DICOMWEB_PLUGIN_FOLDERS = ("/usr/share/orthanc/plugins", "/usr/lib/orthanc")


def _binary() -> str | None:
    return shutil.which("Orthanc") or next(
        (p for p in ("/usr/sbin/Orthanc", "/usr/bin/Orthanc") if os.path.exists(p)), None
    )


def _dicomweb_plugin() -> str | None:
    for folder in DICOMWEB_PLUGIN_FOLDERS:
        for name in sorted(Path(folder).glob("libOrthancDicomWeb.so*")) if os.path.isdir(folder) else ():
            return str(name)
    return None


def orthanc_missing() -> str | None:
    """Why no private Orthanc can be started here (None when it can)."""
    if _binary() is None:
        return "the Orthanc binary is missing (Debian package orthanc)"
    if _dicomweb_plugin() is None:
        return "Orthanc's DICOMweb plugin is missing (Debian package orthanc-dicomweb)"
    try:
        import requests  # noqa: F401
    except ImportError:
        return "requests is missing (pip install -e '.[pacs]')"
    return None


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class OrthancServer:
    """An Orthanc process of its own on 127.0.0.1, storing into a temporary folder.

    Parameters
    ----------
    storage : str or os.PathLike, optional
        Folder for the configuration, database and files (default: a new temporary folder,
        removed by :meth:`stop`).
    start_timeout_s : float
        Seconds to wait for the REST API to answer.
    lua_script : str, optional
        Lua code Orthanc runs (for instance an ``IncomingHttpRequestFilter`` refusing requests).
    users : dict of str to str, optional
        Registered users (name -> password): authentication is then required of every request
        (``AuthenticationEnabled``); this object's own calls log in as the first of them.

    Examples
    --------
    >>> with OrthancServer() as pacs:                  # doctest: +SKIP
    ...     pacs.upload(["IM0001.dcm"])
    ...     sv.list_series(pacs.dicomweb_url, study=...)
    """

    def __init__(
        self,
        storage=None,
        start_timeout_s: float = 60.0,
        lua_script: str | None = None,
        users: dict | None = None,
    ):
        reason = orthanc_missing()
        if reason:
            raise SpinevtkError(f"cannot start Orthanc: {reason}")
        self._own_folder = storage is None
        self.folder = Path(tempfile.mkdtemp(prefix="spinevtk-orthanc-") if storage is None else storage)
        self.http_port, self.dicom_port = free_port(), free_port()
        self.url = f"http://127.0.0.1:{self.http_port}"
        # this object's own requests (readiness, upload, REST) log in as the first user. (No HTTPS
        # here: Debian's Orthanc 1.10.1 exits on SIGSEGV at its first TLS request under OpenSSL 3;
        # tests put a TLS proxy in front of it instead.)
        self._requests = {"auth": next(iter(users.items())) if users else None}
        self.dicomweb_url = f"{self.url}/dicom-web"
        self.storage = self.folder / "storage"
        config = {
            "Name": "spinevtk-test",
            "StorageDirectory": str(self.storage),
            "IndexDirectory": str(self.storage),
            "HttpPort": self.http_port,
            "DicomPort": self.dicom_port,
            # the DICOM (C-STORE) listener binds every interface: DICOMweb over HTTP is all we use
            "DicomServerEnabled": False,
            # Orthanc 1.10 has no bind address: its HTTP server listens on every interface and
            # this makes it refuse every client that is not on 127.0.0.1
            "RemoteAccessAllowed": False,
            "AuthenticationEnabled": bool(users),
            "RegisteredUsers": dict(users or {}),
            "HttpServerEnabled": True,
            "Plugins": [_dicomweb_plugin()],
            "DicomWeb": {
                "Enable": True,
                "Root": "/dicom-web/",
                "EnableWado": True,
                "StudiesMetadata": "Full",
            },
            "StableAge": 1,
            "MaximumStorageCacheSize": 0,  # every read goes to the storage folder (tests remove files there)
            "SaveJobs": False,
        }
        if lua_script:
            (self.folder / "filter.lua").write_text(lua_script)
            config["LuaScripts"] = [str(self.folder / "filter.lua")]
        self.config_path = self.folder / "orthanc.json"
        self.config_path.write_text(json.dumps(config, indent=2))
        self.log_path = self.folder / "orthanc.log"
        self._log = open(self.log_path, "wb")
        self.process = subprocess.Popen(
            [_binary(), str(self.config_path)], stdout=self._log, stderr=subprocess.STDOUT, cwd=self.folder
        )
        self._wait(start_timeout_s)

    def _wait(self, timeout_s: float) -> None:
        import requests

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                self.stop()
                raise SpinevtkError(
                    f"Orthanc exited with status {self.process.returncode}; see {self.log_path}"
                )
            try:
                if requests.get(f"{self.url}/system", timeout=2, **self._requests).ok:
                    return
            except requests.RequestException:
                time.sleep(0.1)
        self.stop()
        raise SpinevtkError(f"Orthanc did not answer on {self.url} within {timeout_s:g} s")

    def upload(self, files) -> list[str]:
        """POST each DICOM file to ``/instances``; returns Orthanc's instance ids."""
        import requests

        ids = []
        with requests.Session() as session:
            for name in files:
                reply = session.post(
                    f"{self.url}/instances", data=Path(name).read_bytes(), timeout=60, **self._requests
                )
                if not reply.ok:
                    raise SpinevtkError(
                        f"Orthanc refused {name}: HTTP {reply.status_code} {reply.text[:200]}"
                    )
                ids.append(reply.json()["ID"])
        return ids

    def rest(self, method: str, path: str, **kwargs):
        """One call of Orthanc's REST API (``path`` such as ``/studies``); returns the JSON reply."""
        import requests

        reply = requests.request(method, f"{self.url}{path}", timeout=60, **{**self._requests, **kwargs})
        reply.raise_for_status()
        return reply.json() if reply.content else None

    def stop(self) -> None:
        """Stop the process (SIGTERM, then SIGKILL after 20 s) and remove a temporary folder."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        if self._own_folder:
            shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
