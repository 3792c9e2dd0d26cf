"""Never a NaN: fuzzed scenes, debug_nans, checkify, gradients."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ...camera import get_ray
from ...ray import Ray
from ...rendering import render
from ...scene import (
    Scene,
    builtin_scene,
)
from ...sphere import Spheres, hit_spheres
from ...trace import bounce, camera_path, ray_color
from ...world import prepare
from ..measure import Result, Size, also_naive
from ..scenes import (
    FUZZ_NUMBERS,
    fuzzed_scene,
)


def non_finite_values(scene: Scene, seed: int = 0, naive: bool = False) -> int:
    """How many values of the scene's render (its own spp and depth) are NaN or infinite."""
    image = render(None, scene, jax.random.key(seed), naive=naive)
    return int(np.sum(~np.isfinite(np.asarray(image))))


def fuzzed_scenes(size: Size, seed: int = 0) -> list[Result]:
    """Random scenes and cameras: never a NaN or Inf, also with ``jax_debug_nans`` on (which
    raises on a NaN in any kernel's output, the wavefront's whole state included)."""
    rng = np.random.default_rng(seed)
    scenes = [fuzzed_scene(rng.random(FUZZ_NUMBERS)) for _ in range(size.fuzz)]
    fixed, naive = also_naive(
        size, lambda naive: sum(non_finite_values(s, k, naive) for k, s in enumerate(scenes))
    )
    raised = 0
    with jax.debug_nans(True):
        for k, s in enumerate(scenes[: max(3, size.fuzz // 4)]):
            try:
                non_finite_values(s, k)
            except FloatingPointError:
                raised += 1
    case = f"{size.fuzz} random scenes"
    return [
        Result("fuzz", case, "non-finite pixel values", fixed, 0, naive),
        Result("fuzz", case, "jax_debug_nans errors", raised, 0),
    ]


def checkify_nans(scene: Scene, seed: int = 0, bounces: int = 4) -> str | None:
    """``checkify``'s NaN check on every operation of ``trace.bounce``, for one camera ray per
    pixel of the scene followed for ``bounces`` segments: the first error's message, or None."""
    camera, world = prepare(scene)
    n = camera.image_width * camera.image_height
    keys = jax.random.split(jax.random.key(seed), n + bounces).reshape(-1)
    pixel = jnp.arange(n)
    rays = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, keys[:n], pixel % camera.image_width, pixel // camera.image_width
    )
    paths = jax.vmap(camera_path, in_axes=(0, None))(rays, bounces)
    error, _ = _checked_bounces(world, paths, keys[n:])
    return error.get()


@jax.jit
def _checked_bounces(world, paths, keys):
    from jax.experimental import checkify

    def step(paths, key):
        lane_keys = jax.random.split(key, paths.depth.shape[0])
        paths, radiance, _ = jax.vmap(bounce, in_axes=(None, 0, 0))(world, lane_keys, paths)
        return paths, radiance

    def run(paths):
        return jax.lax.scan(step, paths, keys)

    return checkify.checkify(run, errors=checkify.nan_checks)(paths)


def checkify_bounces(size: Size, seed: int = 1) -> list[Result]:
    """``checkify_nans`` on random scenes."""
    rng = np.random.default_rng(seed)
    scenes = [fuzzed_scene(rng.random(FUZZ_NUMBERS)) for _ in range(max(3, size.fuzz // 2))]
    errors = sum(checkify_nans(s, k) is not None for k, s in enumerate(scenes))
    case = f"checkify on bounce, {len(scenes)} scenes"
    return [Result("fuzz", case, "scenes with a NaN", errors, 0)]


HARD_RAYS = (  # origin, direction, the sphere it leaves; against a unit ball at (0, 0, -5)
    ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), -1),  # the ball is behind
    ((0.0, 5.0, 0.0), (0.0, 0.0, -1.0), -1),  # a clear miss
    ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0), -1),  # exactly tangent
    ((0.0, 1.0, 0.0), (0.0, 1e-7, -1.0), -1),  # only just missing
    ((0.0, 0.0, -4.0), (0.0, 0.0, 1.0), 0),  # leaving it outward
    ((0.0, 0.0, -4.0), (0.0, 0.0, -1.0), 0),  # going back into the ball it left
    ((0.0, 0.0, -4.0), (1.0, 0.0, 0.0), 0),  # tangent, from its surface
    ((0.0, 0.0, -5.0), (1.0, 0.5, 0.0), -1),  # from inside
    ((0.3, 0.2, 0.0), (0.0, 0.0, -1.0), -1),  # a plain hit
)


def gradients(size: Size) -> list[Result]:
    """Gradients of a hit (its ``t`` and normal) with respect to the ray's origin and direction
    and the ball's centre and radius, for ``HARD_RAYS``; and forward-mode derivatives of the
    radiance through the whole ``ray_color`` loop with respect to the sphere centres."""

    def hit(origin, direction, center, radius, left):
        rec = hit_spheres(Spheres(center[None], radius[None]), Ray(origin, direction), left)
        return jnp.where(rec.hit, rec.t, 0.0) + jnp.sum(rec.normal)

    grad = jax.jit(jax.grad(hit, argnums=(0, 1, 2, 3)))
    center, radius = jnp.float32([0.0, 0.0, -5.0]), jnp.float32(1.0)
    bad = 0
    for origin, direction, left in HARD_RAYS:
        g = grad(jnp.float32(origin), jnp.float32(direction), center, radius, jnp.int32(left))
        bad += sum(int(np.sum(~np.isfinite(np.asarray(x)))) for x in g)

    camera, world = prepare(builtin_scene("lesson_camera").with_camera(image_width=8))
    n = camera.image_width * camera.image_height
    keys = jax.random.split(jax.random.key(0), 2 * n)
    pixel = jnp.arange(n)
    rays = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, keys[:n], pixel % camera.image_width, pixel // camera.image_width
    )

    def radiance(centers):
        balls = dataclasses.replace(world.shapes[0], center=centers)
        w = dataclasses.replace(world, shapes=(balls, *world.shapes[1:]))
        return jax.vmap(lambda k, r: ray_color(w, k, r, 10))(keys[n:], rays)

    centers = world.shapes[0].center
    _, tangent = jax.jit(lambda c: jax.jvp(radiance, (c,), (jnp.ones_like(c),)))(centers)
    bad_forward = int(np.sum(~np.isfinite(np.asarray(tangent))))
    return [
        Result(
            "gradients", f"{len(HARD_RAYS)} hard rays", "non-finite d(t, normal)/d(inputs)", bad, 0
        ),
        Result(
            "gradients",
            "ray_color, forward mode",
            "non-finite d(radiance)/d(centres)",
            bad_forward,
            0,
        ),
    ]
