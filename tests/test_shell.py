"""The slice-based binary shell against a direct definition, its storage, projection and stats."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from spinevtk.data import spine_phantom
from spinevtk.errors import ParameterError
from spinevtk.segment import segment_spine
from spinevtk.shell import BinaryShell, binary_shell


# --------------------------------------------------------------------------------------------
# The definitions, voxel by voxel
# --------------------------------------------------------------------------------------------
def inside(mask, z, y, x):
    """The mask value, with every voxel beyond the volume outside."""
    nz, ny, nx = mask.shape
    return 0 <= z < nz and 0 <= y < ny and 0 <= x < nx and bool(mask[z, y, x])


def direct_shell(mask, kind):
    out = np.zeros(mask.shape, bool)
    for z, y, x in np.ndindex(*mask.shape):
        if not mask[z, y, x]:
            continue
        if kind == "paper":  # eq. (6): S(x, y, z) = 1 and S(x, y, z - 1) = 0
            out[z, y, x] = not inside(mask, z - 1, y, x)
        else:
            out[z, y, x] = any(
                not inside(mask, z + dz, y + dy, x + dx)
                for dz, dy, dx in ((-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1))
            )
    return out


SHAPES = st.tuples(st.integers(1, 6), st.integers(1, 7), st.integers(1, 7))


def masks():
    """Random masks, and the special ones: empty, full, one voxel, touching every border."""
    random = arrays(bool, SHAPES, elements=st.booleans())
    empty = SHAPES.map(lambda s: np.zeros(s, bool))
    full = SHAPES.map(lambda s: np.ones(s, bool))

    def one(shape, data):
        m = np.zeros(shape, bool)
        m[tuple(data.draw(st.integers(0, n - 1)) for n in shape)] = True
        return m

    single = st.builds(one, SHAPES, st.data())
    frame = SHAPES.map(_borders)
    return st.one_of(random, empty, full, single, frame)


def _borders(shape):
    m = np.zeros(shape, bool)
    m[0], m[-1], m[:, 0], m[:, -1], m[:, :, 0], m[:, :, -1] = (True,) * 6
    return m


@settings(max_examples=150, deadline=None)
@given(masks(), st.sampled_from(["paper", "surface"]))
def test_shell_matches_direct_definition(mask, kind):
    shell = binary_shell(mask, kind=kind)
    expected = direct_shell(mask, kind)
    np.testing.assert_array_equal(shell.to_mask(), expected)
    assert len(shell.slices) == mask.shape[0]
    for z in range(mask.shape[0]):
        ys, xs = np.nonzero(expected[z])
        np.testing.assert_array_equal(shell.slices[z], np.column_stack([xs, ys]))
    assert shell.stats == (expected.sum(), mask.sum(), mask.size)
    assert not (shell.to_mask() & ~mask).any()


def test_storage_is_offsets_and_int16_pairs():
    mask = np.zeros((3, 4, 5), bool)
    mask[1, 2, 3] = mask[1, 0, 4] = mask[2, 1, 1] = True
    shell = binary_shell(mask)
    assert shell.slices.xy.dtype == np.int16 and shell.slices.xy.shape == (3, 2)
    np.testing.assert_array_equal(shell.slices.offsets, [0, 0, 2, 3])
    np.testing.assert_array_equal(shell.slices[1], [[4, 0], [3, 2]])  # raster order: y, then x
    np.testing.assert_array_equal(shell.slices[-1], [[1, 1]])
    assert shell.slices[0].shape == (0, 2)
    np.testing.assert_array_equal(shell.slices.counts, [0, 2, 1])
    assert shell.slices.nbytes == 4 * 8 + 3 * 2 * 2
    with pytest.raises(IndexError):
        shell.slices[3]


def test_z0_is_all_shell_in_paper_kind():
    """z = -1 counts as outside: the whole first slice of the mask is in the paper's shell."""
    mask = np.ones((4, 3, 3), bool)
    shell = binary_shell(mask, kind="paper")
    np.testing.assert_array_equal(shell.slices.counts, [9, 0, 0, 0])
    assert binary_shell(mask, kind="surface").stats.shell_voxels == 4 * 9 - 2 * 1  # all but the core


def test_cube_counts():
    cube = np.zeros((7, 7, 7), bool)
    cube[1:6, 1:6, 1:6] = True
    assert binary_shell(cube, "paper").stats == (25, 125, 343)
    assert binary_shell(cube, "surface").stats == (125 - 27, 125, 343)


@pytest.mark.parametrize("kind", ["paper", "surface"])
def test_image_and_uint8_input(kind):
    mask = np.zeros((5, 6, 7), np.uint8)
    mask[1:4, 2:5, 1:6] = 7  # any nonzero value is inside
    img = pv.ImageData(dimensions=(7, 6, 5), spacing=(0.5, 0.7, 2.0), origin=(1, 2, 3))
    img.point_data["anything"] = mask.reshape(-1)
    from_image, from_array = binary_shell(img, kind), binary_shell(mask, kind)
    np.testing.assert_array_equal(from_image.to_mask(), from_array.to_mask())
    assert from_image.spacing == (0.5, 0.7, 2.0) and from_image.origin == (1.0, 2.0, 3.0)
    out = from_image.to_image()
    assert out.dimensions == img.dimensions and out.bounds == img.bounds
    np.testing.assert_array_equal(np.asarray(out.point_data["shell"]).reshape(5, 6, 7), from_array.to_mask())


def test_points_in_world_coordinates():
    mask = np.zeros((3, 3, 3), bool)
    mask[2, 1, 0] = True
    direction = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    img = pv.ImageData(
        dimensions=(3, 3, 3), spacing=(1, 2, 3), origin=(10, 20, 30), direction_matrix=direction
    )
    img.point_data["m"] = mask.reshape(-1).astype(np.uint8)
    shell = binary_shell(img)
    np.testing.assert_array_equal(shell.voxels(), [[0, 1, 2]])
    np.testing.assert_allclose(shell.points(), [[10 - 2, 20 + 0, 30 + 6]])


# --------------------------------------------------------------------------------------------
# Projection (eq. 7)
# --------------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(
    arrays(bool, st.tuples(st.integers(1, 5), st.integers(1, 6), st.integers(1, 6)), elements=st.booleans()),
    st.sampled_from(["paper", "surface"]),
)
def test_axis_projections_are_sums_of_slices(mask, kind):
    shell = binary_shell(mask, kind)
    s = shell.to_mask()
    np.testing.assert_array_equal(shell.projection("z").image, s.sum(axis=0))  # eq. (7): sum over z
    np.testing.assert_array_equal(shell.projection("-z").image, s.sum(axis=0))
    np.testing.assert_array_equal(shell.projection("y").image, s.sum(axis=1))
    np.testing.assert_array_equal(shell.projection("x").image, s.sum(axis=2))


def test_world_projection():
    mask = np.zeros((4, 6, 8), bool)
    mask[1:3, 2:5, 3:7] = True
    shell = binary_shell(mask, "surface")
    along_z = shell.projection((0, 0, 1))
    assert along_z.image.sum() == shell.stats.shell_voxels
    np.testing.assert_array_equal(along_z.image, shell.projection("z").image)
    np.testing.assert_allclose(along_z.u, [1, 0, 0])
    np.testing.assert_allclose(along_z.v, [0, 1, 0])
    oblique = shell.projection((1, 1, 1), pixel=0.5)
    assert oblique.image.sum() == shell.stats.shell_voxels
    assert oblique.spacing == (0.5, 0.5)
    assert abs(oblique.u @ np.ones(3)) < 1e-12 and abs(oblique.v @ np.ones(3)) < 1e-12


@pytest.mark.parametrize("direction", ["w", "xy", (0, 0, 0), (1, np.nan, 0), (1, 2)])
def test_bad_projection_direction(direction):
    with pytest.raises(ParameterError, match="direction"):
        binary_shell(np.ones((2, 2, 2), bool)).projection(direction)


# --------------------------------------------------------------------------------------------
# Errors and the data reduction on a segmentation
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "mask, kind",
    [
        (np.ones((3, 3), bool), "paper"),
        (np.ones((0, 3, 3), bool), "paper"),
        (np.array([["a"]] * 3, dtype=object).reshape(3, 1, 1), "paper"),
        (np.ones((3, 3, 3), bool), "outline"),
    ],
)
def test_bad_input(mask, kind):
    with pytest.raises(ParameterError):
        binary_shell(mask, kind)


def test_reduction_on_the_phantom_spine():
    img, _ = spine_phantom((20, 256, 256), spacing=(1.5, 1.5, 3.0))
    seg = segment_spine(img, "bone")
    for kind in ("paper", "surface"):
        shell = binary_shell(seg.mask, kind)
        assert isinstance(shell, BinaryShell)
        s = shell.stats
        assert 0 < s.shell_voxels < s.mask_voxels < s.total_voxels
        assert s.mask_voxels == seg.voxels
        assert s.of_mask < 1 and s.of_volume < 0.01
        assert shell.slices.nbytes < s.total_voxels  # smaller than a uint8 volume
    paper, surface = binary_shell(seg.mask, "paper"), binary_shell(seg.mask, "surface")
    assert not (paper.to_mask() & ~surface.to_mask()).any()  # the lower faces are part of the surface
