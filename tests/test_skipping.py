"""Empty-space skipping stated directly, by brute force over small volumes: the brick ranges and
the brick codes' promise (a ray that leaps passes no cell the transfer function can show).

Sharp steps and single voxels under a band-pass transfer function: no voxel value is visible, only
the trilinear cells between them, so every voxel of every cell counts (smoothed volumes always
have some voxel inside the band, and hide a brick that forgets the next voxel layer)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from spinevtk.render.brick_leaping import brick_codes
from spinevtk.render.skipping import IN_MASK_VALUE, MASK_SKIP_VALUE, BrickRanges, level_codes, mask_codes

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


def _leap_violations(codes, visible, brick):
    """Bricks whose code D >= 1 promises more than the volume keeps.

    The shader leaps a ray within the cube of bricks at most D - 1 from the sample's brick (open
    at the volume's edges, where the last brick holds every cell up to the edge): every sample it
    passes lies in a cell whose lower corner is in that cube, and none of those cells may show."""
    bad = []
    grid = codes.shape
    for b in zip(*np.nonzero(codes >= 1)):
        d = int(codes[b])
        box = []
        for i, g, n in zip(b, grid, visible.shape):
            first, last = max(i - (d - 1), 0), min(i + (d - 1), g - 1)
            box.append(slice(first * brick, n if last == g - 1 else (last + 1) * brick))
        if visible[tuple(box)].any():
            bad.append((b, d))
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
    shape = SHAPE if brick <= 3 else tuple(n + 5 * (brick - 2) for n in SHAPE)  # room for 5 bricks
    cases = {}
    for axis in range(3):
        n = shape[axis]
        for at in (
            4 * brick,
            4 * brick + 1,
            4 * brick - 1,
            1,
            n - 1,
        ):  # on a brick boundary, beside it, at the ends
            cases[f"step-{'zyx'[axis]}-{at}"] = _step(shape, axis, at)
            cases[f"step-{'zyx'[axis]}-{at}-rising"] = _step(shape, axis, at, below=LOW, above=HIGH)
    b = brick
    cases["points"] = _points(
        shape,
        [
            (4 * b, 3 * b, 5 * b),
            (2 * b - 1, 7, 3 * b - 1),
            (0, 0, 0),
            (shape[0] - 1, shape[1] - 1, shape[2] - 1),
            (1, shape[1] - 1, 2 * b),
        ],
    )
    cases["one-point"] = _points(shape, [(3 * b, 2 * b, 3 * b)])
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


@pytest.mark.parametrize("brick", [2, 3, 8])
def test_no_leap_passes_a_cell_that_can_show(brick):
    for name, values in _cases(brick).items():
        ranges = BrickRanges(values, brick)
        codes = brick_codes(ranges.occupied(BAND))
        visible = _visible_cells(values, BAND)
        assert visible.any(), name
        assert _leap_violations(codes, visible, brick) == [], name
        assert (codes >= 1).mean() > 0.3, name  # and it does leap: most of the volume is far from the band


def test_brick_codes_are_the_chessboard_distance_to_the_nearest_occupied_brick():
    """A brick at chessboard distance D (in bricks) from the nearest occupied brick gets D: the
    largest cube around it that holds no occupied brick; occupied bricks get 0."""
    values = _points((48, 48, 48), [(24, 24, 24)])
    ranges = BrickRanges(values, 4)
    occupied = ranges.occupied(BAND)
    assert occupied.sum() == 8  # the voxel is a corner of the cells of 2 x 2 x 2 bricks
    zz, yy, xx = np.indices(occupied.shape)
    distance = np.full(occupied.shape, 10**6)
    for b in zip(*np.nonzero(occupied)):
        distance = np.minimum(distance, np.maximum.reduce([abs(zz - b[0]), abs(yy - b[1]), abs(xx - b[2])]))
    np.testing.assert_array_equal(brick_codes(occupied), distance)
    empty = BrickRanges(np.full((6, 6, 6), LOW, np.int16), 2)
    assert (brick_codes(empty.occupied(BAND)) == 255).all()  # nothing to show: the longest leap


def test_mask_bricks_hold_every_sample_nearest_to_a_masked_voxel():
    """skip="mask" leaps over a brick with no masked voxel: a sample at v in brick k (floor(v)
    in [k B, k B + B - 1]) has its nearest voxel in [k B, k B + B], the next layer included."""
    mask = np.zeros((20, 20, 20), bool)
    mask[8, 3, 15] = True  # on brick boundaries along z (8 = 2 * 4)
    bricks = BrickRanges(np.zeros(mask.shape, np.int16), 4).has_mask(mask)
    assert sorted(zip(*np.nonzero(bricks))) == [(1, 0, 3), (2, 0, 3)]


def test_mask_codes_skip_outside_and_mark_inside():
    keep = np.zeros((4, 4, 4), bool)
    keep[1:3, 1:3, 1:3] = True
    codes = mask_codes(keep=keep)
    assert set(np.unique(codes[keep])) == {0} and set(np.unique(codes[~keep])) == {MASK_SKIP_VALUE}


def _nearest_masked_voxel_stays_outside(codes, keep):
    """A voxel of code c in 2..244 promises: every voxel within c - 1 of it (chessboard) is
    outside the mask (the shader leaps at most c - 1 voxels, so a sample's nearest voxel stays
    within c of the start and, rounding aside, c - 1 of it)."""
    bad = []
    for v in zip(*np.nonzero((codes >= 2) & (codes <= 244))):
        c = int(codes[v])
        box = tuple(slice(max(i - c, 0), i + c + 1) for i in v)
        if keep[box].any():
            bad.append((v, c))
    return bad


@pytest.mark.parametrize("reach", [2, 5, 12])
def test_mask_codes_leap_only_where_the_mask_is_out_of_reach(reach):
    rng = np.random.default_rng(reach)
    keep = np.zeros((23, 30, 27), bool)
    for point in rng.integers(0, (23, 30, 27), (4, 3)):
        keep[tuple(point)] = True
    keep[3:6, 20:25, 2:4] = True
    codes = mask_codes(keep=keep, reach=reach)
    assert (codes[keep] == 0).all() and (codes[~keep] >= MASK_SKIP_VALUE).all()
    assert _nearest_masked_voxel_stays_outside(codes, keep) == []
    zz, yy, xx = np.indices(keep.shape)
    distance = np.full(keep.shape, 10**6)
    for p in zip(*np.nonzero(keep)):
        distance = np.minimum(distance, np.maximum.reduce([abs(zz - p[0]), abs(yy - p[1]), abs(xx - p[2])]))
    expected = np.where(keep, 0, np.clip(distance - 1, MASK_SKIP_VALUE, max(MASK_SKIP_VALUE, reach - 1)))
    np.testing.assert_array_equal(codes, expected)  # and as long as the mask allows, within reach
    marked = mask_codes(mark=keep)
    assert set(np.unique(marked[keep])) == {IN_MASK_VALUE} and set(np.unique(marked[~keep])) == {0}
    levels = np.where(keep, 3, 0).astype(np.uint8)
    both = mask_codes(keep=keep, mark=level_codes(levels))
    assert set(np.unique(both[keep])) == {IN_MASK_VALUE - 1 - 3}
