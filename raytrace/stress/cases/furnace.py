"""The white furnace: far, tiny and huge balls, self-hits after a bounce, tangent rays."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ...ray import Ray
from ...scene import (
    Metal,
)
from ...sphere import Spheres, hit_spheres
from ..measure import Result, Size, also_naive, unit64
from ..scenes import (
    furnace_ball,
)
from ..shapes import SHAPE_CASES, ball_reentries, furnace_results


def far_small_sphere(distance: float, size: Size, shape: str = "spheres") -> list[Result]:
    """Radius 1 at ``distance``, with a ``vfov`` so narrow that it fills the frame (a ball, or
    the furnace object of another shape case)."""
    scene = furnace_ball(distance, width=size.width, shape=shape)
    group = f"far {SHAPE_CASES[shape].noun}"
    return furnace_results(group, f"r=1 at D={distance:g}", scene, size)


def far_sphere_reentry(distance: float, size: Size, shape: str = "spheres") -> list[Result]:
    """Ray-level: of a million bounces off the far object, none may meet it again."""
    scene = furnace_ball(distance, width=size.width, shape=shape)
    fixed, naive = also_naive(size, lambda naive: ball_reentries(scene, size.rays, naive=naive))
    noun = SHAPE_CASES[shape].noun
    what = f"of {size.rays:,} bounces: re-entering the {noun}"
    return [
        Result(f"far {noun}", f"r=1 at D={distance:g}", what, fixed[0], 0, naive and naive[0]),
    ]


def tangent_hits(size: Size) -> list[Result]:
    """Camera rays that graze a unit ball (angles from ``asin(1/D) (1 - 1e-2)`` to
    ``(1 - 1e-7)`` off its centre) hit it from outside: every hit is a front face. A back face
    here turns the normal inward, and the Lambertian bounce goes into the ball."""
    n = size.rays // 16
    rng = np.random.default_rng(1)
    results = []
    for distance in (10.0, 1e3, 1e5):
        alpha = math.asin(1.0 / distance) * (1 - np.geomspace(1e-7, 1e-2, n))
        phi = rng.uniform(0, 2 * math.pi, n)
        direction = 10.0 * np.stack(
            [np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), -np.cos(alpha)], -1
        )
        center = np.broadcast_to([0.0, 0.0, -distance], direction.shape)
        args = tuple(jnp.asarray(x, jnp.float32) for x in (center, 0 * direction, direction))

        def back_faces(naive, args=args):
            rec = _hit_pairs(*args, naive=naive)
            return int(np.sum(np.asarray(rec.hit & ~rec.front_face)))

        fixed, naive = also_naive(size, back_faces)
        results.append(
            Result(
                "grazing",
                f"tangent camera rays, D={distance:g}",
                f"of {n:,} hits from outside: back faces",
                fixed,
                0,
                naive,
            )
        )
    return results


@functools.partial(jax.jit, static_argnames="naive")
def _hit_pairs(center, origin, direction, naive=False):
    """``hit_spheres`` for ray ``k`` against a unit ball at ``center[k]`` alone."""

    def one(c, o, d):
        return hit_spheres(
            Spheres(c[None], jnp.ones(1, c.dtype)), Ray(o, d), jnp.int32(-1), naive=naive
        )

    return jax.vmap(one)(center, origin, direction)


def tangent_rays(size: Size) -> list[Result]:
    """Rays passing a unit ball at ``1 + e`` from its centre, 10 and 1e4 units away: a hit
    exactly when ``e < 0``, for every ``|e|`` above what float32 data can hold at that distance
    (``20 eps D``, the closest approach's own error); and an exactly tangent ray: a hit at 5."""
    rng = np.random.default_rng(0)
    n = size.rays // 64
    results = []
    for distance in (10.0, 1e4):
        floor = 20 * 2.0**-24 * distance
        e = np.concatenate([s * np.geomspace(floor, 1e-1, n // 2) for s in (-1.0, 1.0)])
        direction = unit64(rng.normal(size=(len(e), 3)))
        side = unit64(np.cross(direction, rng.normal(size=(len(e), 3))))
        origin = rng.uniform(-1, 1, (len(e), 3))
        center = origin + distance * direction + (1.0 + e)[:, None] * side
        # The truth for the float32 numbers the kernel sees, in float64.
        center, origin, direction = (
            np.float32(x).astype(np.float64) for x in (center, origin, direction)
        )
        oc = center - origin
        along = np.sum(oc * direction, -1) / np.sum(direction * direction, -1)
        closest = np.linalg.norm(oc - along[:, None] * direction, axis=-1)
        decidable = np.abs(closest - 1.0) > floor
        args = tuple(jnp.asarray(x, jnp.float32) for x in (center, origin, direction))

        def wrong(naive, args=args, truth=closest < 1.0, decidable=decidable):
            hit = np.asarray(_hit_pairs(*args, naive=naive).hit)
            return int(np.sum((hit != truth) & decidable))

        fixed, naive = also_naive(size, wrong)
        results.append(
            Result(
                "grazing",
                f"passing at 1 + e, D={distance:g}, |e| > {floor:.1g}",
                f"of {int(decidable.sum()):,}: wrong hit or miss",
                fixed,
                0,
                naive,
            )
        )
    # Exactly tangent in float32: from (0, 1, 0) along -z past a unit ball at (0, 0, -5).
    args = (jnp.float32([[0, 0, -5]]), jnp.float32([[0, 1, 0]]), jnp.float32([[0, 0, -1]]))

    def tangent_error(naive):
        rec = _hit_pairs(*args, naive=naive)
        return abs(float(rec.t[0]) - 5.0)

    fixed, naive = also_naive(size, tangent_error)
    results.append(Result("grazing", "exactly tangent ray", "|t - 5|", fixed, 1e-5, naive))
    return results


def tiny_and_huge(radius: float, size: Size) -> list[Result]:
    """A ball of ``radius`` at distance ``4 radius`` (``vfov`` 40): the furnace must not care
    about scale."""
    scene = furnace_ball(4.0 * radius, radius, width=size.width, vfov=40.0)
    return furnace_results("radius", f"r={radius:g} at 4r", scene, size)


def zero_fuzz_metal(size: Size) -> list[Result]:
    """A perfect mirror of albedo 0.5 under the white sky: one reflection, then the sky."""
    scene = furnace_ball(4.0, width=size.width, vfov=40.0, material=Metal((0.5,) * 3, 0.0))
    return furnace_results("materials", "zero-fuzz metal ball", scene, size)
