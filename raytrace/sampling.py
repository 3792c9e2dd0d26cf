"""Random samples, each drawn from an explicit PRNG key (always the first argument).

Each sampler is a pure map from uniform numbers (``*_from_uniform``), so a caller that needs
several can draw them in one go from one key: a kernel pays per random draw, not per number.

These change the noise, never the converged image: each sampler draws from exactly the density the
book's rejection samplers draw from, but in closed form, which suits a vectorised GPU/CPU kernel
better than a loop that runs until a random point lands inside the sphere.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def unit_vector_from_uniform(u: jax.Array) -> jnp.ndarray:
    """Map ``u: [..., 2]``, uniform in [0, 1)², to a point uniform on the unit sphere, ``[..., 3]``.

    Archimedes: ``z`` uniform in [-1, 1] and the azimuth uniform in [0, 2π) give equal area to equal
    bands, so the point is uniform on the sphere (the book rejects points outside the ball and
    normalises; the density is the same).
    """
    z = 1.0 - 2.0 * u[..., 0]
    phi = (2.0 * jnp.pi) * u[..., 1]
    r = jnp.sqrt(jnp.maximum(0.0, 1.0 - z * z))
    return jnp.stack([r * jnp.cos(phi), r * jnp.sin(phi), z], axis=-1)


def disk_from_uniform(u: jax.Array) -> jnp.ndarray:
    """Map ``u: [..., 2]``, uniform in [0, 1)², to a point uniform in the unit disk, ``[..., 2]``:
    radius ``sqrt(u0)`` keeps equal areas equally likely."""
    r = jnp.sqrt(u[..., 0])
    phi = (2.0 * jnp.pi) * u[..., 1]
    return jnp.stack([r * jnp.cos(phi), r * jnp.sin(phi)], axis=-1)


def random_unit_vector(
    key: jax.Array, shape: tuple[int, ...] = (), dtype=jnp.float32
) -> jnp.ndarray:
    """A point uniform on the unit sphere, ``shape + (3,)``."""
    return unit_vector_from_uniform(jax.random.uniform(key, shape + (2,), dtype))


def random_in_unit_disk(
    key: jax.Array, shape: tuple[int, ...] = (), dtype=jnp.float32
) -> jnp.ndarray:
    """A point uniform in the unit disk, ``shape + (2,)``."""
    return disk_from_uniform(jax.random.uniform(key, shape + (2,), dtype))


def pixel_jitter(key: jax.Array, shape: tuple[int, ...] = (), dtype=jnp.float32) -> jnp.ndarray:
    """An offset ``(dx, dy)`` uniform in the square [-0.5, 0.5)², ``shape + (2,)``: the book's
    ``sample_square``, which spreads a pixel's samples over its whole area (antialiasing)."""
    return jax.random.uniform(key, shape + (2,), dtype) - 0.5
