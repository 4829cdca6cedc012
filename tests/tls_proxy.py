"""A TLS front for a plain HTTP server, on 127.0.0.1 only: the tests' HTTPS endpoint.

Debian's Orthanc 1.10.1 exits on SIGSEGV at its first HTTPS request under OpenSSL 3 (its own
``SslEnabled``), so the HTTPS tests put this in front of its HTTP port: the client's certificate
checks meet a real TLS server with the self-signed certificate the test makes.
"""

from __future__ import annotations

import socket
import ssl
import threading


class TlsProxy:
    """Accept TLS on ``https://127.0.0.1:PORT`` and relay the bytes to ``127.0.0.1:target_port``."""

    def __init__(self, target_port: int, certificate, key):
        self.target_port = target_port
        self.context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        self.context.load_cert_chain(str(certificate), str(key))
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.url = f"https://127.0.0.1:{self.port}"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self.listener.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            threading.Thread(target=self._relay, args=(client,), daemon=True).start()

    def _relay(self, client) -> None:
        try:
            secure = self.context.wrap_socket(client, server_side=True)
        except (ssl.SSLError, OSError):  # a client that does not trust the certificate hangs up here
            client.close()
            return
        upstream = socket.create_connection(("127.0.0.1", self.target_port))
        threading.Thread(target=_pipe, args=(upstream, secure), daemon=True).start()
        _pipe(secure, upstream)


def _pipe(source, target) -> None:
    try:
        while True:
            data = source.recv(65536)
            if not data:
                break
            target.sendall(data)
    except OSError:
        pass
    finally:
        for sock in (source, target):
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
