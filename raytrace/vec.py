"""Vectors: points, directions and colours as the last axis of an array.

The book's ``vec3`` class becomes plain functions on arrays of shape ``[..., 3]``, so the same code
works on one vector, on a row of pixels or on a whole wavefront of rays.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.typing import ArrayLike


def dot(a: ArrayLike, b: ArrayLike) -> jnp.ndarray:
    """``a · b`` over the last axis: ``[..., 3], [..., 3] -> [...]``."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def cross(a: ArrayLike, b: ArrayLike) -> jnp.ndarray:
    """``a × b``, perpendicular to both, right-handed: ``cross(x, y) = z``."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    return jnp.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def length_squared(a: ArrayLike) -> jnp.ndarray:
    """``|a|²``: ``[..., 3] -> [...]``."""
    return dot(a, a)


def length(a: ArrayLike) -> jnp.ndarray:
    """``|a|``: ``[..., 3] -> [...]``."""
    return jnp.sqrt(length_squared(a))


def unit(a: ArrayLike) -> jnp.ndarray:
    """``a / |a|``, the book's ``unit_vector``: ``[..., 3] -> [..., 3]``."""
    a = jnp.asarray(a)
    return a / length(a)[..., None]


def near_zero(a: ArrayLike, eps: float = 1e-8) -> jnp.ndarray:
    """True where every component is below ``eps`` in magnitude (the book's ``near_zero``)."""
    return jnp.all(jnp.abs(jnp.asarray(a)) < eps, axis=-1)
