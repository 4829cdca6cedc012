"""A DICOMweb server that misbehaves (dicomweb_fake, 127.0.0.1 only): every fault is a one-line
spinevtk error naming the server, memory stays bounded, and the cache holds only whole instances."""

from __future__ import annotations

import time
import tracemalloc

import pydicom
import pytest
from dicomweb_fake import MISBEHAVIOURS, FakeDicomweb

import spinevtk as sv
from spinevtk.pacs import DicomwebServer

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

TOKEN = "tok-Fz90-never-shown"
REPLY_LIMIT_BYTES = 64 << 20
TIMEOUT_S = 2.0
EXPECTED = {  # misbehaviour -> what the error must say
    "wrong content type": "not JSON",
    "truncated multipart": "without its closing boundary (truncated)",
    "claims 10 GB": "claims 10000000000 bytes, more than the 67108864 accepted",
    "streams 10 GB": "runs past 67108864 bytes: cut off and refused",
    "hangs": f"no answer within {TIMEOUT_S:g} s",
    "redirects": "redirects to another host (('http', '127.0.0.2'",
    "server error": "HTTP 500",
    "dies mid-series": "partial series: 4 of 6 instances could not be fetched",
}


@pytest.fixture(scope="module")
def exam(tmp_path_factory):
    image, _ = sv.data.spine_phantom(shape=(6, 32, 32), seed=3)
    folder = tmp_path_factory.mktemp("exam")
    sv.data.write_dicom_series(image, folder, seed=900)
    return folder


def _whole_instances(cache, originals) -> int:
    """Every file in ``cache`` is a complete instance equal to its original (and no temporary is left)."""
    by_sop = {str(pydicom.dcmread(p).SOPInstanceUID): pydicom.dcmread(p) for p in originals}
    files = sorted(cache.iterdir()) if cache.exists() else []
    for path in files:
        assert path.suffix == ".dcm" and not path.name.startswith("."), path
        ds = pydicom.dcmread(path)
        assert ds.PixelData == by_sop[str(ds.SOPInstanceUID)].PixelData, path
    return len(files)


@pytest.mark.parametrize("misbehaviour", MISBEHAVIOURS)
def test_a_misbehaving_server_gives_one_line_bounded_memory_and_a_clean_cache(
    misbehaviour, exam, tmp_path, robustness, measured
):
    originals = sorted(exam.iterdir())
    study = str(pydicom.dcmread(originals[0]).StudyInstanceUID)
    with FakeDicomweb(originals, tokens={TOKEN}) as fake:
        fake.misbehaviour = misbehaviour
        remote = DicomwebServer(
            fake.url,
            cache_dir=tmp_path / "cache",
            timeout_s=TIMEOUT_S,
            token=TOKEN,
            max_reply_bytes=REPLY_LIMIT_BYTES,
            workers=2,
        )
        tracemalloc.start()
        started = time.perf_counter()
        try:
            with pytest.raises(sv.DicomError) as caught:
                remote.fetch(study)
            seconds = time.perf_counter() - started
            peak_bytes = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        text = str(caught.value)
        assert text.startswith(fake.url) and "\n" not in text and TOKEN not in text, text
        assert EXPECTED[misbehaviour] in text, text
        assert peak_bytes < REPLY_LIMIT_BYTES + (16 << 20), peak_bytes  # never the 10 GB claimed
        assert seconds < 6 * TIMEOUT_S + 10, seconds
        whole = _whole_instances(tmp_path / "cache", originals)
        if misbehaviour == "truncated multipart":
            assert whole == 5  # the parts before the cut are whole and kept; the cut one is not written
        if misbehaviour == "dies mid-series":
            assert whole == 2  # what came before the server went down is kept, whole
        if misbehaviour == "redirects":
            assert len(fake.requests) == 1  # nothing followed the redirect
        # the same server behaving again: the read completes from what is cached plus the rest
        fake.misbehaviour = None
        volume = sv.read_dicom(remote, study=study, progress=False)
        assert volume.dimensions == (32, 32, 6)
    robustness["DICOMweb server faults"] += 1
    measured[f"DICOMweb fault '{misbehaviour}'"] = (
        f"{seconds:.2f} s to the error, peak Python memory {peak_bytes / 2**20:.1f} MiB, "
        f"{whole} whole instances kept"
    )
