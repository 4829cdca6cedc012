"""read_image / write_image: NIfTI, NRRD and MetaImage in LPS millimetres.

Round trips alone would pass a writer and a reader that share a mistake (a transposed direction
matrix, RAS taken for LPS), so every file spinevtk writes is also opened by an independent reader
(SimpleITK, and nibabel for NIfTI's RAS), and files written by other tools are read back against
the geometry SimpleITK gives them.
"""

from __future__ import annotations

import sys

import nibabel as nib
import nrrd
import numpy as np
import pytest
import pyvista as pv
import SimpleITK as sitk

import spinevtk as sv

EXTENSIONS = [".nii", ".nii.gz", ".nrrd", ".nhdr", ".mha", ".mhd"]


def _rotation(ax, ay, az):
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", [ax, ay, az], degrees=True).as_matrix()


DIRECTIONS = {
    "axial": np.eye(3),
    "flipped": np.diag([-1.0, 1.0, -1.0]),  # x and slice order reversed: det +1 but not identity
    "mirrored": np.diag([1.0, 1.0, -1.0]),  # left-handed (det -1): slices stacked head to feet
    "oblique": _rotation(20.0, -15.0, 30.0),
}


def _image(direction, dtype=np.int16, name="HU", shape=(5, 6, 7), seed=0):
    nz, ny, nx = shape
    image = pv.ImageData(
        dimensions=(nx, ny, nz),
        spacing=(0.781, 0.853, 2.5),
        origin=(-123.456, 87.65, -432.1),
        direction_matrix=direction,
    )
    rng = np.random.default_rng(seed)
    if np.dtype(dtype) == np.uint8:
        values = rng.integers(0, 2, nx * ny * nz).astype(np.uint8)
    elif np.issubdtype(dtype, np.integer):
        values = rng.integers(-1024, 3072, nx * ny * nz).astype(dtype)
    else:
        values = rng.normal(0, 500, nx * ny * nz).astype(dtype)
    image.point_data[name] = values
    image.set_active_scalars(name)
    return image


def _world(image, ijk) -> np.ndarray:
    """LPS mm of voxel indices (n, 3) given as (i, j, k)."""
    d = np.asarray(image.direction_matrix)
    return np.asarray(image.origin) + (np.asarray(ijk, float) * image.spacing) @ d.T


def _corners(image):
    nx, ny, nz = image.dimensions
    return np.array([[i, j, k] for i in (0, nx - 1) for j in (0, ny - 1) for k in (0, nz - 1)], float)


def _sitk_world(reference: sitk.Image, ijk) -> np.ndarray:
    return np.array([reference.TransformContinuousIndexToPhysicalPoint([float(v) for v in p]) for p in ijk])


@pytest.mark.parametrize("extension", EXTENSIONS)
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_round_trip_keeps_values_and_geometry(tmp_path, extension, direction):
    image = _image(DIRECTIONS[direction])
    before = image.copy(deep=True)
    path = tmp_path / f"volume{extension}"
    assert sv.write_image(image, path) == path
    back = sv.read_image(path)
    assert back.active_scalars_name == "HU" and back.active_scalars.dtype == np.int16
    assert back.dimensions == image.dimensions
    np.testing.assert_array_equal(back.active_scalars, image.active_scalars)
    corners = _corners(image)
    np.testing.assert_allclose(_world(back, corners), _world(image, corners), atol=1e-4)
    np.testing.assert_allclose(back.direction_matrix, image.direction_matrix, atol=1e-6)
    # an independent reader sees the same voxels at the same places
    reference = sitk.ReadImage(str(path))
    np.testing.assert_allclose(_sitk_world(reference, corners), _world(image, corners), atol=1e-4)
    nx, ny, nz = image.dimensions
    np.testing.assert_array_equal(
        sitk.GetArrayFromImage(reference), np.asarray(image.active_scalars).reshape(nz, ny, nx)
    )
    # the input is left alone and no temporary file is left behind
    assert image == before and np.array_equal(image.active_scalars, before.active_scalars)
    assert not list(tmp_path.glob(".*part"))
    assert sv.get_metadata(back)["path"] == str(path)


@pytest.mark.parametrize("extension", EXTENSIONS)
@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.uint16])
def test_round_trip_keeps_the_value_type(tmp_path, extension, dtype):
    image = _image(DIRECTIONS["oblique"], dtype=dtype, name="mask" if dtype == np.uint8 else "values")
    path = tmp_path / f"m{extension}"
    sv.write_image(image, path)
    back = sv.read_image(path)
    assert back.active_scalars.dtype == dtype
    assert back.active_scalars_name == image.active_scalars_name
    np.testing.assert_array_equal(back.active_scalars, image.active_scalars)


def test_a_segmentation_writes_its_mask(tmp_path, small_phantom):
    image, _ = small_phantom
    seg = sv.segment_spine(image, method="bone")
    sv.write_image(seg, tmp_path / "spine.nii.gz")
    back = sv.read_image(tmp_path / "spine.nii.gz")
    assert back.active_scalars_name == "mask" and back.active_scalars.dtype == np.uint8
    assert int(back.active_scalars.sum()) == seg.voxels > 0
    np.testing.assert_allclose(back.origin, image.origin, atol=1e-4)


def test_spinevtk_nifti_is_ras_for_nibabel(tmp_path):
    image = _image(DIRECTIONS["oblique"])
    sv.write_image(image, tmp_path / "ct.nii.gz")
    loaded = nib.load(tmp_path / "ct.nii.gz")
    assert int(loaded.header["sform_code"]) == 1 and int(loaded.header["qform_code"]) == 1
    nx, ny, nz = image.dimensions
    ijk = np.array([[i, j, k] for i in range(nx) for j in range(ny) for k in range(nz)], float)
    ras = nib.affines.apply_affine(loaded.affine, ijk)
    lps = _world(image, ijk)
    np.testing.assert_allclose(ras, lps * [-1, -1, 1], atol=1e-4)
    # and the voxel nibabel finds at (i, j, k) is the one spinevtk had there
    values = np.asarray(image.active_scalars).reshape(nz, ny, nx)
    data = np.asanyarray(loaded.dataobj)
    assert data.dtype == np.int16
    np.testing.assert_array_equal(data, values.transpose(2, 1, 0))
    # the qform (what ITK and many viewers use) says the same as the sform
    np.testing.assert_allclose(loaded.get_qform(), loaded.get_sform(), atol=1e-4)


def test_a_sheared_grid_keeps_its_sform_and_drops_the_qform(tmp_path):
    direction = np.eye(3)
    direction[:, 2] = [0.0, np.sin(np.radians(15)), np.cos(np.radians(15))]  # a gantry-tilt shear
    image = _image(direction)
    sv.write_image(image, tmp_path / "tilt.nii")
    loaded = nib.load(tmp_path / "tilt.nii")
    assert int(loaded.header["qform_code"]) == 0 and int(loaded.header["sform_code"]) == 1
    back = sv.read_image(tmp_path / "tilt.nii")
    corners = _corners(image)
    np.testing.assert_allclose(_world(back, corners), _world(image, corners), atol=1e-4)


def _nibabel_file(path, sform_code, qform_code):
    """An oblique NIfTI whose sform and qform disagree (different rotation, origin and sizes)."""
    data = np.arange(4 * 5 * 6, dtype=np.int16).reshape(4, 5, 6)
    sform = np.eye(4)
    sform[:3, :3] = _rotation(10, 20, -30) @ np.diag([0.8, 0.9, 2.0])
    sform[:3, 3] = [12.5, -40.0, 7.25]
    qform = np.eye(4)
    qform[:3, :3] = _rotation(-5, 0, 25) @ np.diag([0.8, 0.9, 2.0])
    qform[:3, 3] = [-3.0, 11.0, 60.0]
    image = nib.Nifti1Image(data, sform)
    image.set_sform(sform, code=sform_code)
    image.set_qform(qform, code=qform_code)
    nib.save(image, path)
    return data, sform, qform


@pytest.mark.parametrize("codes", [(1, 1), (0, 1), (1, 0)])
def test_other_tools_nifti_reads_with_simpleitks_geometry(tmp_path, codes):
    path = tmp_path / "other.nii.gz"
    data, sform, qform = _nibabel_file(path, *codes)
    image = sv.read_image(path)
    reference = sitk.ReadImage(str(path))
    corners = _corners(image)
    np.testing.assert_allclose(_world(image, corners), _sitk_world(reference, corners), atol=1e-4)
    chosen = sform if codes[0] > 0 else qform
    lps = nib.affines.apply_affine(chosen, corners) * [-1, -1, 1]
    np.testing.assert_allclose(_world(image, corners), lps, atol=1e-4)
    np.testing.assert_array_equal(np.asarray(image.active_scalars).reshape(6, 5, 4), data.transpose(2, 1, 0))
    assert sv.get_metadata(image)["affine_source"] == ("sform" if codes[0] > 0 else "qform")


def test_an_aligned_sform_wins_over_a_scanner_qform_as_in_nibabel(tmp_path):
    """sform code 2 (aligned), qform code 1: the NIfTI header's priority (and nibabel) take the
    sform; ITK takes the qform here. spinevtk follows nibabel, and says which it used."""
    path = tmp_path / "aligned.nii"
    _, sform, qform = _nibabel_file(path, 2, 1)
    image = sv.read_image(path)
    corners = _corners(image)
    np.testing.assert_allclose(
        _world(image, corners), nib.affines.apply_affine(sform, corners) * [-1, -1, 1], atol=1e-4
    )
    itk = _sitk_world(sitk.ReadImage(str(path)), corners)
    assert np.abs(itk - _world(image, corners)).max() > 1.0  # the documented difference is real
    assert sv.get_metadata(image)["affine_source"] == "sform"


def test_simpleitk_files_read_with_simpleitks_geometry(tmp_path):
    values = np.random.default_rng(1).integers(-1000, 2000, (6, 5, 4)).astype(np.int16)
    reference = sitk.GetImageFromArray(values)
    reference.SetSpacing((0.7, 0.9, 3.0))
    reference.SetOrigin((-100.5, 20.25, 300.0))
    reference.SetDirection(tuple(_rotation(-12, 8, 40).ravel()))
    for extension in (".nii.gz", ".nrrd", ".mha", ".mhd"):
        path = tmp_path / f"itk{extension}"
        sitk.WriteImage(reference, str(path), useCompression=extension != ".mhd")
        image = sv.read_image(path)
        corners = _corners(image)
        np.testing.assert_allclose(
            _world(image, corners), _sitk_world(reference, corners), atol=1e-4, err_msg=extension
        )
        np.testing.assert_array_equal(np.asarray(image.active_scalars).reshape(values.shape), values)
        assert image.active_scalars.dtype == np.int16


def test_nrrd_in_ras_space_is_turned_to_lps(tmp_path):
    data = np.arange(3 * 4 * 5, dtype=np.int16).reshape(3, 4, 5)  # (i, j, k)
    columns = _rotation(0, 0, 30) @ np.diag([1.0, 1.5, 2.0])
    header = {
        "space": "right-anterior-superior",
        "space directions": columns.T,
        "space origin": np.array([10.0, 20.0, 30.0]),
        "kinds": ["domain"] * 3,
    }
    nrrd.write(str(tmp_path / "ras.nrrd"), data, header)
    image = sv.read_image(tmp_path / "ras.nrrd")
    corners = _corners(image)
    ras = np.array([10.0, 20.0, 30.0]) + corners @ columns.T
    np.testing.assert_allclose(_world(image, corners), ras * [-1, -1, 1], atol=1e-9)
    reference = sitk.ReadImage(str(tmp_path / "ras.nrrd"))
    np.testing.assert_allclose(_world(image, corners), _sitk_world(reference, corners), atol=1e-4)
    np.testing.assert_array_equal(np.asarray(image.active_scalars).reshape(5, 4, 3), data.transpose(2, 1, 0))


def test_vtks_metaimage_reader_would_have_transposed_the_direction(tmp_path):
    """Why MetaImage is parsed here: VTK takes ITK's TransformMatrix as rows."""
    from vtkmodules.vtkIOImage import vtkMetaImageReader

    image = _image(DIRECTIONS["oblique"])
    sv.write_image(image, tmp_path / "o.mha")
    reader = vtkMetaImageReader()
    reader.SetFileName(str(tmp_path / "o.mha"))
    reader.Update()
    matrix = reader.GetOutput().GetDirectionMatrix()
    vtk_direction = np.array([[matrix.GetElement(r, c) for c in range(3)] for r in range(3)])
    np.testing.assert_allclose(vtk_direction, np.asarray(image.direction_matrix).T, atol=1e-9)
    np.testing.assert_allclose(
        sv.read_image(tmp_path / "o.mha").direction_matrix, image.direction_matrix, atol=1e-12
    )


def _with_scaling(path, slope, intercept):
    """Set scl_slope and scl_inter in a written .nii (nibabel resets them on save)."""
    data = bytearray(path.read_bytes())
    data[112:120] = np.array([slope, intercept], "<f4").tobytes()  # NIfTI-1 header offsets
    path.write_bytes(bytes(data))


def test_nifti_scaling_is_applied_and_exact_integers_stay_integer(tmp_path):
    raw = (np.arange(60, dtype=np.uint16) * 67).reshape(3, 4, 5)  # odd and even: half of them not integers
    nib.save(nib.Nifti1Image(raw, np.eye(4)), tmp_path / "scaled.nii")
    _with_scaling(tmp_path / "scaled.nii", 1.0, -1024.0)
    assert nib.load(tmp_path / "scaled.nii").dataobj.inter == -1024.0
    back = sv.read_image(tmp_path / "scaled.nii")
    assert back.active_scalars.dtype == np.int16
    np.testing.assert_array_equal(
        np.asarray(back.active_scalars).reshape(5, 4, 3), raw.transpose(2, 1, 0).astype(np.int32) - 1024
    )
    nib.save(nib.Nifti1Image(raw, np.eye(4)), tmp_path / "half.nii")
    _with_scaling(tmp_path / "half.nii", 0.5, -1024.0)
    half = sv.read_image(tmp_path / "half.nii")
    assert half.active_scalars.dtype == np.float32
    np.testing.assert_allclose(
        np.asarray(half.active_scalars).reshape(5, 4, 3), raw.transpose(2, 1, 0) * 0.5 - 1024
    )
    np.testing.assert_allclose(
        np.asarray(half.active_scalars),
        np.asarray(nib.load(tmp_path / "half.nii").get_fdata()).ravel(order="F"),
    )


def test_a_dicom_folder_reads_through_read_dicom(tmp_path, small_phantom):
    image, _ = small_phantom
    files = sv.data.write_dicom_series(image, tmp_path / "exam", localizer=True)
    via_image = sv.read_image(tmp_path / "exam")
    np.testing.assert_array_equal(via_image.active_scalars, sv.read_dicom(tmp_path / "exam").active_scalars)
    assert sv.get_metadata(via_image)["Modality"] == "CT"
    from_files = sv.read_image(files[::-1])  # a list of files, in any order
    np.testing.assert_array_equal(from_files.active_scalars, via_image.active_scalars)
    np.testing.assert_allclose(from_files.origin, image.origin, atol=1e-4)
    single = sv.read_image(files[3])
    assert single.dimensions == (96, 96, 1)
    np.testing.assert_allclose(single.origin, _world(image, [[0, 0, 3]])[0], atol=1e-4)
    sv.write_image(image, tmp_path / "a.mha")
    with pytest.raises(sv.ParameterError, match="only apply to DICOM"):
        sv.read_image(tmp_path / "a.mha", series=1)


def _one_line_error(call, *needles):
    with pytest.raises(sv.SpinevtkError) as caught:
        call()
    text = str(caught.value)
    assert "\n" not in text
    for needle in needles:
        assert needle in text, text
    return text


def test_bad_paths_and_extensions_are_one_line_errors(tmp_path):
    image = _image(np.eye(3))
    _one_line_error(
        lambda: sv.write_image(image, tmp_path / "out.png"), "out.png", "unknown image file extension"
    )
    _one_line_error(lambda: sv.read_image(tmp_path / "missing.nii"), "missing.nii", "no such file")
    (tmp_path / "notes.txt").write_text("hello")
    _one_line_error(lambda: sv.read_image(tmp_path / "notes.txt"), "notes.txt", "extension")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _one_line_error(lambda: sv.write_image(image, blocker / "out.nii.gz"), "out.nii.gz", "cannot write")
    (tmp_path / "dir.nrrd").mkdir()
    _one_line_error(lambda: sv.write_image(image, tmp_path / "dir.nrrd"), "dir.nrrd", "is a folder")
    _one_line_error(lambda: sv.write_image(image, tmp_path / "x.dcm"), "x.dcm", "DICOM SEG")
    for extension in (".nii", ".nii.gz", ".nrrd", ".mha"):
        bad = tmp_path / f"garbage{extension}"
        bad.write_bytes(b"not an image at all\n" * 10)
        _one_line_error(lambda: sv.read_image(bad), str(bad))
    with pytest.raises(sv.ParameterError, match="no active point scalars"):
        sv.write_image(pv.ImageData(dimensions=(2, 2, 2)), tmp_path / "empty.nii")
    assert not (tmp_path / "empty.nii").exists() and not list(tmp_path.glob(".*part"))


def test_a_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    image = _image(np.eye(3))
    path = tmp_path / "keep.mha"
    sv.write_image(image, path)
    before = path.read_bytes()
    import spinevtk.io.metaimage as metaimage

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(metaimage.Path, "write_bytes", broken)
    _one_line_error(lambda: sv.write_image(_image(np.eye(3), seed=5), path), "keep.mha", "No space left")
    assert path.read_bytes() == before and not list(tmp_path.glob(".*part"))


def test_a_missing_library_is_named(tmp_path, monkeypatch):
    image = _image(np.eye(3))
    monkeypatch.setitem(sys.modules, "nibabel", None)
    _one_line_error(lambda: sv.write_image(image, tmp_path / "a.nii"), "nibabel", "pip install")
    monkeypatch.setitem(sys.modules, "nrrd", None)
    _one_line_error(lambda: sv.write_image(image, tmp_path / "a.nrrd"), "pynrrd", "pip install")


@pytest.mark.parametrize("extension", EXTENSIONS)
def test_truncated_files_raise_or_read_exactly(tmp_path, extension):
    """Every prefix of a written file (its data file for .nhdr/.mhd) raises a spinevtk error, or,
    where only a gzip trailer is cut (nibabel and pynrrd stop reading at the last voxel), gives
    exactly the values written."""
    image = _image(DIRECTIONS["oblique"], shape=(6, 20, 20))
    path = tmp_path / f"t{extension}"
    sv.write_image(image, path)
    data_file = {".nhdr": tmp_path / "t.raw.gz", ".mhd": tmp_path / "t.zraw"}.get(extension, path)
    full = data_file.read_bytes()
    read = 0
    for length in sorted(set(range(0, len(full), 97)) | {len(full) - 1, len(full) - 4}):
        data_file.write_bytes(full[:length])
        try:
            back = sv.read_image(path)
        except sv.SpinevtkError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)
            continue
        read += 1
        assert length >= len(full) - 8 and extension in (".nii.gz", ".nrrd", ".nhdr"), length
        np.testing.assert_array_equal(back.active_scalars, image.active_scalars)
    assert read <= 2


def test_a_header_claiming_a_huge_volume_is_refused_before_allocating(tmp_path):
    header = (
        "ObjectType = Image\nNDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_SHORT\n"
        "ElementSpacing = 1 1 1\nElementDataFile = LOCAL\n"
    )
    (tmp_path / "huge.mha").write_bytes(header.encode() + b"\0" * 64)
    _one_line_error(lambda: sv.read_image(tmp_path / "huge.mha"), "huge.mha", "memory budget")
    nib.save(nib.Nifti1Image(np.zeros((4, 4, 4), np.int16), np.eye(4)), tmp_path / "small.nii")
    data = bytearray((tmp_path / "small.nii").read_bytes())
    data[42:48] = np.array([4000, 4000, 4000], "<i2").tobytes()  # dim[1..3]
    (tmp_path / "claims.nii").write_bytes(bytes(data))
    _one_line_error(lambda: sv.read_image(tmp_path / "claims.nii"), "claims.nii", "truncated or damaged")


@pytest.mark.parametrize("extension", [".stl", ".ply", ".obj", ".vtp"])
def test_write_mesh_keeps_the_surface_in_patient_mm(tmp_path, extension):
    image = _image(DIRECTIONS["oblique"], dtype=np.uint8, name="mask", shape=(6, 8, 8))
    nx, ny, nz = image.dimensions
    block = np.zeros((nz, ny, nx), np.uint8)
    block[1:5, 2:6, 3:7] = 1
    image.point_data["mask"] = block.ravel()
    surface = sv.mask_to_surface(image)
    path = sv.write_mesh(surface, tmp_path / f"s{extension}")
    back = pv.read(path)
    assert back.n_cells == surface.n_cells
    np.testing.assert_allclose(back.bounds, surface.bounds, atol=1e-4)  # STL stores float32
    # the surface is the block's in LPS mm: its centre is the block's centre in the image
    centre = _world(image, [[(3 + 6) / 2, (2 + 5) / 2, (1 + 4) / 2]])[0]
    np.testing.assert_allclose(np.asarray(back.points).mean(axis=0), centre, atol=0.5)
    _one_line_error(
        lambda: sv.write_mesh(surface, tmp_path / "s.xyz"), "s.xyz", "unknown mesh file extension"
    )
    assert [p.name for p in tmp_path.iterdir()] == [f"s{extension}"]  # no temporary file left
