"""A ray is the function ``P(t) = origin + t * direction``.

The direction is kept as the book keeps it, not normalised, so ``t`` is measured in units of the
direction's length (this is what the book's ``t_min = 0.001`` refers to).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax.typing import ArrayLike


class Ray(NamedTuple):
    """``origin: [..., 3]``, ``direction: [..., 3]``."""

    origin: jnp.ndarray
    direction: jnp.ndarray


def at(ray: Ray, t: ArrayLike) -> jnp.ndarray:
    """The point ``origin + t * direction``; ``t: [...]`` broadcasts against the ray's batch."""
    return ray.origin + jnp.asarray(t)[..., None] * ray.direction
