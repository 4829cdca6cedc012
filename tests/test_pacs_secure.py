"""A real Orthanc with authentication (a registered user), over HTTPS with a self-signed certificate
this test makes: trusted with verify=, refused without; a refused login said; no secret anywhere.

The HTTPS is tls_proxy's, in front of Orthanc's HTTP port: Debian's Orthanc 1.10.1 exits on SIGSEGV
at its first request over its own SSL (``SslEnabled``) under OpenSSL 3.
"""

from __future__ import annotations

import logging
import shutil
import subprocess
from types import SimpleNamespace

import certifi
import numpy as np
import pydicom
import pytest
from conftest import dask_missing, hu, skip_unless_available
from tls_proxy import TlsProxy

import spinevtk as sv
from spinevtk.pacs import DicomwebServer

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

USER, PASSWORD = "radiographer", "orthanc-Pw-41x-never-shown"


def _self_signed(folder):
    """(private key, certificate: also the CA bundle that trusts it) for 127.0.0.1, by openssl."""
    key, cert = folder / "key.pem", folder / "cert.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-keyout", str(key)]
        + ["-out", str(cert), "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"],
        check=True,
        capture_output=True,
    )
    return key, cert


@pytest.fixture(scope="module")
def secure_pacs(tmp_path_factory):
    from spinevtk.pacs.orthanc import OrthancServer, orthanc_missing

    skip_unless_available(orthanc_missing() or (None if shutil.which("openssl") else "openssl is missing"))
    folder = tmp_path_factory.mktemp("tls")
    key, ca_bundle = _self_signed(folder)
    image, _ = sv.data.spine_phantom(shape=(8, 40, 40), seed=8)
    exam = tmp_path_factory.mktemp("exam")
    files = sv.data.write_dicom_series(image, exam, seed=808)
    with OrthancServer(users={USER: PASSWORD}) as pacs, TlsProxy(pacs.http_port, ca_bundle, key) as tls:
        pacs.upload(files)
        with pytest.raises(Exception, match="401"):  # Orthanc itself asks every client to log in
            pacs.rest("GET", "/system", auth=None)
        study = str(pydicom.dcmread(files[0], stop_before_pixels=True).StudyInstanceUID)
        yield (
            SimpleNamespace(dicomweb_url=f"{tls.url}/dicom-web", http_port=pacs.http_port),
            ca_bundle,
            exam,
            study,
        )


def test_https_and_a_registered_user_read_the_same_volume(secure_pacs, tmp_path, monkeypatch, caplog):
    pacs, ca_bundle, exam, study = secure_pacs
    caplog.set_level(logging.DEBUG)
    monkeypatch.setenv("SPINEVTK_DICOMWEB_CACHE", str(tmp_path / "cache"))
    # a bundle in the environment that does not hold the test's certificate: verify= must win
    # (requests itself lets the environment override a session's verify)
    monkeypatch.setenv("REQUESTS_CA_BUNDLE", certifi.where())
    assert pacs.dicomweb_url.startswith("https://127.0.0.1:")
    remote = sv.read_dicom(
        pacs.dicomweb_url, study=study, auth=(USER, PASSWORD), verify=str(ca_bundle), progress=False
    )
    np.testing.assert_array_equal(hu(remote), hu(sv.read_dicom(exam, progress=False)))
    cached = b"".join(p.read_bytes() for p in (tmp_path / "cache").iterdir())
    assert len(list((tmp_path / "cache").iterdir())) == 8 and PASSWORD.encode() not in cached
    assert PASSWORD not in caplog.text


def test_the_self_signed_certificate_is_refused_unless_trusted(secure_pacs, tmp_path, robustness):
    pacs, ca_bundle, _, study = secure_pacs
    with pytest.raises(sv.DicomError) as caught:
        sv.list_series(pacs.dicomweb_url, study=study, auth=(USER, PASSWORD), progress=False)
    text = str(caught.value)
    assert text.startswith(pacs.dicomweb_url) and "\n" not in text
    assert "HTTPS certificate cannot be verified (self-signed certificate)" in text, text
    assert "pass verify=" in text and PASSWORD not in text
    with pytest.warns(sv.SpinevtkWarning, match="certificate verification is off"):
        insecure = DicomwebServer(pacs.dicomweb_url, cache_dir=tmp_path, auth=(USER, PASSWORD), verify=False)
        assert [s["StudyInstanceUID"] for s in insecure.studies()] == [study]
    robustness["untrusted certificates"] += 1


def test_refused_and_missing_logins_say_so(secure_pacs, tmp_path, caplog, robustness):
    pacs, ca_bundle, _, study = secure_pacs
    caplog.set_level(logging.DEBUG)
    wrong = DicomwebServer(
        pacs.dicomweb_url, cache_dir=tmp_path, auth=(USER, PASSWORD[::-1]), verify=str(ca_bundle)
    )
    with pytest.raises(sv.DicomError, match=r"the server refused the credentials \(HTTP 401") as caught:
        wrong.fetch(study)
    assert str(caught.value).startswith(pacs.dicomweb_url) and PASSWORD[::-1] not in str(caught.value)
    anonymous = DicomwebServer(pacs.dicomweb_url, cache_dir=tmp_path, verify=str(ca_bundle))
    with pytest.raises(sv.DicomError, match=r"the server asks for credentials \(HTTP 401"):
        anonymous.studies()
    assert not list(tmp_path.iterdir()) and PASSWORD[::-1] not in caplog.text
    robustness["refused or missing logins"] += 2


def test_batch_with_an_auth_file_reads_and_stores_back_over_https(secure_pacs, tmp_path):
    from spinevtk.cli import main

    skip_unless_available(dask_missing())
    pacs, ca_bundle, _, study = secure_pacs
    auth_file = tmp_path / "login"
    auth_file.write_text(f"{USER}:{PASSWORD}\n")
    auth_file.chmod(0o600)
    out = tmp_path / "out"
    argv = ["batch", pacs.dicomweb_url, "--out", str(out), "--workers", "1", "--views", "left"]
    argv += ["--size", "32x32", "--store", pacs.dicomweb_url, "--auth-file", str(auth_file)]
    assert main(argv + ["--ca-bundle", str(ca_bundle)]) == 0
    manifest = (out / "manifest.jsonl").read_text()
    assert '"status": "ok"' in manifest and PASSWORD not in manifest
    assert all(PASSWORD.encode() not in p.read_bytes() for p in out.rglob("*") if p.is_file())
    remote = DicomwebServer(
        pacs.dicomweb_url, cache_dir=tmp_path / "c", auth=(USER, PASSWORD), verify=str(ca_bundle)
    )
    assert len(remote.series(study)) == 2  # the CT and the views stored back (STOW-RS, logged in)
    auth_file.write_text(f"{USER}:wrong\n")
    assert main(argv + ["--ca-bundle", str(ca_bundle)]) == 1  # the source failed: said, not vanished
    last = [line for line in (out / "manifest.jsonl").read_text().splitlines() if '"kind": "source"' in line]
    assert len(last) == 1 and "the server refused the credentials (HTTP 401" in last[0]
