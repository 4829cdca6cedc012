"""normalize: paper eq. (2), exact on integers, safe on constant, NaN and infinite input."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import spinevtk as sv


def _reference(values, low, high):
    """Eq. (2) rounded half to even. The product (v - low) * 255 comes first: exact for integers,
    so an exact half stays one (dividing first rounds 1/6 before the * 255 that makes it 42.5)."""
    return np.rint(np.clip((values.astype(np.float64) - low) * 255 / (high - low), 0, 255)).astype(np.uint8)


def test_equation_2_endpoints_and_rounding():
    values = np.array([-1000, -500, 0, 1000, 3000], dtype=np.int16)
    np.testing.assert_array_equal(sv.normalize(values), [0, 32, 64, 128, 255])


@settings(max_examples=60, deadline=None)
@given(arrays(np.int16, st.integers(1, 200)))
def test_int16_lookup_equals_the_formula(values):
    low, high = float(values.min()), float(values.max())
    expected = np.zeros(values.shape, np.uint8) if high == low else _reference(values, low, high)
    np.testing.assert_array_equal(sv.normalize(values), expected)


def test_window_clips():
    values = np.array([-2000, -1000, 500, 2000, 9000], dtype=np.float32)
    np.testing.assert_array_equal(sv.normalize(values, vmin=-1000, vmax=2000), [0, 0, 128, 255, 255])


def test_constant_nan_and_infinite_values():
    np.testing.assert_array_equal(sv.normalize(np.full(5, 42.0)), np.zeros(5, np.uint8))
    np.testing.assert_array_equal(sv.normalize(np.full(5, -7, dtype=np.int16)), np.zeros(5, np.uint8))
    values = np.array([np.nan, 0.0, 10.0, np.inf, -np.inf])
    np.testing.assert_array_equal(sv.normalize(values), [0, 0, 255, 255, 0])
    np.testing.assert_array_equal(sv.normalize(np.array([np.nan, np.nan])), [0, 0])
    with pytest.raises(sv.ParameterError, match="vmax"):
        sv.normalize(values, vmin=0, vmax=np.inf)


def test_image_keeps_geometry_and_is_not_modified():
    image = pv.ImageData(dimensions=(4, 3, 2), spacing=(0.5, 0.7, 2.0), origin=(1, 2, 3))
    image.direction_matrix = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])
    image.point_data["HU"] = np.arange(24, dtype=np.int16) * 100 - 1000
    before = image.point_data["HU"].copy()
    result = sv.normalize(image)
    assert result.dimensions == image.dimensions and result.spacing == image.spacing
    np.testing.assert_array_equal(result.direction_matrix, image.direction_matrix)
    assert result.active_scalars_name == "normalized" and result.active_scalars.dtype == np.uint8
    np.testing.assert_array_equal(result.active_scalars, _reference(before, -1000, 1300))
    np.testing.assert_array_equal(image.point_data["HU"], before)


def test_an_exact_half_rounds_to_even_on_both_paths():
    """(-6227 + 11111) / (18193 + 11111) * 255 is exactly 42.5: 42, on the table and the float path
    alike (found by hypothesis in a fresh clone)."""
    values = np.array([-6227, -11111, 18193], dtype=np.int16)
    np.testing.assert_array_equal(sv.normalize(values), [42, 0, 255])
    np.testing.assert_array_equal(sv.normalize(values.astype(np.float64)), [42, 0, 255])
