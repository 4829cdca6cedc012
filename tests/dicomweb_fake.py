"""A small DICOMweb server for the tests, on 127.0.0.1 only: QIDO-RS, WADO-RS and STOW-RS over a
folder of DICOM files, with HTTP basic and bearer authentication, and misbehaviours on demand
(wrong content types, truncated multipart, a claimed 10 GB body, replies that hang, redirects to
another host).
"""

from __future__ import annotations

import base64
import io
import json
import re
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pydicom

BOUNDARY = "spinevtk-test-boundary"
MISBEHAVIOURS = (
    "wrong content type",  # QIDO answers HTML, WADO answers JSON
    "truncated multipart",  # the series' multipart stops half-way through its last part, no closing boundary
    "claims 10 GB",  # Content-Length of 10 GB, then zeros for as long as the client reads
    "streams 10 GB",  # no Content-Length: zeros until the client hangs up
    "hangs",  # headers of a series reply, then nothing
    "redirects",  # every request redirected to 127.0.0.2 (another host), same port
    "server error",  # HTTP 500 on fetches
    "dies mid-series",  # a whole series refused (500); then 2 instances served and the connection cut on the rest
)
# faults in what is served rather than how (tests/test_pacs_errors.py)
INTEGRITY_FAULTS = (
    "refuses series",  # a whole series refused (500); each instance served on its own
    "wrong instance",  # a series' last instance replaced by its first; one asked alone answered by another
    "short pixels",  # the last instance of every reply with half its pixel data (a valid file otherwise)
    "refuses stores",  # STOW-RS answered with every instance in FailedSOPSequence (reason 0xA700)
)


class FakeDicomweb:
    """Serve ``files`` as one DICOMweb root at ``url`` (``http://127.0.0.1:PORT/dicom-web``).

    Parameters
    ----------
    files : list of Path
        The instances served (one or more studies).
    users : dict, optional
        user -> password accepted with HTTP basic.
    tokens : set, optional
        Bearer tokens accepted. With neither, no authentication is asked.
    """

    def __init__(self, files, users=None, tokens=None):
        self.instances = {}
        for path in files:
            ds = pydicom.dcmread(path, stop_before_pixels=True)
            key = (str(ds.StudyInstanceUID), str(ds.SeriesInstanceUID), str(ds.SOPInstanceUID))
            self.instances[key] = (Path(path), ds)
        self.users, self.tokens = dict(users or {}), set(tokens or ())
        self.misbehaviour: str | None = None
        self.requests: list[dict] = []  # method, path, headers of every request seen
        self.stored: list[bytes] = []
        self.release = threading.Event()  # set to end the replies that hang
        self.lock, self.served = threading.Lock(), 0  # instances served ("dies mid-series")
        handler = type("Handler", (_Handler,), {"fake": self})
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/dicom-web"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.release.set()
        self.httpd.shutdown()
        self.httpd.server_close()

    def authorised(self, header: str | None) -> bool:
        if not self.users and not self.tokens:
            return True
        if not header:
            return False
        kind, _, value = header.partition(" ")
        if kind.lower() == "bearer":
            return value in self.tokens
        if kind.lower() == "basic":
            user, _, password = base64.b64decode(value).decode().partition(":")
            return self.users.get(user) == password and user in self.users
        return False


def _element(vr: str, value) -> dict:
    return {"vr": vr, "Value": [value]}


class _Handler(BaseHTTPRequestHandler):
    fake: FakeDicomweb
    protocol_version = "HTTP/1.1"

    def log_message(self, *args):  # quiet
        pass

    def _send(self, status: int, body: bytes, content_type: str, extra=()):
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        for name, value in extra:
            self.send_header(name, value)
        self.end_headers()
        self.wfile.write(body)

    def _json(self, items):
        self._send(200, json.dumps(items).encode(), "application/dicom+json")

    def _gate(self) -> bool:
        fake = self.fake
        fake.requests.append({"method": self.command, "path": self.path, "headers": dict(self.headers)})
        if fake.misbehaviour == "redirects":
            target = f"http://127.0.0.2:{fake.port}{self.path}"
            self._send(302, b"", "text/plain", [("Location", target)])
            return False
        if not fake.authorised(self.headers.get("Authorization")):
            self._send(401, b"login needed", "text/plain", [("WWW-Authenticate", 'Basic realm="test"')])
            return False
        return True

    def do_GET(self):  # noqa: N802 - the http.server name
        if not self._gate():
            return
        fake = self.fake
        path = self.path.split("?")[0].rstrip("/")
        parts = path.split("/")[2:]  # after /dicom-web
        if fake.misbehaviour == "wrong content type" and len(parts) in (1, 3, 5):
            self._send(200, b"<html>a login page</html>", "text/html")
            return
        if parts == ["studies"]:
            studies = {}
            for (study, _, _), (_, ds) in fake.instances.items():
                studies[study] = {
                    "0020000D": _element("UI", study),
                    "00100020": _element("LO", str(ds.get("PatientID", ""))),
                }
            self._json(list(studies.values()))
        elif len(parts) == 3 and parts[2] == "series":
            series = {}
            for (study, uid, _), (_, ds) in fake.instances.items():
                if study == parts[1]:
                    count = sum(1 for s, u, _ in fake.instances if s == study and u == uid)
                    series[uid] = {
                        "0020000E": _element("UI", uid),
                        "00200011": _element("IS", int(ds.get("SeriesNumber", 0) or 0)),
                        "00080060": _element("CS", str(ds.get("Modality", ""))),
                        "00201209": _element("IS", count),
                    }
            self._json(list(series.values()))
        elif len(parts) == 5 and parts[4] == "instances":
            found = [k for k in fake.instances if k[0] == parts[1] and k[1] == parts[3]]
            self._json([{"00080018": _element("UI", sop)} for _, _, sop in found])
        elif len(parts) in (4, 6) and parts[2] == "series":
            keys = [
                k
                for k in fake.instances
                if k[0] == parts[1] and k[1] == parts[3] and (len(parts) == 4 or k[2] == parts[5])
            ]
            self._instances(sorted(keys))
        else:
            self._send(404, b"", "text/plain")

    def _instances(self, keys):
        fake = self.fake
        if fake.misbehaviour == "dies mid-series":
            if len(keys) > 1:
                self._send(500, b"busy", "text/plain")
                return
            with fake.lock:
                fake.served += 1
                dead = fake.served > 2
            if dead:  # gone: no reply at all, the connection dropped
                self.close_connection = True
                self.connection.shutdown(2)
                return
        if fake.misbehaviour == "server error":
            self._send(500, b"oops", "text/plain")
            return
        if fake.misbehaviour == "wrong content type":
            self._send(200, b'{"not": "dicom"}', "application/json")
            return
        content_type = f'multipart/related; type="application/dicom"; boundary={BOUNDARY}'
        if fake.misbehaviour in ("claims 10 GB", "streams 10 GB"):
            self.send_response(200)
            self.send_header("Content-Type", content_type)
            if fake.misbehaviour == "claims 10 GB":
                self.send_header("Content-Length", str(10 * 10**9))
            else:
                self.send_header("Connection", "close")
                self.close_connection = True
            self.end_headers()
            head = f"--{BOUNDARY}\r\nContent-Type: application/dicom\r\n\r\n".encode()
            try:
                self.wfile.write(head)
                zeros = b"\0" * (1 << 20)
                for _ in range(10_000):  # until the client hangs up (10 GB at most)
                    self.wfile.write(zeros)
            except OSError:
                pass
            return
        if fake.misbehaviour == "hangs":
            self.send_response(200)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", "1000000")
            self.end_headers()
            self.wfile.flush()
            fake.release.wait(120)
            return
        if fake.misbehaviour == "refuses series" and len(keys) > 1:
            self._send(500, b"series retrieval disabled", "text/plain")
            return
        if fake.misbehaviour == "wrong instance":
            siblings = sorted(k for k in fake.instances if k[:2] == keys[0][:2])
            keys = keys[:-1] + [keys[0]] if len(keys) > 1 else [next(k for k in siblings if k != keys[0])]
        body = b""
        for number, key in enumerate(keys):
            body += f"--{BOUNDARY}\r\nContent-Type: application/dicom\r\n\r\n".encode()
            raw = fake.instances[key][0].read_bytes()
            if fake.misbehaviour == "short pixels" and number == len(keys) - 1:
                raw = _with_half_the_pixels(fake.instances[key][0])
            body += raw + b"\r\n"
        body += f"--{BOUNDARY}--\r\n".encode()
        if fake.misbehaviour == "truncated multipart":
            body = body[: len(body) - len(fake.instances[keys[-1]][0].read_bytes()) // 2]
        self._send(200, body, content_type)

    def do_POST(self):  # noqa: N802 - STOW-RS
        if not self._gate():
            return
        length = int(self.headers.get("Content-Length", 0))
        body = self.rfile.read(length)
        self.fake.stored.append(body)
        sops = re.findall(rb"\x08\x00\x18\x00UI..([0-9.]+)", body)
        reply = {
            "00081199": {
                "vr": "SQ",
                "Value": [{"00081155": _element("UI", sop.decode())} for sop in sops],
            }
        }
        if self.fake.misbehaviour == "refuses stores":
            failed = [
                {"00081155": _element("UI", sop.decode()), "00081197": _element("US", 0xA700)} for sop in sops
            ]
            reply = {"00081198": {"vr": "SQ", "Value": failed}}
        self._send(200, json.dumps(reply).encode(), "application/dicom+json")


def _with_half_the_pixels(path) -> bytes:
    """The instance at ``path`` rewritten with the first half of its pixel data only."""
    ds = pydicom.dcmread(path)
    ds.PixelData = ds.PixelData[: len(ds.PixelData) // 2]
    buffer = io.BytesIO()
    ds.save_as(buffer, enforce_file_format=True)
    return buffer.getvalue()


def wait_until(condition, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return False
