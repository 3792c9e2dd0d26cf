"""``ray_color``: the colour one ray brings back, as the book computes it, and the one loop over
pixels and samples.

The book's ``ray_color`` recurses: a hit that scatters returns ``attenuation × ray_color(scattered,
depth - 1)``; a miss returns the sky; at depth 0 the path returns black. The product of
attenuations is all the recursion carries, so it becomes a loop over bounces with a
``throughput``, the bounces left, and the key.

``bounce`` is one step of that loop for one path. It is the whole per-ray physics, and every
renderer runs it: this module's readable ``ray_color`` loops over it, the fast wavefront
(``wavefront``) runs it for thousands of paths at once, the differentiable renderer
(``differentiable``) and the live camera (``live``) through ``ray_color``. What a gradient
needs differs in two ways, both parameters here: ``differentiable=True`` weights each random
choice a material kind makes by ``chance / stop_gradient(chance)`` (``kinds``: the kind says
how likely its choice was), and ``ray_color`` then takes exactly ``max_depth`` steps (a
``while_loop`` has no reverse-mode derivative).

``sample_image`` is the one loop over pixels and samples: ``vmap`` over pixels, a ``scan`` over
sample numbers, each sample's keys from ``sample_keys``. The readable renderer, the
differentiable ones, the live camera and the grader's pictures all use it; the wavefront
traces the very same samples (the same keys, the same ``bounce``) in another order.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import rng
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


def bounce(
    world: World, key: jax.Array, path: Path, *, differentiable: bool = False
) -> tuple[Path, jax.Array, jax.Array]:
    """Trace one segment: ``(next_path, radiance, done)``.

    ``radiance: [3]`` is what the path gathered this step, times the throughput: the sky on a
    miss, else what the surface emits (0 unless the scene holds an emissive kind); ``done`` is
    True when the path ended (missed, was absorbed, or ran out of depth). The caller must not
    bounce a path with ``depth <= 0``. ``key`` is the bounce's key, or the uniform numbers
    ``kinds.draws(key, world.kinds)`` drawn from it ahead of time (the wavefront does).

    ``differentiable`` (static) multiplies the throughput by ``chance / stop_gradient(chance)``,
    ``chance`` the probability of the option the material's random choice took: exactly 1, so
    the image is the same, but its derivative is the score ``chance' / chance``, which makes the
    gradient an unbiased estimate of the derivative of the *expected* image (the choice itself
    is a jump that automatic differentiation cannot see).
    """
    inside = None if world.naive else path.inside
    rec = world.nearest(world.shapes, path.ray, Interval(), path.leaving, inside, world.naive)
    sky = path.throughput * sky_color(world.sky, path.ray.direction)
    out = scatter(key, world.materials, path.ray.direction, rec, world.kinds)
    attenuation = out.attenuation
    if differentiable:
        # Clamped so the option not taken has no 0/0 (and no NaN in its zero cotangent).
        chance = out.chance
        attenuation = attenuation * (chance / jax.lax.stop_gradient(jnp.maximum(chance, 1e-12)))
    depth = path.depth - 1
    done = ~rec.hit | ~out.scattered | (depth <= 0)
    light = emitted(world.materials, rec, world.kinds)  # None: no emissive kind, no code
    surface = jnp.zeros_like(sky) if light is None else path.throughput * light
    radiance = jnp.where(rec.hit, surface, sky)
    # A ray stays on the side of the surface it came from unless it refracted through it.
    inside_next = ~rec.front_face ^ out.refracted
    next_path = Path(
        Ray(rec.p, out.direction), rec.index, inside_next, path.throughput * attenuation, depth
    )
    return next_path, radiance, done


def path_radiance(
    world: World, key: jax.Array, ray: Ray, max_depth: int, *, differentiable: bool = False
) -> tuple[jax.Array, jax.Array]:
    """``(radiance [3], segments)``: what ``ray_color`` returns, and how many segments the path
    traced (int32)."""
    path = camera_path(ray, max_depth)
    if differentiable:

        def fixed_step(carry, b):
            path, radiance, alive, segments = carry
            next_path, gathered, done = bounce(
                world, rng.fold_in(key, b), path, differentiable=True
            )
            radiance = radiance + jnp.where(alive, gathered, 0.0)
            keep = alive & ~done
            path = jax.tree.map(lambda new, old: jnp.where(keep, new, old), next_path, path)
            return (path, radiance, keep, segments + alive), None

        start = (path, jnp.zeros_like(ray.direction), jnp.bool_(True), jnp.int32(0))
        steps = jnp.arange(max_depth, dtype=jnp.int32)
        (_, radiance, _, segments), _ = jax.lax.scan(fixed_step, start, steps)
        return radiance, segments

    def keep_going(state):
        _, _, done, _ = state
        return ~done

    def step(state):
        path, radiance, _, b = state
        path, gathered, done = bounce(world, rng.fold_in(key, b), path)
        return path, radiance + gathered, done, b + 1

    start = (path, jnp.zeros_like(ray.direction), path.depth <= 0, jnp.int32(0))
    _, radiance, _, segments = jax.lax.while_loop(keep_going, step, start)
    return radiance, segments


def ray_color(
    world: World, key: jax.Array, ray: Ray, max_depth: int, *, differentiable: bool = False
) -> jax.Array:
    """The radiance ``[3]`` along one camera ray, up to ``max_depth`` segments.

    Bounce ``b`` draws its random numbers from ``fold_in(key, b)``, so no key is used twice.
    ``differentiable`` (static): a ``scan`` of exactly ``max_depth`` bounces (a path that ended
    is carried unchanged and adds nothing), each ``bounce(..., differentiable=True)``; the same
    radiance, and reverse-mode ``jax.grad`` goes through it. ``max_depth`` is then static.
    """
    return path_radiance(world, key, ray, max_depth, differentiable=differentiable)[0]


def sample_keys(key: jax.Array, pixel, sample) -> tuple[jax.Array, jax.Array]:
    """The keys of one sample of one pixel: ``(k_camera, k_path)``.

    Folding in the pixel and the sample number gives every sample its own independent stream,
    whatever order (or machine) computes it in: the readable per-ray renderer and the wavefront
    draw exactly the same numbers for the same sample.
    """
    k_pixel = rng.fold_in(key, pixel)
    # Two folds rather than a split: a fold is one hash, a split two.
    return rng.fold_in(k_pixel, 2 * sample), rng.fold_in(k_pixel, 2 * sample + 1)


def sample_image(
    sample: Callable[[jax.Array, jax.Array], object],
    n_pixels: int,
    samples_per_pixel: int,
    *,
    first_sample=0,
    checkpoint: bool = False,
    splat: int | None = None,
):
    """The one loop over pixels and samples: the sum over sample numbers ``s = first_sample,
    ..., first_sample + samples_per_pixel - 1`` of ``sample(pixel, s)`` for every pixel (a
    radiance ``[3]``, or any pytree of arrays: summed leaf by leaf, each ``[n_pixels, ...]``;
    divide by the count for the mean).

    Each pass is ``vmap`` over the pixels of one sample number (readable, and what XLA can
    vectorise); the passes are a ``scan``, so memory is one pass whatever the count
    (``samples_per_pixel`` is static). ``checkpoint``: the scan's body is ``jax.checkpoint``-ed,
    so a reverse-mode gradient keeps only the sums between passes and recomputes a pass on the
    way back. ``splat``: ``sample(item, s)`` returns ``(targets [k], values [k, 3])`` to add
    into an image ``[splat, 3]`` instead (targets out of range are dropped), for items that are
    not pixels (``render_differentiable(..., camera_edges=True)``'s sample cells).
    """
    items = jnp.arange(n_pixels, dtype=jnp.int32)
    numbers = jnp.asarray(first_sample, jnp.int32) + jnp.arange(samples_per_pixel, dtype=jnp.int32)
    one_pass = jax.vmap(sample, in_axes=(0, None))

    def add_pass(total, s):
        out = one_pass(items, s)
        if splat is None:
            return jax.tree.map(jnp.add, total, out), None
        targets, values = out
        return total.at[targets.reshape(-1)].add(values.reshape(-1, 3), mode="drop"), None

    if splat is None:
        shapes = jax.eval_shape(one_pass, items, numbers[0])
        start = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)
    else:
        _, values = jax.eval_shape(one_pass, items, numbers[0])
        start = jnp.zeros((splat, 3), values.dtype)
    if checkpoint:
        add_pass = jax.checkpoint(add_pass)
    total, _ = jax.lax.scan(add_pass, start, numbers)
    return total


__all__ = [
    "Path",
    "bounce",
    "camera_path",
    "path_radiance",
    "ray_color",
    "sample_image",
    "sample_keys",
]
