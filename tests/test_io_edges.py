"""io edge cases (issue 29): how many slices a resampled stack gets when its extent is an exact
multiple of the spacing (the floating-point sum of the gaps lands a hair below or above the
multiple, and the count must be the multiple's, not one fewer or one more), and what a folder's
files that are not DICOM are reported as."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from pydicom.dataset import Dataset

import spinevtk as sv
from spinevtk.io.resample import uniform_positions


def _summed(step, gaps) -> np.ndarray:
    """Slice distances as a reader gets them: the gaps added one by one in floating point."""
    return np.concatenate([[0.0], np.cumsum(np.full(gaps, step))])


@pytest.mark.parametrize("step", [0.1, 0.7, 1.1, 0.625, 2.5, 0.3])
@pytest.mark.parametrize("gaps", [3, 7, 13, 40])
def test_an_extent_at_an_exact_multiple_of_the_spacing_keeps_every_slice(step, gaps):
    distances = _summed(step, gaps)
    given = uniform_positions(distances, step)
    assert given.size == gaps + 1
    assert given[-1] == pytest.approx(distances[-1], abs=1e-9)
    smallest_gap = uniform_positions(distances, None)  # the default: the smallest gap, shrunk to fit
    assert smallest_gap.size == gaps + 1
    assert smallest_gap[-1] == distances[-1]


@pytest.mark.parametrize("step", [0.7, 1.1, 2.5])
def test_a_hair_short_of_a_multiple_the_last_position_is_not_past_the_stack(step):
    """0.01 mm short of 5 steps: 5 positions at the spacing (the sixth would lie outside); the
    default step is shrunk to put the last slice on the last position instead."""
    distances = np.array([0.0, 2 * step, 5 * step - 0.01])
    given = uniform_positions(distances, step)
    assert given.size == 5 and given[-1] < distances[-1]
    shrunk = uniform_positions(distances, None, default_step=step)
    assert shrunk.size == 6 and shrunk[-1] == pytest.approx(distances[-1])


@pytest.mark.parametrize("spacing_mm, slices", [(0.7, 11), (1.4, 6), (2.1, 4), (0.35, 21)])
def test_read_dicom_at_a_spacing_dividing_the_extent_gives_its_count(tmp_path, spacing_mm, slices):
    """11 slices 0.7 mm apart (7 mm, ImagePositionPatient written in decimal): resampled to 0.7,
    1.4 or 0.35 mm they give 11, 6 or 21 slices; to 2.1 mm (7 / 2.1 = 3.33) 4 slices."""
    image = pv.ImageData(dimensions=(8, 8, 11), spacing=(0.9, 0.9, 0.7), origin=(-3.1, 4.7, -118.3))
    image.point_data["HU"] = np.linspace(-500, 1500, image.n_points).astype(np.float32)
    folder = tmp_path / "ct"
    sv.data.write_dicom_series(image, folder)
    read = sv.read_dicom(folder, spacing=spacing_mm, progress=False)
    assert read.dimensions[2] == slices
    assert read.spacing[2] == pytest.approx(spacing_mm)
    assert read.origin[2] == pytest.approx(-118.3, abs=1e-4)


def test_files_that_are_not_dicom_are_reported_as_such_not_as_truncated_dicom(tmp_path):
    """Read with force (no preamble), a text file, random bytes and zeros hold no SOPClassUID,
    Rows or Modality: "not a DICOM file", not counted among the unreadable DICOM files."""
    (tmp_path / "notes.txt").write_text("no DICOM here")
    (tmp_path / "random.bin").write_bytes(np.random.default_rng(0).bytes(4000))
    (tmp_path / "zeros.dcm").write_bytes(bytes(300))
    # DICOM elements without a preamble, but nothing of an image: no SOPClassUID, Rows or Modality
    elements = Dataset()
    elements.PatientName, elements.StudyDate = "Doe^Jane", "20260101"
    elements.save_as(tmp_path / "elements.dcm", implicit_vr=True, little_endian=True)
    found = sv.list_series(tmp_path, progress=False)
    assert len(found) == 0
    assert sorted((Path(f.path).name, f.reason, f.is_dicom) for f in found.skipped) == [
        ("elements.dcm", "not a DICOM file", False),
        ("notes.txt", "not a DICOM file", False),
        ("random.bin", "not a DICOM file", False),
        ("zeros.dcm", "not a DICOM file", False),
    ]
