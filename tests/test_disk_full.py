"""A disk that fills while spinevtk writes: a child process under ``RLIMIT_FSIZE`` (64 KiB, SIGXFSZ
ignored, so writes fail with EFBIG as on a full disk). Every writer raises a spinevtk error naming
the file, leaves nothing half-written, and an older file in the way is kept as it was.
Run as a script (``python tests/test_disk_full.py FOLDER``) it is that child.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

FILE_SIZE_LIMIT_BYTES = 64 << 10


def _child(folder: Path) -> None:
    import resource
    import signal
    import warnings

    import pydicom

    sys.path.insert(0, str(Path(__file__).parent))
    from dicomweb_fake import FakeDicomweb

    import spinevtk as sv

    warnings.simplefilter("ignore")
    image, _ = sv.data.spine_phantom(shape=(6, 256, 256), seed=1)  # 128 KiB a slice
    files = sv.data.write_dicom_series(image, folder / "source")
    seg = sv.segment_spine(sv.read_dicom(folder / "source", progress=False), method="bone")
    (folder / "old.nrrd").write_bytes(b"an older file")
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_SIZE_LIMIT_BYTES, FILE_SIZE_LIMIT_BYTES))
    study = str(pydicom.dcmread(files[0], stop_before_pixels=True).StudyInstanceUID)
    with FakeDicomweb(files) as pacs:
        writers = {
            "write_image": lambda: sv.write_image(image, folder / "old.nrrd"),
            "write_dicom_series": lambda: sv.data.write_dicom_series(image, folder / "series"),
            "seg.save": lambda: seg.save(folder / "mask.nii"),  # uncompressed: 384 KiB
            "DICOMweb cache": lambda: sv.pacs.DicomwebServer(pacs.url, cache_dir=folder / "cache").fetch(
                study
            ),
        }
        for name, write in writers.items():
            try:
                write()
                outcome = "written"
            except sv.SpinevtkError as exc:
                outcome = f"spinevtk: {exc}"
            except BaseException as exc:  # what the test exists to catch
                outcome = f"crashed: {type(exc).__name__}: {exc}"
            print(json.dumps({"writer": name, "outcome": outcome}), flush=True)


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_FSIZE and SIGXFSZ are POSIX; tried on Linux")
def test_a_full_disk_loses_nothing_and_leaves_nothing_half_written(tmp_path, robustness):
    child = subprocess.run(
        [sys.executable, __file__, str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert child.returncode == 0, child.stderr[-3000:]
    outcomes = {line["writer"]: line["outcome"] for line in map(json.loads, child.stdout.splitlines())}
    assert len(outcomes) == 4
    for name, outcome in outcomes.items():
        assert outcome.startswith("spinevtk: ") and "cannot write: File too large" in outcome, (name, outcome)
        assert "\n" not in outcome
    assert str(tmp_path / "old.nrrd") in outcomes["write_image"]
    assert (tmp_path / "old.nrrd").read_bytes() == b"an older file"  # kept as it was
    assert not (tmp_path / "mask.nii").exists()
    assert list((tmp_path / "series").iterdir()) == []  # not one slice half-written
    assert list((tmp_path / "cache").iterdir()) == []
    leftovers = [p for p in tmp_path.rglob("*") if p.name.endswith(".part")]
    assert not leftovers, leftovers
    robustness["disk full while writing"] += len(outcomes)


if __name__ == "__main__":
    _child(Path(sys.argv[1]))
