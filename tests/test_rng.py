"""``rng`` computes JAX's own threefry2x32 stream: every function against ``jax.random``, bit for
bit (a JAX release that changed its stream fails here, not as a slightly different image)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from raytrace import rng


def _bits(x):
    return np.asarray(jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x)


@pytest.fixture(autouse=True)
def written_out():
    """These tests check the written-out hash, which the key-reuse checker (on in every other
    test) routes around."""
    with jax.debug_key_reuse(False):
        yield


@pytest.mark.parametrize("seed", [0, 1, 12345, 2**31 - 1])
def test_fold_in_is_jax_random_fold_in(seed):
    key = jax.random.key(seed)
    for data in (0, 1, 7, 2**31 - 1, -1, -(2**31)):
        want = jax.random.fold_in(key, jnp.int32(data))
        np.testing.assert_array_equal(_bits(rng.fold_in(key, jnp.int32(data))), _bits(want))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7])
def test_uniform_is_jax_random_uniform(n):
    for seed in (0, 3, 99):
        key = jax.random.fold_in(jax.random.key(seed), 5)
        np.testing.assert_array_equal(rng.uniform(key, n), jax.random.uniform(key, (n,)))


def test_the_stream_under_jit_and_vmap():
    keys = jax.random.split(jax.random.key(3), 500)
    index = jnp.arange(500)

    def ours(k, i):
        return rng.uniform(rng.fold_in(k, i), 3)

    def theirs(k, i):
        return jax.random.uniform(jax.random.fold_in(k, i), (3,))

    got = jax.jit(jax.vmap(ours))(keys, index)
    np.testing.assert_array_equal(got, jax.vmap(theirs)(keys, index))
    assert np.all((np.asarray(got) >= 0) & (np.asarray(got) < 1))


def test_float64_draws():
    with jax.enable_x64(True):
        keys = jax.random.split(jax.random.key(8), 64)
        got = jax.jit(jax.vmap(lambda k: rng.uniform(k, 4, jnp.float64)))(keys)
        want = jax.vmap(lambda k: jax.random.uniform(k, (4,), jnp.float64))(keys)
        np.testing.assert_array_equal(got, want)
        assert got.dtype == jnp.float64


def test_raw_key_data_functions_match_the_typed_ones():
    key = jax.random.key(21)
    data = jax.random.key_data(key)
    np.testing.assert_array_equal(
        rng.fold_in_data(data, jnp.int32(4)), _bits(jax.random.fold_in(key, 4))
    )
    np.testing.assert_array_equal(rng.uniform_data(data, 2), jax.random.uniform(key, (2,)))


def test_other_key_implementations_go_to_jax_random():
    assert not rng.is_threefry(jax.random.key(5, impl="rbg"))
    for key_of in (lambda: jax.random.key(5, impl="rbg"),):  # a fresh key per use: reuse checks
        np.testing.assert_array_equal(rng.uniform(key_of(), 3), jax.random.uniform(key_of(), (3,)))
        np.testing.assert_array_equal(
            _bits(rng.fold_in(key_of(), 2)), _bits(jax.random.fold_in(key_of(), 2))
        )
