"""DICOMweb input and Secondary Capture output against a real Orthanc started by the tests.

The reference is always the folder reader on the same files: a series read over DICOMweb must
give the same voxels, dtype and geometry, and the same series table.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DICOM, hu

import spinevtk as sv
from spinevtk.pacs import DicomwebServer
from spinevtk.pacs.orthanc import free_port

DENIED_SOP_UID = "2.25.161616161616161616"  # conftest's Orthanc refuses to deliver this instance,
DENIED_SERIES_UID = "2.25.161616161616161617"  # and this series as a whole

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(autouse=True)
def _cache_in_tmp(tmp_path, monkeypatch):
    """A URL read without cache_dir= caches under the test's folder, never in the user's ~/.cache."""
    monkeypatch.setenv("SPINEVTK_DICOMWEB_CACHE", str(tmp_path / "default-cache"))


def _study_of(files) -> str:
    import pydicom

    return str(pydicom.dcmread(files[0], stop_before_pixels=True).StudyInstanceUID)


@pytest.fixture(scope="module")
def phantom_exam(tmp_path_factory, orthanc):
    """A tilted 12-slice phantom series with a localizer and a secondary capture, on disk and in Orthanc."""
    folder = tmp_path_factory.mktemp("exam")
    image, _ = sv.data.spine_phantom(shape=(12, 48, 64), seed=5)
    files = sv.data.write_dicom_series(
        image, folder, seed=161, tilt_degrees=12.0, localizer=True, secondary_capture=True, shuffle_names=True
    )
    orthanc.upload(sorted(folder.iterdir()))
    return folder, _study_of(files)


def _same_volume(a, b) -> None:
    assert a.dimensions == b.dimensions
    assert a.active_scalars.dtype == b.active_scalars.dtype
    np.testing.assert_array_equal(hu(a), hu(b))
    assert a.origin == b.origin and a.spacing == b.spacing
    np.testing.assert_array_equal(a.direction_matrix, b.direction_matrix)


def test_series_table_and_volume_equal_the_folder_read(phantom_exam, orthanc, tmp_path):
    folder, study = phantom_exam
    server = DicomwebServer(orthanc.dicomweb_url, cache_dir=tmp_path / "cache")
    remote, local = sv.list_series(server, study=study), sv.list_series(folder)
    assert remote.table() == local.table()
    assert [s.is_volume for s in remote] == [True, False, False]
    for tilt in ("resample", "shear"):
        _same_volume(sv.read_dicom(server, study=study, tilt=tilt), sv.read_dicom(folder, tilt=tilt))
    # by index (the whole study is listed) and by UID (only that series is fetched)
    by_uid = sv.read_dicom(orthanc.dicomweb_url, study=study, series=local[0].series_uid)
    _same_volume(by_uid, sv.read_dicom(folder, series=0))
    assert sv.get_metadata(by_uid)["tilt_degrees"] == pytest.approx(12.0, abs=0.01)


def test_a_url_alone_reads_the_only_study(phantom_exam, orthanc, tmp_path, monkeypatch):
    folder, _ = phantom_exam
    monkeypatch.setenv("SPINEVTK_DICOMWEB_CACHE", str(tmp_path / "env-cache"))
    if len(DicomwebServer(orthanc.dicomweb_url).studies()) != 1:
        with pytest.raises(sv.ParameterError, match="pass study="):
            sv.read_dicom(orthanc.dicomweb_url)
        return
    _same_volume(sv.read_dicom(orthanc.dicomweb_url), sv.read_dicom(folder))
    assert len(list((tmp_path / "env-cache").glob("*.dcm"))) == 14  # the cache the variable names


def test_cache_is_keyed_by_sop_instance_uid_and_reused(phantom_exam, orthanc, tmp_path):
    import pydicom

    folder, study = phantom_exam
    server = DicomwebServer(orthanc.dicomweb_url, cache_dir=tmp_path / "cache", workers=4)
    first = server.fetch(study)
    assert (first.fetched, first.from_cache) == (14, 0)
    for name in first:
        assert Path(name).stem == pydicom.dcmread(name, stop_before_pixels=True).SOPInstanceUID
    again = server.fetch(study)
    assert (again.fetched, again.from_cache) == (0, 14) and sorted(again) == sorted(first)
    for name in first[:2]:  # part of a series cached: the rest is fetched instance by instance
        Path(name).unlink()
    assert (lambda f: (f.fetched, f.from_cache))(server.fetch(study)) == (2, 12)
    # the cached files hold the very data elements of the originals
    originals = {pydicom.dcmread(p).SOPInstanceUID: pydicom.dcmread(p) for p in folder.iterdir()}
    for name in first:
        cached = pydicom.dcmread(name)
        assert cached == originals[cached.SOPInstanceUID] and cached.PixelData
    assert not list((tmp_path / "cache").glob(".*"))  # no temporary file left


def test_real_140_slice_series_equals_the_folder_read(orthanc, tmp_path):
    folder = SHARED_DICOM / "philips_exam" / "S2020"
    if not folder.exists():
        pytest.skip(f"{folder} is absent (the real CT exams live in ../shared)")
    orthanc.upload([f for series in sv.list_series(folder) for f in series.files])  # not the DIRFILE
    local = sv.read_dicom(folder)
    meta = sv.get_metadata(local)
    remote = sv.read_dicom(
        DicomwebServer(orthanc.dicomweb_url, cache_dir=tmp_path / "c"),
        study=meta["StudyInstanceUID"],
        series=meta["SeriesInstanceUID"],
    )
    assert local.dimensions[2] == 140
    _same_volume(remote, local)


def _one_line_error(call, *match) -> str:
    with pytest.raises(sv.DicomError) as caught:
        call()
    text = str(caught.value)
    assert "\n" not in text
    for part in match:
        assert part in text
    return text


def test_a_server_that_is_down_is_one_line_naming_it(tmp_path):
    url = f"http://127.0.0.1:{free_port()}/dicom-web"
    _one_line_error(lambda: sv.read_dicom(url, study="1.2.3"), url, "cannot connect")
    _one_line_error(lambda: sv.list_series(url, study="1.2.3"), url, "cannot connect")


def test_an_unknown_study_or_series_is_a_404(orthanc, phantom_exam, tmp_path):
    _, study = phantom_exam
    server = DicomwebServer(orthanc.dicomweb_url, cache_dir=tmp_path)
    _one_line_error(lambda: sv.read_dicom(server, study="1.2.3.4"), orthanc.dicomweb_url, "no study 1.2.3.4")
    _one_line_error(lambda: sv.read_dicom(server, study=study, series="1.2.3.4"), "no series 1.2.3.4")
    with pytest.raises(sv.ParameterError, match="must be a DICOM UID"):
        sv.read_dicom(server, study="../../etc")


def test_a_server_that_never_answers_times_out(tmp_path):
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    held = []
    thread = threading.Thread(target=lambda: held.extend(listener.accept() for _ in range(1)), daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{listener.getsockname()[1]}/dicom-web"
    started = time.monotonic()
    try:
        _one_line_error(
            lambda: sv.read_dicom(DicomwebServer(url, timeout_s=0.5, cache_dir=tmp_path), study="1.2.3"),
            url,
            "no answer within 0.5 s",
        )
        assert time.monotonic() - started < 10
    finally:
        listener.close()
        for conn, _ in held:
            conn.close()


def test_a_partial_series_is_refused_and_leaves_no_half_file(orthanc, tmp_path):
    import pydicom

    image, _ = sv.data.spine_phantom(shape=(6, 32, 32), seed=1)
    files = sv.data.write_dicom_series(image, tmp_path / "src", seed=1616, series_uid=DENIED_SERIES_UID)
    ds = pydicom.dcmread(files[3])
    ds.SOPInstanceUID = DENIED_SOP_UID  # listed by QIDO-RS, refused (HTTP 403) by the server's Lua filter
    ds.save_as(files[3])
    orthanc.upload(files)
    cache = tmp_path / "cache"
    text = _one_line_error(
        lambda: sv.read_dicom(DicomwebServer(orthanc.dicomweb_url, cache_dir=cache), study=_study_of(files)),
        "partial series: 1 of 6 instances",
        DENIED_SOP_UID,
        "403",
    )
    assert orthanc.dicomweb_url in text
    assert len(list(cache.glob("*.dcm"))) == 5 and not list(cache.glob(".*"))


def test_a_server_error_is_one_line(orthanc, tmp_path):
    image, _ = sv.data.spine_phantom(shape=(6, 32, 32), seed=1)
    files = sv.data.write_dicom_series(image, tmp_path / "src", seed=1618)
    ids = orthanc.upload(files)
    # the file of one instance disappears from Orthanc's storage: Orthanc answers HTTP 500
    uuid = orthanc.rest("GET", f"/instances/{ids[3]}/attachments/dicom/info")["Uuid"]
    (orthanc.storage / uuid[:2] / uuid[2:4] / uuid).unlink()
    _one_line_error(
        lambda: sv.read_dicom(
            DicomwebServer(orthanc.dicomweb_url, cache_dir=tmp_path / "c"), study=_study_of(files)
        ),
        orthanc.dicomweb_url,
        "HTTP 500",
    )


def _cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "spinevtk.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_info_lists_studies_and_series(orthanc, phantom_exam, tmp_path, monkeypatch):
    folder, study = phantom_exam
    monkeypatch.setenv("SPINEVTK_DICOMWEB_CACHE", str(tmp_path))
    listing = _cli("info", orthanc.dicomweb_url)
    assert listing.returncode == 0, listing.stderr
    block = listing.stdout.split(f"study {study}")[1].split("\nstudy ")[0]
    # 12 slices and the localizer in one series; the capture in another
    assert "spinevtk phantom" in block and " 13 " in block and " 1 " in block
    detailed = _cli("info", orthanc.dicomweb_url, "--study", study)
    assert detailed.returncode == 0, detailed.stderr
    assert detailed.stdout.strip() == sv.list_series(folder).table().strip()
    down = _cli("info", f"http://127.0.0.1:{free_port()}/dicom-web")
    assert down.returncode == 2 and down.stderr.count("\n") == 1 and "cannot connect" in down.stderr


# --- rendered views back into the study -------------------------------------------------------


def test_view_orientation_matches_the_rendered_picture():
    """A bright block at the patient's left and head shows where PatientOrientation says."""
    from spinevtk.pacs.capture import view_orientation

    image, _ = sv.data.spine_phantom(shape=(16, 48, 48), seed=0)
    values = np.full((16, 48, 48), -1000, np.int16)
    values[10:16, 20:28, 36:48] = 1500  # high slice index = superior (+z), high column = patient left (+x)
    image.point_data["HU"] = values.ravel()
    assert np.allclose(image.direction_matrix, np.eye(3))
    for view in ("anterior", "left", "posterior"):
        picture = sv.render_png(image, None, mode="mip", view=view, size=(96, 96)).astype(float).sum(axis=2)
        rows, columns = np.nonzero(picture > picture.max() / 2)
        across, down = view_orientation(view)
        side = {"L": 1, "R": -1}.get(across, 0)
        if side:
            assert np.sign(columns.mean() - 47.5) == side, (view, across)
        assert down == "F" and rows.mean() < 47.5  # the head at the top


def test_views_stored_as_secondary_capture_in_the_source_study(orthanc, tmp_path):
    import pydicom

    image, _ = sv.data.spine_phantom(shape=(8, 48, 48), seed=2)
    files = sv.data.write_dicom_series(image, tmp_path / "src", seed=1617)
    orthanc.upload(files)
    source = pydicom.dcmread(files[0], stop_before_pixels=True)
    volume = sv.read_dicom(files)
    views = {v: sv.render_png(volume, None, view=v, size=(64, 48)) for v in ("anterior", "left")}
    from spinevtk.pacs.capture import views_to_secondary_capture

    server = DicomwebServer(orthanc.dicomweb_url, cache_dir=tmp_path / "cache")
    images = views_to_secondary_capture(views, files[0])
    server.store(images, source.StudyInstanceUID)
    server.store(views_to_secondary_capture(views, files[0]), source.StudyInstanceUID)  # again: replaces
    listed = server.series(source.StudyInstanceUID)
    new = [s for s in listed if s["SeriesInstanceUID"] != source.SeriesInstanceUID]
    assert len(listed) == 2 and len(new) == 1 and new[0]["NumberOfSeriesRelatedInstances"] == 2
    fetched = [pydicom.dcmread(f) for f in server.fetch(source.StudyInstanceUID, new[0]["SeriesInstanceUID"])]
    by_view = {ds.ImageComments.split(", ")[1].split()[0]: ds for ds in fetched}
    for name, ds in by_view.items():
        assert ds.SOPClassUID == pydicom.uid.SecondaryCaptureImageStorage
        assert (ds.PatientID, ds.PatientName, ds.StudyInstanceUID) == (
            source.PatientID,
            source.PatientName,
            source.StudyInstanceUID,
        )
        assert list(ds.ImageType)[:2] == ["DERIVED", "SECONDARY"]
        assert ds.ReferencedSeriesSequence[0].SeriesInstanceUID == source.SeriesInstanceUID
        np.testing.assert_array_equal(ds.pixel_array, views[name])
    assert list(by_view["left"].PatientOrientation) == ["P", "F"]
    with pytest.raises(sv.ParameterError, match="RGB uint8"):
        views_to_secondary_capture({"left": views["left"].astype(float)}, files[0])


def test_a_server_that_answers_nonsense_is_one_line(tmp_path):
    """An HTTP server that is not a DICOMweb one: 200 with an HTML page to every request."""
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    class Nonsense(BaseHTTPRequestHandler):
        def do_GET(self):
            body = b"<html>not DICOMweb</html>"
            self.send_response(200)
            self.send_header("Content-Type", "application/dicom+json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Nonsense)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{httpd.server_address[1]}/dicom-web"
    try:
        _one_line_error(
            lambda: sv.read_dicom(DicomwebServer(url, cache_dir=tmp_path), study="1.2.3"),
            url,
            "the server's reply cannot be read",
        )
        _one_line_error(lambda: sv.batch.find_studies([url]), url, "cannot be read")
    finally:
        httpd.shutdown()
        httpd.server_close()
    assert not list(tmp_path.iterdir())
