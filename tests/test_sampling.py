"""The samplers are exactly the book's densities: chi-square goodness-of-fit tests on fixed keys,
with thresholds at p = 1e-4 (so a correct sampler essentially never fails, and a fixed key makes
every run identical anyway)."""

import math

import jax
import numpy as np
import pytest
from helpers import P_VALUE, assert_uniform, assert_uniform_2d, chi2_p_value, chi2_uniform

from raytrace.sampling import pixel_jitter, random_in_unit_disk, random_unit_vector

N = 100_000


# --- the statistical machinery itself ---------------------------------------------------------


def chi2_sf_series(x, dof):
    """P(X > x) for chi-square(dof), from the series of the lower incomplete gamma function."""
    s, y = dof / 2, x / 2
    term = total = 1.0 / s
    n = 0
    while term > 1e-17 * total:
        n += 1
        term *= y / (s + n)
        total += term
    return 1.0 - math.exp(s * math.log(y) - y - math.lgamma(s)) * total


@pytest.mark.parametrize("dof", [1, 9, 19, 23, 99])
def test_chi2_p_value_is_the_chi_square_tail(dof):
    assert abs(chi2_p_value(3.841459, 1) - 0.05) < 1e-6  # a table value
    for x in (0.5 * dof, dof, 2.0 * dof + 10):  # against the incomplete-gamma series
        assert abs(chi2_p_value(x, dof) - chi2_sf_series(x, dof)) < 1e-9


def test_chi2_detects_a_wrong_sphere_sampler():
    """Normalised points of a cube (a classic wrong sampler) fail the tests used below."""
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (N, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    assert chi2_p_value(chi2_uniform(p[:, 2], 20, -1, 1), 19) < P_VALUE
    # and r = u instead of sqrt(u) for the disk
    r = rng.uniform(0, 1, N)
    assert chi2_p_value(chi2_uniform(r**2, 20, 0, 1), 19) < P_VALUE


# --- random_unit_vector -----------------------------------------------------------------------


def test_random_unit_vector_shape_and_norm():
    v = np.asarray(random_unit_vector(jax.random.key(1), (4, 5)))
    assert v.shape == (4, 5, 3)
    assert np.asarray(random_unit_vector(jax.random.key(2))).shape == (3,)
    big = np.asarray(random_unit_vector(jax.random.key(3), (N,)), np.float64)
    np.testing.assert_allclose(np.linalg.norm(big, axis=-1), 1.0, atol=1e-6)


def test_random_unit_vector_is_uniform_on_the_sphere():
    v = np.asarray(random_unit_vector(jax.random.key(11), (N,)), np.float64)
    # Archimedes: z is uniform on [-1, 1] for a uniform point on the sphere
    assert_uniform(v[:, 2], -1, 1)
    # the azimuth is uniform
    phi = np.arctan2(v[:, 1], v[:, 0])
    assert_uniform(phi, -np.pi, np.pi, bins=24)
    # jointly, z and azimuth are independent
    assert_uniform_2d(v[:, 2], phi, (-1, 1), (-np.pi, np.pi))
    # and the same holds about the other axes (no axis is special)
    assert_uniform(v[:, 0], -1, 1)
    assert_uniform(v[:, 1], -1, 1)
    np.testing.assert_allclose(v.mean(axis=0), 0, atol=5 * np.sqrt(1 / 3 / N))


# --- random_in_unit_disk ----------------------------------------------------------------------


def test_random_in_unit_disk_shape():
    assert np.asarray(random_in_unit_disk(jax.random.key(1), (4, 5))).shape == (4, 5, 2)
    assert np.asarray(random_in_unit_disk(jax.random.key(2))).shape == (2,)


def test_random_in_unit_disk_is_uniform_in_the_disk():
    p = np.asarray(random_in_unit_disk(jax.random.key(12), (N,)), np.float64)
    r2 = np.sum(p**2, axis=-1)
    assert r2.max() <= 1.0 + 1e-6
    # uniform area: the squared radius is uniform on [0, 1]
    assert_uniform(np.minimum(r2, 1.0), 0, 1)
    phi = np.arctan2(p[:, 1], p[:, 0])
    assert_uniform(phi, -np.pi, np.pi, bins=24)
    assert_uniform_2d(np.minimum(r2, 1.0), phi, (0, 1), (-np.pi, np.pi))
    # the fraction inside the inscribed square |x|,|y| < 1/sqrt(2) is its area over pi
    inside = np.mean(np.all(np.abs(p) < 1 / np.sqrt(2), axis=-1))
    expected = 2 / np.pi
    assert abs(inside - expected) < 5 * np.sqrt(expected * (1 - expected) / N)


# --- pixel_jitter -----------------------------------------------------------------------------


def test_pixel_jitter_shape():
    assert np.asarray(pixel_jitter(jax.random.key(1))).shape == (2,)
    assert np.asarray(pixel_jitter(jax.random.key(2), (3, 7))).shape == (3, 7, 2)


def test_pixel_jitter_is_uniform_on_the_half_open_square():
    d = np.asarray(pixel_jitter(jax.random.key(13), (N,)), np.float64)
    assert d.min() >= -0.5
    assert d.max() < 0.5
    assert d.min() < -0.499 and d.max() > 0.499  # it reaches the edges
    assert_uniform(d[:, 0], -0.5, 0.5)
    assert_uniform(d[:, 1], -0.5, 0.5)
    assert_uniform_2d(d[:, 0], d[:, 1], (-0.5, 0.5), (-0.5, 0.5))


# --- keys -------------------------------------------------------------------------------------


@pytest.mark.parametrize("sampler", [random_unit_vector, random_in_unit_disk, pixel_jitter])
def test_same_key_same_samples_different_key_different_samples(sampler):
    a = np.asarray(sampler(jax.random.key(42), (100,)))
    b = np.asarray(sampler(jax.random.key(42), (100,)))
    c = np.asarray(sampler(jax.random.key(43), (100,)))
    np.testing.assert_array_equal(a, b)
    assert not np.any(np.all(a == c, axis=-1))
    # samples within one draw differ too
    assert len(np.unique(a[:, 0])) == 100


@pytest.mark.parametrize("sampler", [random_unit_vector, random_in_unit_disk, pixel_jitter])
def test_split_keys_give_independent_streams(sampler):
    k1, k2 = jax.random.split(jax.random.key(7))
    a = np.asarray(sampler(k1, (N // 4,)), np.float64)
    b = np.asarray(sampler(k2, (N // 4,)), np.float64)
    corr = np.corrcoef(a[:, 0], b[:, 0])[0, 1]
    assert abs(corr) < 5 / np.sqrt(N // 4)
