"""Empty-space skipping stated directly, by brute force over small volumes: the brick ranges and
the leap map's promise (a ray that leaps passes no cell the transfer function can show).

Sharp steps and single voxels under a band-pass transfer function: no voxel value is visible, only
the trilinear cells between them, so every voxel of every cell counts (smoothed volumes always
have some voxel inside the band, and hide a brick that forgets the next voxel layer)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from spinevtk.render.skipping import LEAP_MAX_CODE, BrickRanges

HIGH, LOW = 1000, -1000
BAND = [(-700.0, 700.0)]  # neither HIGH nor LOW is visible; every cell between them is


def _brute_brick_ranges(values, brick):
    """Per brick: min and max over voxels [i*brick, (i+1)*brick] on each axis (inclusive, clipped)."""
    grid = tuple(-(-n // brick) for n in values.shape)
    low, high = np.empty(grid, values.dtype), np.empty(grid, values.dtype)
    for index in itertools.product(*(range(g) for g in grid)):
        block = values[tuple(slice(i * brick, i * brick + brick + 1) for i in index)]
        low[index], high[index] = block.min(), block.max()
    return low, high


def _visible_cells(values, ranges):
    """Per trilinear cell (indexed by its lower corner): may it show, i.e. does the interval of its
    eight corner values meet a visible range."""
    nz, ny, nx = values.shape
    corners = [
        values[dz : nz - 1 + dz, dy : ny - 1 + dy, dx : nx - 1 + dx]
        for dz, dy, dx in itertools.product((0, 1), repeat=3)
    ]
    low, high = np.minimum.reduce(corners), np.maximum.reduce(corners)
    visible = np.zeros(low.shape, bool)
    for a, b in ranges:
        visible |= (high >= a) & (low <= b)
    return visible


def _leap_violations(codes, visible):
    """Voxels whose code c >= 2 promises more than the volume keeps.

    The shader looks the code up at the nearest voxel v (the ray is within half a voxel of it) and
    moves less than c - 1 voxels along every axis: every sample it passes lies in a cell whose
    lower corner is within [v - c, v + c - 1] on each axis, and none of those cells may show."""
    bad = []
    for v in zip(*np.nonzero((codes >= 2) & (codes <= LEAP_MAX_CODE))):
        c = int(codes[v])
        box = tuple(slice(max(i - c, 0), max(i + c, 0)) for i in v)  # lower corners i-c .. i+c-1
        if visible[box].any():
            bad.append((v, c))
    return bad


def _step(shape, axis, at, below=HIGH, above=LOW):
    values = np.full(shape, above, np.int16)
    index = [slice(None)] * 3
    index[axis] = slice(0, at)
    values[tuple(index)] = below
    return values


def _points(shape, points):
    values = np.full(shape, LOW, np.int16)
    for p in points:
        values[p] = HIGH
    return values


SHAPE = (21, 18, 23)  # partial bricks, a different length per axis


def _cases(brick):
    cases = {}
    for axis in range(3):
        n = SHAPE[axis]
        for at in (
            4 * brick,
            4 * brick + 1,
            4 * brick - 1,
            1,
            n - 1,
        ):  # on a brick boundary, beside it, at the ends
            cases[f"step-{'zyx'[axis]}-{at}"] = _step(SHAPE, axis, at)
            cases[f"step-{'zyx'[axis]}-{at}-rising"] = _step(SHAPE, axis, at, below=LOW, above=HIGH)
    b = brick
    cases["points"] = _points(
        SHAPE,
        [
            (4 * b, 3 * b, 5 * b),
            (2 * b - 1, 7, 3 * b - 1),
            (0, 0, 0),
            (SHAPE[0] - 1, SHAPE[1] - 1, SHAPE[2] - 1),
            (1, SHAPE[1] - 1, 2 * b),
        ],
    )
    cases["one-point"] = _points(SHAPE, [(3 * b, 2 * b, 3 * b)])
    return cases


@pytest.mark.parametrize("brick", [2, 3])
def test_brick_ranges_cover_every_cell_whose_lower_corner_lies_in_the_brick(brick):
    rng = np.random.default_rng(brick)
    volumes = [
        rng.integers(-1024, 3071, SHAPE).astype(np.int16),
        rng.normal(0, 1, SHAPE).astype(np.float32),
        *_cases(brick).values(),
        rng.integers(0, 255, (1, 5, brick * 3)).astype(np.uint8),
    ]
    for values in volumes:
        ranges = BrickRanges(values, brick)
        low, high = _brute_brick_ranges(values, brick)
        assert ranges.minimum.dtype == values.dtype
        np.testing.assert_array_equal(ranges.minimum, low)
        np.testing.assert_array_equal(ranges.maximum, high)


@pytest.mark.parametrize("brick", [2, 3])
def test_no_leap_passes_a_cell_that_can_show(brick):
    for name, values in _cases(brick).items():
        ranges = BrickRanges(values, brick)
        occupied = ranges.occupied(BAND)
        codes = ranges.leap_map(occupied)
        refilled = np.full(values.shape, 77, np.uint8)  # the texture's own buffer, after a TF change
        assert ranges.leap_map(occupied, out=refilled) is refilled
        np.testing.assert_array_equal(refilled, codes, err_msg=name)
        visible = _visible_cells(values, BAND)
        assert visible.any(), name
        assert _leap_violations(codes, visible) == [], name
        assert (codes >= 2).mean() > 0.3, name  # and it does leap: most of the volume is far from the band


def test_leap_codes_are_as_long_as_the_bricks_allow():
    """A voxel in a brick at chessboard distance D >= 2 (in bricks) from the nearest occupied
    brick leaps (D - 1) * brick - 1 voxels (code one more); next to an occupied brick it samples."""
    values = _points((24, 24, 24), [(12, 12, 12)])
    ranges = BrickRanges(values, 2)
    occupied = ranges.occupied(BAND)
    assert occupied.sum() == 8  # the voxel is a corner of the cells of 2 x 2 x 2 bricks
    codes = ranges.leap_map(occupied)
    zz, yy, xx = np.indices(occupied.shape)
    distance = np.full(occupied.shape, 10**6)
    for b in zip(*np.nonzero(occupied)):
        distance = np.minimum(distance, np.maximum.reduce([abs(zz - b[0]), abs(yy - b[1]), abs(xx - b[2])]))
    expected = np.where(distance >= 2, (distance - 1) * 2, 0)
    np.testing.assert_array_equal(codes, np.repeat(np.repeat(np.repeat(expected, 2, 0), 2, 1), 2, 2))
    empty = BrickRanges(np.full((6, 6, 6), LOW, np.int16), 2)
    assert (empty.leap_map(empty.occupied(BAND)) == LEAP_MAX_CODE).all()  # nothing to show: the longest leap
