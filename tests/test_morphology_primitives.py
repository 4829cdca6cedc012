"""The segmentation's fast morphology primitives give scipy's results exactly, on random arrays
(they replace scipy calls in the spine method and the levels for speed only)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from spinevtk.segment.morphology import _cross_dilate, _cross_erode
from spinevtk.segment.spine.column import _disk, _disk_filter


@pytest.mark.parametrize("radius", [0.4, 1.0, 2.0, 2.6, 3.0, 4.0, 5.0])
@pytest.mark.parametrize("density", [0.1, 0.5, 0.9])
def test_disk_filter_is_scipys_binary_dilation_and_erosion(radius, density):
    rng = np.random.default_rng(int(radius * 10) + int(density * 100))
    mask = rng.random((3, 21, 24)) < density
    disk = _disk(radius)
    assert np.array_equal(_disk_filter(mask, radius), ndimage.binary_dilation(mask, disk))
    assert np.array_equal(_disk_filter(mask, radius, grow=False), ndimage.binary_erosion(mask, disk))
    # the opening and closing the vessels and the sacrum's marrow are built from
    opened = _disk_filter(_disk_filter(mask, radius, grow=False), radius)
    assert np.array_equal(opened, ndimage.binary_opening(mask, disk))


@pytest.mark.parametrize("radius", [1.0, 2.0, 4.0])
def test_disk_filter_is_scipys_grey_dilation(radius):
    rng = np.random.default_rng(7)
    labels = rng.integers(0, 9, (2, 19, 17)).astype(np.int32)
    expected = ndimage.grey_dilation(labels, footprint=_disk(radius), mode="reflect")
    assert np.array_equal(_disk_filter(labels, radius, mode="reflect"), expected)


@pytest.mark.parametrize("axes", [(0, 1, 2), (1, 2), (0,)])
@pytest.mark.parametrize("border_value", [0, 1])
def test_cross_erosion_and_dilation_are_scipys(axes, border_value):
    rng = np.random.default_rng(len(axes) + 10 * border_value)
    mask = rng.random((6, 9, 11)) < 0.6
    cross = np.zeros((3, 3, 3), bool)
    cross[1, 1, 1] = True
    for axis in axes:
        index = [1, 1, 1]
        for offset in (0, 2):
            index[axis] = offset
            cross[tuple(index)] = True
    eroded = ndimage.binary_erosion(mask, cross, border_value=border_value)
    assert np.array_equal(_cross_erode(mask, axes, border_value=border_value), eroded)
    assert np.array_equal(_cross_dilate(mask, axes), ndimage.binary_dilation(mask, cross))
