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
