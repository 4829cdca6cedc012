"""Every command takes every source the readers take (issue 28): a DICOM folder, a DICOM file,
NIfTI, NRRD, MetaImage and a DICOMweb URL with --study; each gives the same volume, so the same
picture, as the DICOM folder."""

from __future__ import annotations

import pydicom
import pytest
from dicomweb_fake import FakeDicomweb
from matplotlib.image import imread

import spinevtk as sv
from spinevtk.bench.render import psnr
from spinevtk.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SOURCES = ("dicom folder", "dicom file", "nifti", "nrrd", "metaimage", "dicomweb")
SIZE = "48x48"


@pytest.fixture(scope="module")
def phantom_files(tmp_path_factory):
    """The same phantom as a DICOM series, one multi-frame DICOM file, .nii.gz, .nrrd and .mha."""
    image, _ = sv.data.spine_phantom(shape=(8, 48, 48), seed=5, spacing=(1.5, 1.5, 3.0))
    root = tmp_path_factory.mktemp("sources")
    sv.data.write_dicom_series(image, root / "series", seed=11)
    sv.data.write_dicom_series(image, root / "multiframe", seed=12, multiframe=True)
    (frames,) = sorted((root / "multiframe").iterdir())
    paths = {"dicom folder": root / "series", "dicom file": frames}
    for name, suffix in (("nifti", ".nii.gz"), ("nrrd", ".nrrd"), ("metaimage", ".mha")):
        paths[name] = sv.write_image(sv.read_dicom(root / "series"), root / f"ct{suffix}")
    return image, paths


@pytest.fixture
def source_arguments(phantom_files, tmp_path, monkeypatch):
    """name -> the command line's source arguments; the DICOMweb one served while the test runs."""
    _, paths = phantom_files
    monkeypatch.setenv("SPINEVTK_DICOMWEB_CACHE", str(tmp_path / "cache"))
    files = sorted(paths["dicom folder"].iterdir())
    study = str(pydicom.dcmread(files[0], stop_before_pixels=True).StudyInstanceUID)
    with FakeDicomweb(files) as server:
        arguments = {name: [str(path)] for name, path in paths.items()}
        arguments["dicomweb"] = [server.url, "--study", study]
        yield arguments


@pytest.mark.parametrize("source", SOURCES)
def test_render_takes_every_source(source, source_arguments, tmp_path):
    reference, picture = tmp_path / "folder.png", tmp_path / "picture.png"
    assert main(["render", *source_arguments["dicom folder"], "-o", str(reference), "--size", SIZE]) == 0
    assert main(["render", *source_arguments[source], "-o", str(picture), "--size", SIZE]) == 0
    expected, shown = (imread(path)[..., :3] * 255.0 for path in (reference, picture))
    assert expected.max() > 50  # the phantom is drawn, not a black frame
    assert psnr(shown, expected) >= 40


def _same_volume(image, phantom_files):
    import numpy as np

    expected = sv.read_dicom(phantom_files[1]["dicom folder"])
    np.testing.assert_array_equal(np.asarray(image.active_scalars), np.asarray(expected.active_scalars))
    np.testing.assert_allclose(image.origin, expected.origin, atol=1e-3)
    np.testing.assert_allclose(image.spacing, expected.spacing, atol=1e-4)


@pytest.mark.parametrize("source", SOURCES)
def test_serve_takes_every_source(source, source_arguments, phantom_files, monkeypatch):
    pytest.importorskip("trame")
    from spinevtk.viewer.web import WebViewer

    served = []
    monkeypatch.setattr(WebViewer, "start", lambda self, **_: served.append(self.scene))
    assert main(["serve", *source_arguments[source], "--port", "0"]) == 0
    (scene,) = served
    _same_volume(scene.image, phantom_files)
    assert scene.volume.mode.name == "phong" and scene.preset == "ct-bone"  # the default look
    scene.plotter.close()


@pytest.mark.parametrize("source", SOURCES)
def test_view_takes_every_source(source, source_arguments, phantom_files, monkeypatch):
    import pyvista as pv

    from spinevtk.viewer import Viewer

    shown = []
    monkeypatch.setenv("DISPLAY", ":0")  # the command's check; the window stays off-screen
    monkeypatch.setattr(pv, "OFF_SCREEN", True)
    monkeypatch.setattr(Viewer, "show", lambda self, **_: shown.append(self))
    assert main(["view", *source_arguments[source]]) == 0
    (viewer,) = shown
    _same_volume(viewer.image, phantom_files)
    viewer.plotter.close()


def test_a_source_option_that_does_not_apply_is_named(phantom_files, capsys):
    _, paths = phantom_files
    assert main(["render", str(paths["nifti"]), "-o", "x.png", "--series", "1"]) == 2
    assert "series only apply to DICOM" in capsys.readouterr().err
    assert main(["render", str(paths["nifti"]), "-o", "x.png", "--insecure"]) == 2
    assert "need a DICOMweb URL" in capsys.readouterr().err
