"""Interchange geometry against independent implementations, never by round trip (issue 29).

A writer and a reader that share a convention error (RAS taken for LPS, a transposed direction
matrix, a unit applied twice) pass every round trip. Here every file is written by one side and
read by the other: nibabel, pynrrd, SimpleITK and highdicom write files that spinevtk reads, and
read the files spinevtk writes. The world positions (LPS mm) of chosen voxels are compared to
1e-4 mm on a grid of unequal spacings (0.7 x 0.9 x 2.5 mm), unequal sizes and an oblique,
sometimes mirrored, direction, so that no swap, mirror or scale can hide; the value at each of
those voxels is compared too, so that data and geometry cannot be transposed together.
"""

from __future__ import annotations

import re
import warnings

import highdicom as hd
import nibabel as nib
import nrrd
import numpy as np
import pytest
import pyvista as pv
import SimpleITK as sitk
from scipy.spatial.transform import Rotation

import spinevtk as sv

SPACING = (0.7, 0.9, 2.5)  # column (i), row (j), slice (k), mm
SHAPE_XYZ = (7, 6, 5)
ORIGIN_LPS = (-101.3, 57.2, -313.7)
TOLERANCE_MM = 1e-4
ROTATION = Rotation.from_euler("xyz", [25.0, -10.0, 35.0], degrees=True).as_matrix()
DIRECTIONS = {
    "oblique": ROTATION,
    "oblique-mirrored": ROTATION @ np.diag([1.0, -1.0, 1.0]),  # det -1: a mirror cannot hide
    "sagittal": np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
}
RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0])
NIFTI_UNITS_MM = {"meter": 1000.0, "mm": 1.0, "micron": 0.001, "unknown": 1.0}
NRRD_SPACE_SIGNS = {  # file frame -> signs that take it to LPS
    "left-posterior-superior": (1, 1, 1),
    "right-anterior-superior": (-1, -1, 1),
    "left-anterior-superior": (1, -1, 1),
    "scanner-xyz": (1, 1, 1),  # not anatomical: taken as LPS, as ITK does
    "3D-right-handed": (1, 1, 1),
    "RAS": (-1, -1, 1),  # the short names the NRRD format allows (written over pynrrd's long ones)
    "LAS": (1, -1, 1),
    "LPS": (1, 1, 1),
}
_SHORT_SPACES = {
    "RAS": "right-anterior-superior",
    "LAS": "left-anterior-superior",
    "LPS": "left-posterior-superior",
}


def _values_xyz(seed=0) -> np.ndarray:
    """int16 values indexed [i, j, k], every voxel different so a transposition shows."""
    count = int(np.prod(SHAPE_XYZ))
    return np.random.default_rng(seed).permutation(count).astype(np.int16).reshape(SHAPE_XYZ)


def _chosen_voxels() -> np.ndarray:
    nx, ny, nz = SHAPE_XYZ
    corners = [[i, j, k] for i in (0, nx - 1) for j in (0, ny - 1) for k in (0, nz - 1)]
    return np.array(corners + [[2, 3, 1], [5, 1, 3]], float)


def _truth_lps(direction, ijk, origin=ORIGIN_LPS, spacing=SPACING) -> np.ndarray:
    """LPS mm of voxel indices, computed here from the definition: origin + D diag(s) ijk."""
    return np.asarray(origin) + (np.asarray(ijk, float) * np.asarray(spacing)) @ np.asarray(direction).T


def _spinevtk_lps(image: pv.ImageData, ijk) -> np.ndarray:
    d = np.asarray(image.direction_matrix)
    return np.asarray(image.origin) + (np.asarray(ijk, float) * np.asarray(image.spacing)) @ d.T


def _spinevtk_value(image: pv.ImageData, ijk) -> int:
    nx, ny, _ = image.dimensions
    i, j, k = (int(v) for v in ijk)
    return int(np.asarray(image.active_scalars)[i + nx * (j + ny * k)])


def _sitk_lps(reference: sitk.Image, ijk) -> np.ndarray:
    return np.array([reference.TransformContinuousIndexToPhysicalPoint([float(v) for v in p]) for p in ijk])


def _spinevtk_image(direction) -> pv.ImageData:
    image = pv.ImageData(dimensions=SHAPE_XYZ, spacing=SPACING, origin=ORIGIN_LPS, direction_matrix=direction)
    image.point_data["HU"] = _values_xyz().reshape(-1, order="F")
    image.set_active_scalars("HU")
    return image


def _read(path) -> pv.ImageData:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sv.read_image(path)


def _assert_same_voxels(image, expected_lps, values_xyz):
    ijk = _chosen_voxels()
    assert tuple(image.dimensions) == SHAPE_XYZ
    np.testing.assert_allclose(image.spacing, SPACING, atol=1e-6)  # not folded into the direction
    direction = np.asarray(image.direction_matrix)
    np.testing.assert_allclose(direction.T @ direction, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(_spinevtk_lps(image, ijk), expected_lps, atol=TOLERANCE_MM, rtol=0)
    for p in ijk.astype(int):
        assert _spinevtk_value(image, p) == values_xyz[tuple(p)]


def _ras_affine(direction, origin=ORIGIN_LPS, spacing=SPACING, scale=1.0) -> np.ndarray:
    """The NIfTI (RAS) affine of an LPS grid, in units of ``scale`` mm."""
    affine = np.eye(4)
    affine[:3, :3] = RAS_TO_LPS @ np.asarray(direction) @ np.diag(spacing) / scale
    affine[:3, 3] = RAS_TO_LPS @ np.asarray(origin) / scale
    return affine


# NIfTI -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("unit", list(NIFTI_UNITS_MM))
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_nibabel_nifti_in_every_spatial_unit_reads_in_lps_mm(tmp_path, unit, direction):
    values = _values_xyz()
    affine = _ras_affine(DIRECTIONS[direction], scale=NIFTI_UNITS_MM[unit])  # the same grid in that unit
    image = nib.Nifti1Image(values, affine)
    image.header.set_xyzt_units(unit)
    image.set_sform(affine, code=1)
    image.set_qform(affine, code=1)
    path = tmp_path / "nibabel.nii.gz"
    nib.save(image, path)
    expected = _truth_lps(DIRECTIONS[direction], _chosen_voxels())
    read = _read(path)
    _assert_same_voxels(read, expected, values)
    # SimpleITK applies the unit too: a third opinion on the same file
    np.testing.assert_allclose(_sitk_lps(sitk.ReadImage(str(path)), _chosen_voxels()), expected, atol=1e-3)


def _qform_affine(direction):
    """Another grid than the sform's: shifted 12 mm and turned, so the choice shows."""
    turned = Rotation.from_euler("z", 30.0, degrees=True).as_matrix() @ np.asarray(direction)
    return _ras_affine(turned, origin=np.asarray(ORIGIN_LPS) + (12.0, -7.0, 4.0))


@pytest.mark.parametrize("sform_code", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("qform_code", [0, 1, 2, 3, 4])
def test_every_sform_and_qform_code_chooses_the_affine_the_nifti_header_prescribes(
    tmp_path, sform_code, qform_code
):
    """NIfTI-1's nifti1.h: method 3 (sform) when sform_code > 0, else method 2 (qform) when
    qform_code > 0, else method 1: pixdim alone, RAS axes, origin 0."""
    direction = DIRECTIONS["oblique"]
    values = _values_xyz()
    sform, qform = _ras_affine(direction), _qform_affine(direction)
    image = nib.Nifti1Image(values, None)
    image.header.set_xyzt_units("mm")
    image.header.set_zooms(SPACING)
    image.set_sform(sform, code=sform_code)
    image.set_qform(qform, code=qform_code)
    path = tmp_path / "codes.nii"
    nib.save(image, path)
    ijk = _chosen_voxels()
    if sform_code > 0:
        expected = _truth_lps(direction, ijk)
    elif qform_code > 0:
        expected = (ijk @ qform[:3, :3].T + qform[:3, 3]) @ RAS_TO_LPS.T
    else:
        expected = (ijk * SPACING) @ RAS_TO_LPS.T
    read = _read(path)
    _assert_same_voxels(read, expected, values)
    if sform_code or qform_code:  # nibabel's own choice on the file it wrote (without either it
        # falls back to ANALYZE's centred, x-mirrored grid, not NIfTI's method 1)
        loaded = nib.load(path)
        np.testing.assert_allclose(
            nib.affines.apply_affine(loaded.header.get_best_affine(), ijk) @ RAS_TO_LPS.T, expected, atol=1e-4
        )
    if sform_code == 1 or (sform_code == 0 and qform_code > 0):  # where ITK follows the same rule
        np.testing.assert_allclose(_sitk_lps(sitk.ReadImage(str(path)), ijk), expected, atol=1e-3)


@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_spinevtk_nifti_is_the_same_grid_for_nibabel_and_simpleitk(tmp_path, direction):
    path = sv.write_image(_spinevtk_image(DIRECTIONS[direction]), tmp_path / "spinevtk.nii.gz")
    ijk = _chosen_voxels()
    expected = _truth_lps(DIRECTIONS[direction], ijk)
    loaded = nib.load(path)
    assert loaded.header.get_xyzt_units()[0] == "mm"
    assert int(loaded.header["sform_code"]) == 1 and int(loaded.header["qform_code"]) == 1
    for affine in (loaded.get_sform(), loaded.get_qform()):
        np.testing.assert_allclose(nib.affines.apply_affine(affine, ijk) @ RAS_TO_LPS.T, expected, atol=1e-4)
    data = np.asarray(loaded.dataobj)
    for p in ijk.astype(int):
        assert data[tuple(p)] == _values_xyz()[tuple(p)]
    reference = sitk.ReadImage(str(path))
    np.testing.assert_allclose(_sitk_lps(reference, ijk), expected, atol=1e-3)
    np.testing.assert_array_equal(sitk.GetArrayFromImage(reference).transpose(2, 1, 0), _values_xyz())


# NRRD ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("space", list(NRRD_SPACE_SIGNS))
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_pynrrd_files_in_every_space_read_in_lps(tmp_path, space, direction):
    """The file's space directions and origin are in its own frame; spinevtk's LPS is the frame
    change applied to them (checked against SimpleITK's reading of the same file)."""
    values = _values_xyz()
    signs = np.asarray(NRRD_SPACE_SIGNS[space], float)
    lps_columns = np.asarray(DIRECTIONS[direction]) * np.asarray(SPACING)
    header = {
        "space": _SHORT_SPACES.get(space, space),
        "space directions": (signs[:, None] * lps_columns).T,  # one row per axis, in the file's frame
        "space origin": signs * np.asarray(ORIGIN_LPS),
        "kinds": ["domain"] * 3,
    }
    path = tmp_path / "pynrrd.nrrd"
    nrrd.write(str(path), values, header, index_order="F")
    if space in _SHORT_SPACES:
        raw = path.read_bytes().replace(f"space: {_SHORT_SPACES[space]}".encode(), f"space: {space}".encode())
        path.write_bytes(raw)
        assert nrrd.read_header(str(path))["space"] == space
    expected = _truth_lps(DIRECTIONS[direction], _chosen_voxels())
    _assert_same_voxels(_read(path), expected, values)
    np.testing.assert_allclose(
        _sitk_lps(sitk.ReadImage(str(path)), _chosen_voxels()), expected, atol=TOLERANCE_MM
    )


def test_a_single_slice_nrrd_in_3d_space_reads_on_its_plane(tmp_path):
    """Two axes in a 3-D space (2 rows of 3 in space directions): the slice keeps its place and
    its in-plane axes; the third axis is their normal."""
    direction = DIRECTIONS["oblique"]
    values = _values_xyz()[:, :, 0]
    header = {
        "space": "right-anterior-superior",
        "space directions": (RAS_TO_LPS @ direction[:, :2] * np.asarray(SPACING[:2])).T,
        "space origin": RAS_TO_LPS @ np.asarray(ORIGIN_LPS),
        "kinds": ["domain"] * 2,
    }
    path = tmp_path / "slice.nrrd"
    nrrd.write(str(path), values, header, index_order="F")
    read = _read(path)
    ijk = np.array([[0, 0, 0], [6, 0, 0], [0, 5, 0], [3, 2, 0]], float)
    np.testing.assert_allclose(_spinevtk_lps(read, ijk), _truth_lps(direction, ijk), atol=TOLERANCE_MM)
    np.testing.assert_allclose(np.asarray(read.direction_matrix)[:, 2], direction[:, 2], atol=1e-6)
    assert _spinevtk_value(read, (3, 2, 0)) == values[3, 2]


@pytest.mark.parametrize("extension", [".nrrd", ".nhdr"])
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_spinevtk_nrrd_is_the_same_grid_for_pynrrd_and_simpleitk(tmp_path, extension, direction):
    path = sv.write_image(_spinevtk_image(DIRECTIONS[direction]), tmp_path / f"spinevtk{extension}")
    ijk = _chosen_voxels()
    expected = _truth_lps(DIRECTIONS[direction], ijk)
    data, header = nrrd.read(str(path), index_order="F")
    assert header["space"] == "left-posterior-superior"
    world = np.asarray(header["space origin"]) + ijk @ np.asarray(header["space directions"])
    np.testing.assert_allclose(world, expected, atol=TOLERANCE_MM)
    for p in ijk.astype(int):
        assert data[tuple(p)] == _values_xyz()[tuple(p)]
    reference = sitk.ReadImage(str(path))
    np.testing.assert_allclose(_sitk_lps(reference, ijk), expected, atol=TOLERANCE_MM)
    np.testing.assert_array_equal(sitk.GetArrayFromImage(reference).transpose(2, 1, 0), _values_xyz())


# MetaImage -------------------------------------------------------------------------------------


def _sitk_image(direction) -> sitk.Image:
    image = sitk.GetImageFromArray(_values_xyz().transpose(2, 1, 0))  # sitk arrays are [k, j, i]
    image.SetSpacing(SPACING)
    image.SetOrigin(ORIGIN_LPS)
    image.SetDirection(np.asarray(direction, float).ravel().tolist())
    return image


@pytest.mark.parametrize("extension", [".mha", ".mhd"])
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_simpleitk_metaimage_reads_on_its_grid(tmp_path, extension, direction):
    path = tmp_path / f"sitk{extension}"
    sitk.WriteImage(_sitk_image(DIRECTIONS[direction]), str(path), useCompression=extension == ".mha")
    expected = _truth_lps(DIRECTIONS[direction], _chosen_voxels())
    _assert_same_voxels(_read(path), expected, _values_xyz())


@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_spinevtk_metaimage_is_the_same_grid_for_simpleitk(tmp_path, direction):
    path = sv.write_image(_spinevtk_image(DIRECTIONS[direction]), tmp_path / "spinevtk.mha")
    reference = sitk.ReadImage(str(path))
    expected = _truth_lps(DIRECTIONS[direction], _chosen_voxels())
    np.testing.assert_allclose(_sitk_lps(reference, _chosen_voxels()), expected, atol=TOLERANCE_MM)
    np.testing.assert_array_equal(sitk.GetArrayFromImage(reference).transpose(2, 1, 0), _values_xyz())


def _signed_permutations():
    """The 48 axis-aligned directions: every AnatomicalOrientation a MetaImage can have."""
    out = []
    for order in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        for signs in np.ndindex(2, 2, 2):
            matrix = np.zeros((3, 3))
            for axis, (row, sign) in enumerate(zip(order, signs)):
                matrix[row, axis] = -1.0 if sign else 1.0
            out.append(matrix)
    return out


def _header_field(path, key) -> str:
    text = path.read_bytes().split(b"ElementDataFile")[0].decode("latin-1")
    return re.search(rf"^{key} = (.*)$", text, re.M).group(1).strip()


def test_every_anatomical_orientation_spinevtk_writes_is_the_one_itk_writes(tmp_path):
    for number, direction in enumerate(_signed_permutations()):
        ours = sv.write_image(_spinevtk_image(direction), tmp_path / f"spinevtk{number}.mha")
        theirs = tmp_path / f"sitk{number}.mha"
        sitk.WriteImage(_sitk_image(direction), str(theirs))
        assert _header_field(ours, "AnatomicalOrientation") == _header_field(
            theirs, "AnatomicalOrientation"
        ), direction
        np.testing.assert_allclose(
            _sitk_lps(sitk.ReadImage(str(ours)), _chosen_voxels()),
            _truth_lps(direction, _chosen_voxels()),
            atol=TOLERANCE_MM,
        )


@pytest.mark.parametrize("orientation", ["RAI", "LPS", "RAS", "LPI", "ASL", "SPR", "IRP"])
def test_anatomical_orientation_is_informational_as_in_itk(tmp_path, orientation):
    """TransformMatrix places the grid; an AnatomicalOrientation that disagrees with it changes
    nothing, for spinevtk as for SimpleITK."""
    path = tmp_path / "sitk.mha"
    sitk.WriteImage(_sitk_image(DIRECTIONS["oblique"]), str(path), useCompression=False)
    raw = path.read_bytes()
    raw = re.sub(rb"AnatomicalOrientation = \w+", b"AnatomicalOrientation = " + orientation.encode(), raw)
    path.write_bytes(raw)
    expected = _truth_lps(DIRECTIONS["oblique"], _chosen_voxels())
    read = _read(path)
    _assert_same_voxels(read, expected, _values_xyz())
    assert sv.get_metadata(read)["AnatomicalOrientation"] == orientation
    np.testing.assert_allclose(
        _sitk_lps(sitk.ReadImage(str(path)), _chosen_voxels()), expected, atol=TOLERANCE_MM
    )


# DICOM SEG -------------------------------------------------------------------------------------

SEG_ORIENTATIONS = {  # LPS columns: row (i), column (j), slice normal (k = i x j, as DICOM stacks them)
    "sagittal": DIRECTIONS["sagittal"],
    "coronal": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "oblique": ROTATION,
}


@pytest.mark.parametrize("orientation", list(SEG_ORIENTATIONS))
def test_dicom_seg_frames_lie_where_the_mask_voxels_are(tmp_path, orientation):
    """Non-square pixels (0.7 x 0.9 mm) on non-axial slices: highdicom's reading of the SEG
    spinevtk wrote puts every segmented voxel where it is in the mask, in LPS mm."""
    direction = SEG_ORIENTATIONS[orientation]
    nx, ny, nz = 12, 9, 6
    ct = pv.ImageData(dimensions=(nx, ny, nz), spacing=SPACING, origin=ORIGIN_LPS, direction_matrix=direction)
    ct.point_data["HU"] = np.full(nx * ny * nz, 40.0, np.float32)
    ct.set_active_scalars("HU")
    folder = tmp_path / "source"
    sv.data.write_dicom_series(ct, folder)
    read = sv.read_dicom(folder, progress=False)
    np.testing.assert_allclose(read.spacing, SPACING, atol=1e-6)
    np.testing.assert_allclose(read.direction_matrix, direction, atol=1e-6)
    labels = np.zeros((nz, ny, nx), np.uint8)
    labels[1, 2, 3] = labels[4, 7, 10] = labels[2, 0, 11] = 1  # three voxels, asymmetric
    labels[3, 5, 1] = 2
    mask = read.copy(deep=False)
    mask.point_data.clear()
    mask.point_data["mask"] = labels.reshape(-1)
    mask.set_active_scalars("mask")
    path = sv.io.dicom_seg.write_dicom_seg(mask, tmp_path / "seg.dcm", source=folder)
    seg = hd.seg.segread(path)
    spacing = seg.SharedFunctionalGroupsSequence[0].PixelMeasuresSequence[0].PixelSpacing
    np.testing.assert_allclose(
        [float(v) for v in spacing], (SPACING[1], SPACING[0]), atol=1e-6
    )  # row, column
    found = {}
    for number, frame in enumerate(seg.PerFrameFunctionalGroupsSequence):
        segment = int(frame.SegmentIdentificationSequence[0].ReferencedSegmentNumber)
        position = np.array([float(v) for v in frame.PlanePositionSequence[0].ImagePositionPatient])
        pixels = seg.pixel_array[number] if seg.pixel_array.ndim == 3 else seg.pixel_array
        for row, column in zip(*np.nonzero(pixels)):
            world = position + column * SPACING[0] * direction[:, 0] + row * SPACING[1] * direction[:, 1]
            found.setdefault(segment, []).append(world)
    orientation_seg = (
        seg.SharedFunctionalGroupsSequence[0].PlaneOrientationSequence[0].ImageOrientationPatient
    )
    np.testing.assert_allclose(
        [float(v) for v in orientation_seg], np.r_[direction[:, 0], direction[:, 1]], atol=1e-6
    )
    # the mask must lie on the source slices to 0.01 mm: a grid 0.05 mm off along the normal has none
    shifted = mask.copy()
    shifted.origin = np.asarray(mask.origin) + 0.05 * direction[:, 2]
    with pytest.raises(sv.FormatError, match="no source slice at the mask's slice 0"):
        sv.io.dicom_seg.write_dicom_seg(shifted, tmp_path / "shifted.dcm", source=folder)
    nudged = mask.copy()
    nudged.origin = np.asarray(mask.origin) + 0.005 * direction[:, 2]  # header rounding: accepted
    sv.io.dicom_seg.write_dicom_seg(nudged, tmp_path / "nudged.dcm", source=folder)
    for label in (1, 2):
        k, j, i = np.nonzero(labels == label)
        expected = _truth_lps(direction, np.column_stack([i, j, k]))
        got = np.array(found[label])
        assert len(got) == len(expected)
        for point in expected:
            assert np.min(np.linalg.norm(got - point, axis=1)) < TOLERANCE_MM, point


def test_a_files_frame_warnings_point_at_the_callers_line(tmp_path):
    """A NRRD without a space and a NIfTI without sform or qform are read with a warning, and the
    warning names the line that called read_image (not a line inside spinevtk)."""
    nrrd.write(str(tmp_path / "nospace.nrrd"), _values_xyz())
    image = nib.Nifti1Image(_values_xyz(), None)
    image.set_sform(None, code=0)
    image.set_qform(None, code=0)
    nib.save(image, tmp_path / "nocodes.nii")
    for name, says in (("nospace.nrrd", "axes taken as LPS"), ("nocodes.nii", "no sform or qform")):
        with pytest.warns(sv.SpinevtkWarning, match=says) as caught:
            sv.read_image(tmp_path / name)
        assert {w.filename for w in caught} == {__file__}, name
