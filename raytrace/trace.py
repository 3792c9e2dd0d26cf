"""``ray_color``: the colour one ray brings back, as the book computes it.

The book's ``ray_color`` recurses: a hit that scatters returns ``attenuation × ray_color(scattered,
depth - 1)``; a miss returns the sky; at depth 0 the path returns black. The product of
attenuations is all the recursion carries, so it becomes a loop over bounces with a
``throughput``, the bounces left, and the key.

``bounce`` is one step of that loop for one path. It is the whole per-ray physics: this module's
readable ``ray_color`` loops over it, and the fast wavefront in ``render`` runs it for thousands of
paths at once; both therefore compute exactly the same thing.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .hittable import Interval
from .kinds import emitted, scatter
from .ray import Ray
from .sky import sky_color
from .world import World


class Path(NamedTuple):
    """A light path being traced backwards from the camera.

    ``ray``: the current segment; ``leaving``: the number of the primitive it starts on (-1 for
    a camera ray); ``inside``: whether it travels inside that primitive; ``throughput: [3]``:
    the product of attenuations so far; ``depth``: bounces left.
    """

    ray: Ray
    leaving: jax.Array
    inside: jax.Array
    throughput: jax.Array
    depth: jax.Array


def camera_path(ray: Ray, max_depth) -> Path:
    """A fresh path for a camera ray."""
    return Path(
        ray, jnp.int32(-1), jnp.bool_(False), jnp.ones_like(ray.direction),
        jnp.asarray(max_depth, jnp.int32),
    )  # fmt: skip


def bounce(world: World, key: jax.Array, path: Path) -> tuple[Path, jax.Array, jax.Array]:
    """Trace one segment: ``(next_path, radiance, done)``.

    ``radiance: [3]`` is what the path gathered this step, times the throughput: the sky on a
    miss, else what the surface emits (0 unless the scene holds an emissive kind); ``done`` is
    True when the path ended (missed, was absorbed, or ran out of depth). The caller must not
    bounce a path with ``depth <= 0``.
    """
    inside = None if world.naive else path.inside
    rec = world.nearest(world.shapes, path.ray, Interval(), path.leaving, inside, world.naive)
    sky = path.throughput * sky_color(world.sky, path.ray.direction)
    out = scatter(key, world.materials, path.ray.direction, rec, world.kinds)
    depth = path.depth - 1
    done = ~rec.hit | ~out.scattered | (depth <= 0)
    light = emitted(world.materials, rec, world.kinds)  # None: no emissive kind, no code
    surface = jnp.zeros_like(sky) if light is None else path.throughput * light
    radiance = jnp.where(rec.hit, surface, sky)
    # A ray stays on the side of the surface it came from unless it refracted through it.
    inside_next = ~rec.front_face ^ out.refracted
    next_path = Path(
        Ray(rec.p, out.direction), rec.index, inside_next, path.throughput * out.attenuation, depth
    )
    return next_path, radiance, done


def ray_color(world: World, key: jax.Array, ray: Ray, max_depth: int) -> jax.Array:
    """The radiance ``[3]`` along one camera ray, up to ``max_depth`` segments.

    Bounce ``b`` draws its random numbers from ``fold_in(key, b)``, so no key is used twice.
    """

    def keep_going(state):
        _, _, done, _ = state
        return ~done

    def step(state):
        path, radiance, _, b = state
        path, gathered, done = bounce(world, jax.random.fold_in(key, b), path)
        return path, radiance + gathered, done, b + 1

    path = camera_path(ray, max_depth)
    start = (path, jnp.zeros_like(ray.direction), path.depth <= 0, jnp.int32(0))
    _, radiance, _, _ = jax.lax.while_loop(keep_going, step, start)
    return radiance


def sample_keys(key: jax.Array, pixel, sample) -> tuple[jax.Array, jax.Array]:
    """The keys of one sample of one pixel: ``(k_camera, k_path)``.

    Folding in the pixel and the sample number gives every sample its own independent stream,
    whatever order (or machine) computes it in: the readable per-ray renderer and the wavefront
    draw exactly the same numbers for the same sample.
    """
    k_pixel = jax.random.fold_in(key, pixel)
    # Two folds rather than a split: a fold is one hash, a split two.
    return jax.random.fold_in(k_pixel, 2 * sample), jax.random.fold_in(k_pixel, 2 * sample + 1)


__all__ = ["Path", "bounce", "camera_path", "ray_color", "sample_keys"]
