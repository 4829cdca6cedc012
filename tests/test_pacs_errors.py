"""Which DICOMweb errors pass and which are reported (issue 29), on the fake server
(dicomweb_fake, 127.0.0.1 only): the integrity checks on the instances a server returns, the one
refusal that is worked around (a server that refuses whole series), STOW-RS refusals, and how an
error from a library or from spinevtk itself comes out of a call."""

from __future__ import annotations

import numpy as np
import pydicom
import pytest
from dicomweb_fake import FakeDicomweb

import spinevtk as sv
from spinevtk.errors import DicomError, FormatError
from spinevtk.pacs import DicomwebServer

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def exam(tmp_path_factory):
    image, _ = sv.data.spine_phantom(shape=(5, 32, 32), seed=4)
    folder = tmp_path_factory.mktemp("exam")
    files = sv.data.write_dicom_series(image, folder, seed=2929)
    originals = {str(ds.SOPInstanceUID): ds for ds in (pydicom.dcmread(f) for f in files)}
    return files, str(next(iter(originals.values())).StudyInstanceUID), originals


def _server(fake, tmp_path) -> DicomwebServer:
    return DicomwebServer(fake.url, cache_dir=tmp_path / "cache", timeout_s=10.0, workers=2)


def _cache_holds_only_whole_originals(cache, originals) -> int:
    files = sorted(cache.iterdir()) if cache.exists() else []
    for path in files:
        assert path.suffix == ".dcm" and not path.name.startswith("."), path
        ds = pydicom.dcmread(path)
        assert path.stem == str(ds.SOPInstanceUID)
        assert ds.PixelData == originals[str(ds.SOPInstanceUID)].PixelData, path
    return len(files)


def test_a_server_that_refuses_whole_series_is_read_instance_by_instance(exam, tmp_path):
    """An HTTP error on the series request passes: every instance is then asked for alone."""
    files, study, originals = exam
    with FakeDicomweb(files) as fake:
        fake.misbehaviour = "refuses series"
        fetched = _server(fake, tmp_path).fetch(study)
        single = [r for r in fake.requests if "/instances/" in r["path"]]
    assert fetched.fetched == 5 and fetched.from_cache == 0
    assert len(single) == 5  # one request per instance after the refused series
    assert _cache_holds_only_whole_originals(tmp_path / "cache", originals) == 5
    read = sv.read_dicom(list(fetched), progress=False)
    reference = sv.read_dicom(files, progress=False)
    assert (read["HU"] == reference["HU"]).all()


def test_an_instance_the_server_swaps_for_another_is_reported(exam, tmp_path):
    """The series' reply lacks one instance (another came twice); asked for alone, the server
    answers with another instance: the check of the SOPInstanceUID reports it, nothing wrong is
    cached under the missing name."""
    files, study, originals = exam
    with FakeDicomweb(files) as fake:
        fake.misbehaviour = "wrong instance"
        with pytest.raises(DicomError) as caught:
            _server(fake, tmp_path).fetch(study)
    text = str(caught.value)
    assert "partial series: 1 of 5 instances could not be fetched" in text, text
    assert "asked for instance" in text and "the server sent" in text
    assert _cache_holds_only_whole_originals(tmp_path / "cache", originals) == 4


def test_an_instance_with_missing_pixel_bytes_is_reported_and_not_cached(exam, tmp_path):
    """A valid file whose pixel data is half what Rows x Columns x BitsAllocated need, in the
    series' reply: reported at once, not worked around instance by instance as a refusal is."""
    files, study, originals = exam
    first = next(iter(originals.values()))
    expected = first.Rows * first.Columns * first.BitsAllocated // 8
    with FakeDicomweb(files) as fake:
        fake.misbehaviour = "short pixels"
        with pytest.raises(DicomError) as caught:
            _server(fake, tmp_path).fetch(study)
        assert not [r for r in fake.requests if "/instances/" in r["path"]]  # no instance asked alone
    text = str(caught.value)
    assert "partial series" not in text, text
    assert f"arrived truncated ({expected // 2} of {expected} pixel bytes)" in text, text
    assert "\n" not in text and text.startswith(fake.url)
    assert _cache_holds_only_whole_originals(tmp_path / "cache", originals) < 5


def test_instances_refused_by_stow_rs_are_reported_with_the_reason(exam, tmp_path):
    files, study, originals = exam
    with FakeDicomweb(files) as fake:
        server = _server(fake, tmp_path)
        datasets = [pydicom.dcmread(f) for f in files[:2]]
        server.store(datasets, study)  # accepted: no error
        fake.misbehaviour = "refuses stores"
        with pytest.raises(DicomError, match=r"refused 2 of 2 instances \(failure reasons \['42752'\]\)"):
            server.store(datasets, study)


def test_a_server_that_lists_more_instances_than_it_holds_is_a_partial_series(exam, tmp_path):
    """NumberOfSeriesRelatedInstances above the instances listed: refused before any download."""
    files, study, _ = exam
    with FakeDicomweb(files[:-1]) as fake:
        server = _server(fake, tmp_path)
        listed = server.series(study)
        uid = listed[0]["SeriesInstanceUID"]
        server.series = lambda study: [{**listed[0], "NumberOfSeriesRelatedInstances": 5}]
        with pytest.raises(
            DicomError, match=f"partial series {uid}: the server counts 5 instances but lists 4"
        ):
            server.fetch(study)
        retrievals = [
            r for r in fake.requests if r["path"].split("?")[0].split("/")[-2] in ("series", "instances")
        ]
        assert retrievals == []  # no WADO-RS request for the series or an instance
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").iterdir())


def test_errors_inside_a_call_come_out_as_one_line_dicom_errors_with_the_url(tmp_path, monkeypatch):
    """A library's exception is explained and raised as a DicomError naming the server; a
    spinevtk error keeps its own type (a full disk stays a FormatError), one line, scrubbed."""
    server = DicomwebServer("http://127.0.0.1:9/dicom-web", cache_dir=tmp_path, token="tok-secret-29")
    with pytest.raises(DicomError) as caught:
        with server._calls("listing studies"):
            raise ValueError("bad\nreply tok-secret-29")
    text = str(caught.value)
    assert type(caught.value) is DicomError and "\n" not in text and "tok-secret-29" not in text
    assert text.startswith("http://127.0.0.1:9/dicom-web")
    with pytest.raises(FormatError) as caught:
        with server._calls("fetching"):
            raise FormatError("disk full\nwhile writing tok-secret-29")
    assert type(caught.value) is FormatError and "\n" not in str(caught.value)
    assert "tok-secret-29" not in str(caught.value)
    with pytest.raises(KeyboardInterrupt):  # not an error to report: it passes through
        with server._calls("fetching"):
            raise KeyboardInterrupt


def test_the_views_go_into_series_9901_of_the_source_study(exam):
    """The README's promise: a new series numbered 9901 in the source study, one image a view,
    referring to the source series."""
    from spinevtk.pacs.capture import views_to_secondary_capture

    files, study, originals = exam
    views = {"anterior": np.zeros((12, 16, 3), np.uint8), "left": np.full((12, 16, 3), 200, np.uint8)}
    images = views_to_secondary_capture(views, files[0])
    source = next(iter(originals.values()))
    assert [int(i.SeriesNumber) for i in images] == [9901, 9901]
    assert {str(i.StudyInstanceUID) for i in images} == {study}
    assert len({str(i.SeriesInstanceUID) for i in images}) == 1
    assert str(images[0].SeriesInstanceUID) != str(source.SeriesInstanceUID)
    assert (int(images[1].Rows), int(images[1].Columns)) == (12, 16)


@pytest.mark.parametrize(
    "first, second, same",
    [
        ("https://pacs.example/dicom-web", "https://PACS.example:443/other", True),
        ("http://pacs.example/dicom-web", "http://pacs.example:80/x", True),
        ("https://pacs.example/dicom-web", "http://pacs.example/dicom-web", False),
        ("https://pacs.example/dicom-web", "https://pacs.example:8443/dicom-web", False),
    ],
)
def test_a_redirect_stays_on_the_server_only_to_the_same_scheme_host_and_port(first, second, same):
    """The origin a redirect is checked against: the default ports of http and https included."""
    from spinevtk.io.dicomweb import _origin

    assert (_origin(first) == _origin(second)) == same


def test_an_orthanc_that_cannot_start_says_why(monkeypatch):
    from spinevtk.pacs import orthanc

    monkeypatch.setattr(orthanc, "orthanc_missing", lambda: "no Orthanc executable on PATH")
    with pytest.raises(sv.SpinevtkError, match="cannot start Orthanc: no Orthanc executable on PATH"):
        orthanc.OrthancServer()


# credentials: auth files, tokens, permissions ------------------------------------------------------

PASSWORD = "pw-Qx93-never-shown"
TOKEN = "tok-Vb41-never-shown"


def _auth_file(tmp_path, text, mode=0o600):
    path = tmp_path / "auth"
    path.write_text(text)
    path.chmod(mode)
    return path


@pytest.mark.parametrize(
    "text, expected",
    [
        (f"alice:{PASSWORD}\n", {"auth": ("alice", PASSWORD)}),
        (f"alice:{PASSWORD}:more\nignored:line\n", {"auth": ("alice", f"{PASSWORD}:more")}),
        (f"Bearer {TOKEN}\n", {"token": TOKEN}),
        (f"  bEaReR   {TOKEN}  \n", {"token": TOKEN}),
    ],
)
def test_an_auth_file_of_the_user_only_gives_its_first_line_without_a_warning(tmp_path, text, expected):
    """The first line alone counts; a password may hold colons (only the first one splits); the
    bearer keyword is case-insensitive and the token stripped; a 0600 file warns of nothing."""
    import warnings

    from spinevtk.io.credentials import read_auth_file

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_auth_file(_auth_file(tmp_path, text)) == expected


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644])
def test_an_auth_file_readable_by_others_is_used_with_a_warning_naming_it(tmp_path, mode):
    from spinevtk.io.credentials import read_auth_file

    path = _auth_file(tmp_path, f"alice:{PASSWORD}\n", mode)
    with pytest.warns(sv.SpinevtkWarning, match="readable by other users") as caught:
        assert read_auth_file(path) == {"auth": ("alice", PASSWORD)}
    text = " ".join(str(w.message) for w in caught)
    assert str(path) in text and "chmod 600" in text and PASSWORD not in text


@pytest.mark.parametrize(
    "text", ["", "\n", f"alice{PASSWORD}\n", f":{PASSWORD}\n", "alice:\n", f"\nalice:{PASSWORD}\n"]
)
def test_an_auth_file_of_neither_form_is_refused_without_quoting_it(tmp_path, text):
    """Empty, no colon, no user, no password, or the credentials not on the first line: a
    ParameterError naming the option and the file, and nothing of what the file holds."""
    from spinevtk.io.credentials import read_auth_file

    path = _auth_file(tmp_path, text)
    with pytest.raises(sv.ParameterError) as caught:
        read_auth_file(path)
    message = str(caught.value)
    assert message.startswith(f"--auth-file {path}: ") and "user:password or 'Bearer <token>'" in message
    assert PASSWORD not in message and "alice" not in message


def test_a_missing_or_unreadable_auth_file_is_a_parameter_error_naming_it(tmp_path):
    from spinevtk.io.credentials import read_auth_file

    with pytest.raises(sv.ParameterError, match=r"^--auth-file .*missing: cannot be read"):
        read_auth_file(tmp_path / "missing")
    with pytest.raises(sv.ParameterError, match="cannot be read"):
        read_auth_file(tmp_path)  # a folder


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(auth=f"alice:{PASSWORD}"), "auth must be"),
        (dict(auth=("alice", PASSWORD, "x")), "auth must be"),
        (dict(auth=("alice", 12345)), "auth must be"),
        (dict(token="   "), "token must be a non-empty string"),
        (dict(token=b"tok-Vb41-never-shown"), "token must be"),
        (dict(auth=("alice", PASSWORD), token=TOKEN), "not both"),
        (dict(headers={"X-Api-Key": 5}), "headers must map"),
        (dict(verify=1.0), "verify must be True, False or a CA bundle's path, got float"),
    ],
)
def test_malformed_credentials_are_refused_without_showing_the_secret(kwargs, match):
    from spinevtk.io.credentials import Credentials

    with pytest.raises(sv.ParameterError, match=match) as caught:
        Credentials(**kwargs)
    assert PASSWORD not in str(caught.value) and TOKEN not in str(caught.value)


def test_a_ca_bundle_must_be_a_file_and_is_enforced_over_the_environment(tmp_path, monkeypatch):
    """A folder or a missing path is no CA bundle (the message names it); a real one is sent with
    every request by the session's adapters, whatever $REQUESTS_CA_BUNDLE says; verify=True
    leaves requests' own adapters."""
    from spinevtk.io.credentials import Credentials

    for bad in (tmp_path, tmp_path / "none.pem"):
        with pytest.raises(sv.ParameterError, match=f"no CA bundle at {bad}"):
            Credentials(verify=bad)
    bundle = tmp_path / "ca.pem"
    bundle.write_text("-----BEGIN CERTIFICATE-----\n")
    monkeypatch.setenv("REQUESTS_CA_BUNDLE", str(tmp_path / "other.pem"))
    session = Credentials(verify=bundle).session()
    assert session.verify == str(bundle)
    for scheme in ("https://host/", "http://host/"):
        assert session.get_adapter(scheme)._verify == str(bundle)
    assert not hasattr(Credentials().session().get_adapter("https://host/"), "_verify")


def test_the_token_comes_from_the_environment_only_without_other_credentials(monkeypatch):
    from spinevtk.io.credentials import TOKEN_ENV, Credentials

    monkeypatch.setenv(TOKEN_ENV, f"  {TOKEN}\n")
    assert Credentials().token == TOKEN and Credentials().given
    assert Credentials(auth=("alice", PASSWORD)).token is None
    assert Credentials(token="other").token == "other"
    monkeypatch.setenv(TOKEN_ENV, "   ")
    assert Credentials().token is None and not Credentials().given
    assert Credentials(headers={"X-Api-Key": "k"}).given


def test_no_secret_shows_in_repr_or_scrubbed_text_and_workers_get_the_values():
    """repr and str name the kinds only; scrub hides the password, the token, header values and
    the Basic header's base64 (longest first, so that a secret inside another goes too); a
    pickled copy (a Dask worker's) sends the same values."""
    import base64
    import pickle

    from spinevtk.io.credentials import Credentials

    basic = Credentials(auth=("alice", PASSWORD), headers={"X-Api-Key": "key-" + PASSWORD})
    encoded = base64.b64encode(f"alice:{PASSWORD}".encode()).decode()
    text = f"user alice pw {PASSWORD} key key-{PASSWORD} header Basic {encoded}"
    scrubbed = basic.scrub(text)
    assert scrubbed == "user alice pw *** key *** header Basic ***"
    for shown in (repr(basic), str(basic)):
        assert PASSWORD not in shown and "basic" in shown and "headers" in shown
    bearer = Credentials(token=TOKEN)
    assert bearer.scrub(f"Bearer {TOKEN}.") == "Bearer ***." and TOKEN not in repr(bearer)
    copy = pickle.loads(pickle.dumps(basic))
    assert copy.auth == ("alice", PASSWORD) and copy.headers == basic.headers and copy.verify is True
    assert Credentials().scrub("nothing to hide") == "nothing to hide"


def test_a_ca_bundle_is_what_every_request_is_sent_with(tmp_path, monkeypatch):
    """requests hands an adapter $REQUESTS_CA_BUNDLE as the request's verify (its issue 3829):
    the session's adapter replaces it with the bundle asked for, or with False."""
    import requests

    from spinevtk.io.credentials import Credentials

    sent = []

    def send(self, request, **kwargs):
        sent.append(kwargs.get("verify"))
        response = requests.Response()
        response.status_code, response.url, response.request = 200, request.url, request
        return response

    monkeypatch.setattr(requests.adapters.HTTPAdapter, "send", send)
    monkeypatch.setenv("REQUESTS_CA_BUNDLE", str(tmp_path / "other.pem"))
    bundle = tmp_path / "ca.pem"
    bundle.write_text("-----BEGIN CERTIFICATE-----\n")
    Credentials(verify=bundle).session().get("https://pacs.example/studies")
    with pytest.warns(sv.SpinevtkWarning, match="verification is off"):
        Credentials(verify=False).session().get("http://pacs.example/studies")
    Credentials().session().get("https://pacs.example/studies")
    assert sent == [str(bundle), False, str(tmp_path / "other.pem")]  # verify=True: the environment's


# the studies table of `spinevtk info URL` -------------------------------------------------------


class _Listed(DicomwebServer):
    """A server whose QIDO-RS answers are given (nothing is sent)."""

    def __init__(self, studies, series):
        self.url, self._studies, self._series = "http://pacs.example/dicom-web", studies, series

    def studies(self):
        return self._studies

    def series(self, study):
        if study not in self._series:
            raise DicomError(f"no study {study} on the server (HTTP 404 or an empty answer)", self.url)
        return self._series[study]


def test_the_studies_table_shows_missing_attributes_as_dashes_in_aligned_columns():
    from spinevtk.io.dicomweb_tables import studies_table

    server = _Listed(
        [{"StudyInstanceUID": "1.2.3", "PatientID": "P7", "StudyDate": "20240102", "StudyDescription": "CT spine"}]
        + [{"StudyInstanceUID": "1.2.4"}],
        {
            "1.2.3": [
                {"SeriesInstanceUID": "1.2.3.1", "SeriesNumber": 2, "Modality": "CT",
                 "NumberOfSeriesRelatedInstances": 120, "SeriesDescription": "bone"},
                {"SeriesInstanceUID": "1.2.3.22", "Modality": "SEG"},
            ],
            "1.2.4": [],
        },
    )  # fmt: skip
    lines = studies_table(server).splitlines()
    assert lines[0] == "study 1.2.3  patient P7  date 20240102  CT spine"
    assert lines[1].split() == ["series", "modality", "images", "description", "SeriesInstanceUID"]
    assert lines[2].split() == ["2", "CT", "120", "bone", "1.2.3.1"]
    assert lines[3].split() == ["-", "SEG", "-", "1.2.3.22"]
    assert (
        len({line.index("SeriesInstanceUID" if i == 1 else "1.2.3.") for i, line in enumerate(lines[1:4], 1)})
        == 1
    )
    assert lines[4] == "study 1.2.4  patient -  date -"  # no trailing blank for a missing description
    assert lines[-1].startswith(f"2 studies on {server.url}; `spinevtk info {server.url} --study UID`")
    assert studies_table(_Listed([], {})).startswith("0 studies on http://pacs.example/dicom-web;")


def test_a_study_whose_series_cannot_be_listed_fails_the_table_naming_the_url():
    from spinevtk.io.dicomweb_tables import studies_table

    server = _Listed([{"StudyInstanceUID": "1.2.5"}], {})
    with pytest.raises(DicomError, match=r"no study 1\.2\.5 on the server") as caught:
        studies_table(server)
    assert "http://pacs.example/dicom-web" in str(caught.value)
