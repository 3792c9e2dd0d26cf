"""The background a ray sees when it hits nothing.

The book's sky blends white at the horizon into blue overhead by the height of the unit direction:
``a = 0.5 (unit(d)·up + 1)``, colour ``(1 - a) bottom + a top``. A constant sky is the case
``bottom = top``. ``up`` is the world's +y seen from the frame the kernel works in (the renderer
works in the camera's frame; see ``world.prepare``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .vec import dot, unit


class Sky(NamedTuple):
    """``bottom: [3]``, ``top: [3]``, ``up: [3]`` (unit)."""

    bottom: jax.Array
    top: jax.Array
    up: jax.Array


def sky_color(sky: Sky, direction: jax.Array) -> jax.Array:
    """The sky's radiance along ``direction: [..., 3]``."""
    a = 0.5 * (dot(unit(direction), sky.up) + 1.0)
    return (1.0 - a)[..., None] * sky.bottom + a[..., None] * sky.top


def gradient_sky(bottom=(1.0, 1.0, 1.0), top=(0.5, 0.7, 1.0), up=(0.0, 1.0, 0.0)) -> Sky:
    """The book's blue-white sky (its default colours)."""
    return Sky(*(jnp.asarray(x, jnp.result_type(float)) for x in (bottom, top, up)))


def constant_sky(color=(1.0, 1.0, 1.0), up=(0.0, 1.0, 0.0)) -> Sky:
    """A sky of one colour in every direction (a white one makes a "white furnace")."""
    return gradient_sky(color, color, up)


__all__ = ["Sky", "constant_sky", "gradient_sky", "sky_color"]
