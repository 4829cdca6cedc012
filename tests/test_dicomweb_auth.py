"""DICOMweb with credentials, certificates and a bounded private cache, against the test server of
dicomweb_fake (127.0.0.1 only); and that no password or token ever shows."""

from __future__ import annotations

import logging
import os
import stat
import warnings

import numpy as np
import pydicom
import pytest
from conftest import hu
from dicomweb_fake import FakeDicomweb

import spinevtk as sv
from spinevtk.cli import main
from spinevtk.io.credentials import TOKEN_ENV, Credentials
from spinevtk.pacs import DicomwebServer

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

PASSWORD = "pw-Zq81-never-shown"
TOKEN = "tok-Hk27-never-shown"
API_KEY = "key-Lm55-never-shown"
SECRETS = (PASSWORD, TOKEN, API_KEY)


@pytest.fixture(scope="module")
def exams(tmp_path_factory):
    """Two studies of a small phantom, as files."""
    image, _ = sv.data.spine_phantom(shape=(6, 32, 32), seed=2)
    folders = []
    for n in range(2):
        folder = tmp_path_factory.mktemp(f"exam{n}")
        sv.data.write_dicom_series(image, folder, seed=700 + n)
        folders.append(folder)
    return folders


def _files(folders):
    return sorted(p for folder in folders for p in folder.iterdir())


def _study(folder) -> str:
    return str(pydicom.dcmread(next(folder.iterdir()), stop_before_pixels=True).StudyInstanceUID)


@pytest.fixture
def server(exams):
    with FakeDicomweb(_files(exams), users={"alice": PASSWORD}, tokens={TOKEN}) as fake:
        yield fake


def _assert_no_secret(*texts) -> None:
    for text in texts:
        for secret in SECRETS:
            assert secret not in text, (secret, text[:300])


def _cache_bytes(folder) -> bytes:
    return b"".join(p.read_bytes() for p in folder.rglob("*") if p.is_file())


def test_basic_auth_token_and_headers_read_the_same_volume(server, exams, tmp_path, monkeypatch, caplog):
    caplog.set_level(logging.DEBUG)  # everything any library logs, urllib3's requests included
    cache = tmp_path / "cache"
    monkeypatch.setenv("SPINEVTK_DICOMWEB_CACHE", str(cache))
    study = _study(exams[0])
    here = sv.read_dicom(exams[0], progress=False)
    basic = sv.read_dicom(server.url, study=study, auth=("alice", PASSWORD), progress=False)
    np.testing.assert_array_equal(hu(basic), hu(here))
    assert server.requests[-1]["headers"]["Authorization"].startswith("Basic ")

    monkeypatch.setenv(TOKEN_ENV, TOKEN)  # the token from the environment
    listed = sv.list_series(server.url, study=_study(exams[1]), progress=False)
    assert [s.n_images for s in listed] == [6]
    assert server.requests[-1]["headers"]["Authorization"] == f"Bearer {TOKEN}"
    monkeypatch.delenv(TOKEN_ENV)

    keyed = DicomwebServer(server.url, cache_dir=cache, token=TOKEN, headers={"X-Api-Key": API_KEY})
    assert len(keyed.studies()) == 2 and server.requests[-1]["headers"]["X-Api-Key"] == API_KEY
    _assert_no_secret(
        repr(keyed), repr(keyed.credentials), caplog.text, _cache_bytes(cache).decode("latin-1")
    )

    # the cache: the user's only
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    modes = {stat.S_IMODE(p.stat().st_mode) for p in cache.iterdir()}
    assert modes == {0o600} and len(list(cache.iterdir())) == 12  # both studies


def test_refused_and_missing_credentials_are_one_line_naming_the_url(
    server, exams, tmp_path, caplog, robustness
):
    caplog.set_level(logging.DEBUG)
    study = _study(exams[0])
    cases = {
        "wrong password": dict(auth=("alice", PASSWORD + "x")),
        "wrong token": dict(token=TOKEN + "x"),
        "unknown user": dict(auth=("mallory", PASSWORD)),
    }
    messages = []
    for name, connection in cases.items():
        with pytest.raises(sv.DicomError) as caught:
            sv.read_dicom(server.url, study=study, progress=False, **connection)
        text = str(caught.value)
        assert text.startswith(server.url + ": ") and "\n" not in text, name
        assert "the server refused the credentials (HTTP 401" in text, text
        messages.append(text)
    with pytest.raises(sv.DicomError, match=r"the server asks for credentials \(HTTP 401.*auth=") as caught:
        sv.list_series(server.url, study=study, progress=False)
    _assert_no_secret(*messages, str(caught.value), caplog.text)
    assert not list(tmp_path.glob("**/*.dcm"))
    robustness["refused or missing logins"] += len(cases) + 1


def test_credentials_in_the_url_are_taken_out_of_it(server, tmp_path):
    host = server.url.split("//")[1]
    remote = DicomwebServer(f"http://alice:{PASSWORD}@{host}", cache_dir=tmp_path)
    assert remote.url == server.url and PASSWORD not in repr(remote)
    assert len(remote.studies()) == 2
    with pytest.raises(sv.ParameterError, match="pass one"):
        DicomwebServer(f"http://alice:{PASSWORD}@{host}", auth=("alice", PASSWORD))


def test_certificate_checking_options(tmp_path):
    assert Credentials().verify is True  # on unless turned off
    with pytest.raises(sv.ParameterError, match="no CA bundle at"):
        Credentials(verify=str(tmp_path / "missing.pem"))
    with pytest.warns(sv.SpinevtkWarning, match="certificate verification is off"):
        Credentials(verify=False).session()
    with pytest.raises(sv.ParameterError, match="not both"):
        Credentials(auth=("a", "b"), token="t")
    with pytest.raises(sv.ParameterError, match="only for a DICOMweb URL"):
        sv.read_dicom(tmp_path, auth=("alice", PASSWORD))


def test_stow_rs_upload_sends_the_credentials(server, exams, tmp_path):
    remote = DicomwebServer(server.url, cache_dir=tmp_path, auth=("alice", PASSWORD))
    datasets = [pydicom.dcmread(p) for p in sorted(exams[0].iterdir())[:2]]
    remote.store(datasets, _study(exams[0]))
    post = [r for r in server.requests if r["method"] == "POST"]
    assert len(post) == 1 and post[0]["headers"]["Authorization"].startswith("Basic ")
    assert len(server.stored) == 1 and str(datasets[0].SOPInstanceUID).encode() in server.stored[0]
    refused = DicomwebServer(server.url, cache_dir=tmp_path, auth=("alice", "wrong"))
    with pytest.raises(sv.DicomError, match="refused the credentials"):
        refused.store(datasets, _study(exams[0]))


def test_the_cache_keeps_to_its_size_least_recently_used_out_first(server, exams, tmp_path):
    study_a, study_b = (_study(folder) for folder in exams)
    series_bytes = sum(p.stat().st_size for p in exams[0].iterdir())
    remote = DicomwebServer(
        server.url, cache_dir=tmp_path, token=TOKEN, cache_max_bytes=int(series_bytes * 1.5)
    )
    first = set(map(os.path.basename, remote.fetch(study_a)))
    second = set(map(os.path.basename, remote.fetch(study_b)))
    cached = set(os.listdir(tmp_path))
    assert second <= cached and len(cached & first) < len(first)  # A's oldest went for B
    assert sum(p.stat().st_size for p in tmp_path.iterdir()) <= int(series_bytes * 1.5)
    again = remote.fetch(study_a)  # B is now the least recently used
    assert again.fetched > 0 and set(map(os.path.basename, again)) <= set(os.listdir(tmp_path))
    assert len(set(os.listdir(tmp_path)) & second) < len(second)
    with pytest.raises(sv.ParameterError, match="cache_max_bytes"):
        DicomwebServer(server.url, cache_max_bytes=0)


def test_cli_reads_credentials_from_a_file_only(server, exams, tmp_path, capsys):
    auth_file = tmp_path / "auth"
    auth_file.write_text(f"alice:{PASSWORD}\n")
    auth_file.chmod(0o600)
    assert main(["info", server.url, "--auth-file", str(auth_file)]) == 0
    out = capsys.readouterr()
    assert "2 studies on" in out.out and _study(exams[0]) in out.out
    auth_file.write_text(f"Bearer {TOKEN}\n")
    assert main(["info", server.url, "--study", _study(exams[1]), "--auth-file", str(auth_file)]) == 0
    assert "6" in capsys.readouterr().out
    auth_file.write_text("alice:wrong\n")
    assert main(["info", server.url, "--auth-file", str(auth_file)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the server refused the credentials (HTTP 401" in err[0] and server.url in err[0]
    auth_file.write_text(f"just-a-secret {PASSWORD}\n")
    assert main(["info", server.url, "--auth-file", str(auth_file)]) == 2
    err = capsys.readouterr().err
    assert "user:password or 'Bearer <token>'" in err
    _assert_no_secret(err)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SystemExit):  # no --password: argparse refuses it
            main(["info", server.url, "--password", PASSWORD])


def test_a_batch_source_with_a_password_in_its_url_is_recorded_without_it(server, exams, tmp_path):
    from spinevtk.batch import find_studies

    host = server.url.split("//")[1]
    failures = []
    wrong = f"http://alice:{PASSWORD}x@{host}"
    jobs = find_studies([wrong, f"http://alice:{PASSWORD}@{host}"], cache_dir=tmp_path, failures=failures)
    assert sorted(job.study_uid for job in jobs) == sorted(_study(folder) for folder in exams)
    assert all(job.source == server.url for job in jobs)
    (failure,) = failures
    assert failure["source"] == server.url and "refused the credentials (HTTP 401" in failure["error"]
    _assert_no_secret(repr(failures), repr(jobs), str(failures))
