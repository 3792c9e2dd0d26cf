"""The random numbers of a render: JAX's own ``threefry2x32`` stream, written out for a CPU kernel.

Every number raytrace draws is exactly what ``jax.random`` gives for the same key:
``fold_in(key, data)`` and ``uniform(key, (n,), dtype)`` of JAX's default ``threefry2x32``
keys (its partitionable stream, the default since JAX 0.5). Both are the Threefry-2x32 hash
(Salmon et al. 2011, 20 rounds): a key ``(k1, k2)`` and a counter ``(x1, x2)`` give two words,

* ``fold_in(key, data)`` is the hash of the counter ``(0, data)``: the new key's two words;
* ``uniform(key, (n,))[j]`` hashes the counter ``(0, j)`` and xors the two words into 32 random
  bits; the top 23 (float32) become a mantissa in ``[1, 2)``, minus 1: a float in ``[0, 1)``.
  For float64 the 64 bits ``(w1 << 32) | w2`` give 52 mantissa bits the same way.

Why not call ``jax.random`` itself: on a CPU, JAX lowers the hash as a *rolled* loop of five
steps (it compiles faster), so each draw is a loop of five steps of about sixteen small kernels,
and a wavefront step draws six times. Written out as plain integer operations the hash is one
loop over the lanes. ``tests/test_rng.py`` checks every function here against ``jax.random``
bit for bit, so a JAX release that changed its stream would fail there, by name.

Keys of any other implementation (``jax.random.key(0, impl="rbg")``) are handed to
``jax.random`` unchanged, and so is every key while ``jax_debug_key_reuse`` is on (the tests
turn it on): the checker then sees each key the renderers use, and catches one used twice.
The numbers are the same either way. Functions taking ``key_data`` work on the raw
``[..., 2]`` uint32 words (``jax.random.key_data``), which the wavefront keeps in its state.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

THREEFRY = "threefry2x32"
"""The implementation whose stream this module computes (JAX's default)."""

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)  # the key schedule's constant


def _rotate_left(x: jax.Array, r: int) -> jax.Array:
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def threefry2x32(k1, k2, x1, x2) -> tuple[jax.Array, jax.Array]:
    """The Threefry-2x32 hash of the counter ``(x1, x2)`` under the key ``(k1, k2)`` (uint32
    arrays that broadcast together): its two output words, 20 rounds, the key injected after
    every four."""
    k1, k2, x1, x2 = (jnp.asarray(v, jnp.uint32) for v in (k1, k2, x1, x2))
    ks = (k1, k2, k1 ^ k2 ^ _PARITY)
    x1, x2 = x1 + ks[0], x2 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x1 = x1 + x2
            x2 = _rotate_left(x2, r) ^ x1
        x1 = x1 + ks[(i + 1) % 3]
        x2 = x2 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x1, x2


def is_threefry(key: jax.Array) -> bool:
    """Whether ``key`` (a typed key array) is a ``threefry2x32`` key (static: its dtype)."""
    return str(jax.random.key_impl(key)) == THREEFRY


def _written_out(key: jax.Array) -> bool:
    """Whether to compute ``key``'s numbers here rather than in ``jax.random``."""
    return is_threefry(key) and not jax.config.jax_debug_key_reuse


def fold_in_data(key_data: jax.Array, data) -> jax.Array:
    """``key_data(fold_in(key, data))`` from ``key_data: [..., 2]`` uint32; ``data`` (int32 or
    uint32, broadcasting against the leading axes) is taken as its 32 bits."""
    key_data = jnp.asarray(key_data, jnp.uint32)
    data = lax.convert_element_type(jnp.asarray(data), jnp.uint32)  # int32 -> its two's complement
    w1, w2 = threefry2x32(key_data[..., 0], key_data[..., 1], np.uint32(0), data)
    return jnp.stack([w1, w2], axis=-1)


def _to_unit_float(w1: jax.Array, w2: jax.Array, dtype) -> jax.Array:
    """``jax.random.uniform``'s map from a hash's two words to ``[0, 1)``."""
    dtype = jnp.dtype(dtype)
    if dtype == jnp.float64:
        bits = (w1.astype(jnp.uint64) << np.uint64(32)) | w2.astype(jnp.uint64)
        shift, one, uint = 64 - 52, np.float64(1.0).view(np.uint64), jnp.uint64
    elif dtype == jnp.float32:
        bits = w1 ^ w2
        shift, one, uint = 32 - 23, np.float32(1.0).view(np.uint32), jnp.uint32
    else:
        raise TypeError(f"uniform: float32 or float64 only, got {dtype}")
    floats = lax.bitcast_convert_type((bits >> uint(shift)) | uint(one), dtype) - dtype.type(1.0)
    # jax.random.uniform's last steps for [0, 1): scale by 1, add 0, clamp at 0 (all exact).
    return lax.max(dtype.type(0.0), floats * dtype.type(1.0) + dtype.type(0.0))


def uniform_data(key_data: jax.Array, n: int, dtype=jnp.float32) -> jax.Array:
    """``uniform(key, (n,), dtype)`` from ``key_data: [..., 2]``: ``[..., n]`` in ``[0, 1)``."""
    key_data = jnp.asarray(key_data, jnp.uint32)
    k1, k2 = key_data[..., 0, None], key_data[..., 1, None]
    w1, w2 = threefry2x32(k1, k2, np.uint32(0), jnp.arange(n, dtype=jnp.uint32))
    return _to_unit_float(w1, w2, dtype)


def fold_in(key: jax.Array, data) -> jax.Array:
    """``jax.random.fold_in(key, data)`` for one key (a scalar typed key array)."""
    if not _written_out(key):
        return jax.random.fold_in(key, data)
    out = fold_in_data(jax.random.key_data(key), data)
    return jax.random.wrap_key_data(out, impl=THREEFRY)


def uniform(key: jax.Array, n: int, dtype=jnp.float32) -> jax.Array:
    """``jax.random.uniform(key, (n,), dtype)``: ``[n]`` uniform in ``[0, 1)``, for one key."""
    if not _written_out(key):
        return jax.random.uniform(key, (n,), dtype)
    return uniform_data(jax.random.key_data(key), n, dtype)


__all__ = [
    "THREEFRY",
    "fold_in",
    "fold_in_data",
    "is_threefry",
    "threefry2x32",
    "uniform",
    "uniform_data",
]
