"""Shared fixtures: the real CT exams in ../shared (skipped when absent) and small phantoms."""

from __future__ import annotations

import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import spinevtk as sv

SHARED_DICOM = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "dicom"


def shared_dicom(relative: str) -> Path:
    """A path inside ../shared/data/dicom, or skip the test when the folder is absent."""
    path = SHARED_DICOM / relative
    if not path.exists():
        pytest.skip(f"{path} is absent (the real CT exams live in ../shared, beside the project)")
    return path


REAL_CT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real" / "ts_abdomen"


@pytest.fixture(scope="session")
def real_abdomen_ct():
    """The shared real abdomen CT, read once: (HU (slices, rows, columns), TotalSegmentator's level
    labels on the same grid, names by label value, spacing (x, y, z) mm); skipped when absent."""
    if not REAL_CT.exists():
        pytest.skip(f"{REAL_CT} is absent (the real CT with its reference lives in ../shared)")
    img = sv.read_dicom(REAL_CT / "dicom")
    reference = np.load(REAL_CT / "reference_spine.npz")
    nx, ny, nz = img.dimensions
    values = np.asarray(img.active_scalars).reshape(nz, ny, nx)
    labels = reference["labels"]
    assert labels.shape == values.shape
    np.testing.assert_allclose(img.origin, reference["origin_lps_mm"], atol=1e-3)
    names = {i: str(n) for i, n in enumerate(reference["names"]) if i > 0}
    return values, labels, names, tuple(float(s) for s in img.spacing)


def hu_image(values, spacing=(3.0, 3.0, 3.0), direction=np.eye(3), origin=(0.0, 0.0, 0.0)):
    """An ImageData of (slices, rows, columns) HU values, active scalars "HU"."""
    nz, ny, nx = values.shape
    img = pv.ImageData(dimensions=(nx, ny, nz), spacing=spacing, direction_matrix=direction, origin=origin)
    img.point_data["HU"] = np.ascontiguousarray(values).reshape(-1)
    img.set_active_scalars("HU")
    return img


@pytest.fixture(scope="session")
def small_phantom():
    """A 12 x 96 x 96 phantom (noise and blur on) and its truth mask."""
    return sv.data.spine_phantom(shape=(12, 96, 96), seed=3, spacing=(1.5, 1.5, 3.0))


def hu(image) -> np.ndarray:
    """The active scalars as a (slices, rows, columns) int64 array."""
    nx, ny, nz = image.dimensions
    return np.asarray(image.active_scalars).reshape(nz, ny, nx).astype(np.int64)


def stored_range_hu(image) -> np.ndarray:
    """HU the default writer can represent (12 stored bits, intercept -1024)."""
    return np.clip(hu(image), -1024, 3071)


def linear_field(
    dimensions=(48, 56, 40),
    spacing=(0.8, 0.7, 1.0),
    origin=(-20.0, -30.0, 100.0),
    gradient=(3.0, 10.0, 8.0),
    direction=None,
):
    """An image whose HU are a linear function of the patient position: interpolation is exact.

    Returns (image, gradient in HU/mm, the mean subtracted from the values)."""
    import pyvista as pv

    image = pv.ImageData(dimensions=dimensions, spacing=spacing, origin=origin)
    if direction is not None:
        image.direction_matrix = direction
    values = image.points @ np.asarray(gradient)
    image.point_data["HU"] = (values - values.mean()).astype(np.float32)
    return image, np.asarray(gradient), values.mean()


_ROBUSTNESS = Counter()


@pytest.fixture(scope="session")
def robustness():
    """Counts bad inputs tried, per category; printed at the end of the run."""
    return _ROBUSTNESS


_MEASURED: dict[str, str] = {}


@pytest.fixture(scope="session")
def measured():
    """Figures the fault tests measure (name -> text); printed at the end of the run."""
    return _MEASURED


def pytest_terminal_summary(terminalreporter):
    if _ROBUSTNESS:
        total = sum(_ROBUSTNESS.values())
        parts = ", ".join(f"{name} {count}" for name, count in sorted(_ROBUSTNESS.items()))
        terminalreporter.write_line(f"robustness: {total} bad inputs tried: {parts}")
    for name, text in sorted(_MEASURED.items()):
        terminalreporter.write_line(f"measured: {name}: {text}")


# --- a private Orthanc PACS and the Dask extras (issue 16) ------------------------------------


def skip_unless_available(reason: str | None) -> None:
    """Skip with ``reason`` (something the test needs is missing); fail instead when CI is set."""
    import os

    if reason:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set and {reason} (.ci/run installs it)")
        pytest.skip(reason)


def dask_missing() -> str | None:
    """Why the Dask tests cannot run here, or None."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return "dask.distributed is missing (pip install -e '.[batch]')"
    return None


def local_cluster(n_workers):
    """A Dask LocalCluster of ``n_workers`` single-threaded worker processes on 127.0.0.1, for a
    fixture to yield from (closed after); skips without Dask (fails with CI set)."""
    skip_unless_available(dask_missing())
    from dask.distributed import LocalCluster

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        local = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
    yield local
    local.close()


@pytest.fixture(scope="session")
def orthanc():
    """An Orthanc of its own on 127.0.0.1 (free port, temporary storage), stopped after the session."""
    from spinevtk.pacs.orthanc import OrthancServer, orthanc_missing

    reason = orthanc_missing()
    if reason is None:
        try:
            import dicomweb_client  # noqa: F401
        except ImportError:
            reason = "dicomweb-client is missing (pip install -e '.[pacs]')"
    skip_unless_available(reason)
    # a real server that lists an instance it then refuses, alone or in its whole series
    # (test_pacs's partial series: instance 2.25.161616161616161616 of series ...17)
    server = OrthancServer(
        lua_script="""
function IncomingHttpRequestFilter(method, uri, ip, username, httpHeaders)
  local series = "2.25.161616161616161617"
  if string.sub(uri, -string.len(series)) == series then return false end
  return string.find(uri, "2.25.161616161616161616", 1, true) == nil
end
"""
    )
    yield server
    server.stop()
