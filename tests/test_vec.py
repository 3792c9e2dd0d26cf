"""raytrace.vec against independent NumPy formulas, on random inputs and broadcast shapes."""

import numpy as np
import pytest

from raytrace import vec

RNG_SEED = 1234

# (shape of a, shape of b, shape of the broadcast result without the last axis)
SHAPES = [
    ((3,), (3,), ()),
    ((7, 3), (7, 3), (7,)),
    ((7, 3), (3,), (7,)),
    ((3,), (2, 5, 3), (2, 5)),
    ((4, 1, 3), (5, 3), (4, 5)),
    ((2, 1, 6, 3), (1, 4, 1, 3), (2, 4, 6)),
]


def _pair(shape_a, shape_b, seed=RNG_SEED):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=shape_a).astype(np.float32) * 3
    b = rng.normal(size=shape_b).astype(np.float32) * 3
    return a, b


@pytest.mark.parametrize("shape_a, shape_b, out", SHAPES)
def test_dot_matches_numpy(shape_a, shape_b, out):
    a, b = _pair(shape_a, shape_b)
    expected = np.einsum("...i,...i->...", a.astype(np.float64), b.astype(np.float64))
    got = np.asarray(vec.dot(a, b))
    assert got.shape == out
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("shape_a, shape_b, out", SHAPES)
def test_cross_matches_numpy(shape_a, shape_b, out):
    a, b = _pair(shape_a, shape_b, seed=RNG_SEED + 1)
    expected = np.cross(a.astype(np.float64), b.astype(np.float64))
    got = np.asarray(vec.cross(a, b))
    assert got.shape == (*out, 3)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


def test_cross_is_right_handed_and_antisymmetric():
    x, y, z = np.eye(3, dtype=np.float32)
    np.testing.assert_array_equal(np.asarray(vec.cross(x, y)), z)
    np.testing.assert_array_equal(np.asarray(vec.cross(y, z)), x)
    np.testing.assert_array_equal(np.asarray(vec.cross(z, x)), y)
    a, b = _pair((50, 3), (50, 3), seed=7)
    np.testing.assert_allclose(np.asarray(vec.cross(a, b)), -np.asarray(vec.cross(b, a)), atol=1e-6)
    # perpendicular to both inputs
    c = np.asarray(vec.cross(a, b), np.float64)
    np.testing.assert_allclose(np.sum(c * a, -1), 0, atol=1e-4)
    np.testing.assert_allclose(np.sum(c * b, -1), 0, atol=1e-4)


@pytest.mark.parametrize("shape", [(3,), (9, 3), (2, 4, 3)])
def test_length_squared_and_length_match_numpy(shape):
    a, _ = _pair(shape, (3,), seed=11)
    a64 = a.astype(np.float64)
    np.testing.assert_allclose(np.asarray(vec.length_squared(a)), np.sum(a64**2, -1), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(vec.length(a)), np.linalg.norm(a64, axis=-1), rtol=1e-5)
    assert np.asarray(vec.length_squared(a)).shape == shape[:-1]


@pytest.mark.parametrize("shape", [(3,), (9, 3), (2, 4, 3)])
def test_unit_matches_numpy(shape):
    a, _ = _pair(shape, (3,), seed=12)
    a64 = a.astype(np.float64)
    expected = a64 / np.linalg.norm(a64, axis=-1, keepdims=True)
    got = np.asarray(vec.unit(a))
    assert got.shape == shape
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, rtol=1e-6)


def test_unit_of_scaled_vectors_is_scale_free():
    a, _ = _pair((20, 3), (3,), seed=13)
    scales = np.float32([1e-3, 0.5, 7.0, 1e3])[:, None, None]
    got = np.asarray(vec.unit(a[None] * scales))
    np.testing.assert_allclose(got, np.broadcast_to(got[1], got.shape), rtol=1e-5, atol=1e-6)


def test_near_zero_matches_numpy_around_the_threshold():
    rng = np.random.default_rng(21)
    # components with magnitudes spread over 1e-10 .. 1e-6, both signs, so about half of the
    # vectors are near zero and half are not; no component is within 1 % of the threshold.
    mags = 10.0 ** rng.uniform(-10, -6, size=(4000, 3))
    mags = mags[np.all(np.abs(mags / 1e-8 - 1) > 0.01, axis=-1)]
    a = (mags * rng.choice([-1.0, 1.0], size=mags.shape)).astype(np.float32)
    expected = np.all(np.abs(a) < 1e-8, axis=-1)
    got = np.asarray(vec.near_zero(a))
    assert got.shape == a.shape[:-1]
    assert 0.05 < expected.mean() < 0.95  # the sample exercises both answers
    np.testing.assert_array_equal(got, expected)
    # a custom eps moves the threshold
    expected_big = np.all(np.abs(a) < 1e-7, axis=-1)
    np.testing.assert_array_equal(np.asarray(vec.near_zero(a, 1e-7)), expected_big)
    assert (expected_big != expected).any()


def test_near_zero_needs_every_component_small():
    assert bool(vec.near_zero(np.float32([0.0, 0.0, 0.0])))
    assert bool(vec.near_zero(np.float32([-9e-9, 9e-9, 0.0])))
    assert not bool(vec.near_zero(np.float32([0.0, 0.0, 2e-8])))
    assert not bool(vec.near_zero(np.float32([-2e-8, 0.0, 0.0])))
    assert not bool(vec.near_zero(np.float32([1.0, 0.0, 0.0])))
