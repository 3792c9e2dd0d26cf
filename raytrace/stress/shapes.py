"""The furnace object of every shape kind: the self-hit and far-object cases run over these.

A shape kind that the stress suite should test (Mitsuba's habit: every ray-offset test runs over
a list of shapes) gets a :class:`ShapeCase`: how to build a convex furnace object of a given size
at the origin, which pixels see it wholly or miss it wholly (decided in float64), its projected
area, and each primitive's ``t`` along a ray. ``SHAPE_CASES`` lists them by shape-table key;
``cases`` runs the far-object and re-entry cases once per entry.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..camera import get_ray
from ..hittable import SHAPES, T_MIN, Interval
from ..material import scatter_lambertian
from ..ray import Ray
from ..sampling import random_unit_vector
from ..scene import Scene
from ..sphere import Sphere, sphere_t
from ..vec import dot, unit
from ..world import prepare
from .measure import Result, Size, also_naive, render_image
from .oracles import ball_masks, disk_radius_px, stray_pixels


@dataclasses.dataclass(frozen=True)
class ShapeCase:
    """``key``: the shape table's key; ``noun``: one primitive, for the report (``"sphere"``);
    ``make(size, material)``: a convex primitive of that size (its radius, for a ball) centred at
    the origin; ``masks(settings, primitive)``: ``(inside, outside)`` pixel masks; ``area_px(
    settings, distance, primitive)``: its projected area in pixels seen on-axis from
    ``distance``; ``each_t(arrays, ray, leaving, t_min, naive)``: ``t`` on each primitive ``[n]``
    of the kind's kernel arrays."""

    key: str
    noun: str
    make: Callable
    masks: Callable
    area_px: Callable
    each_t: Callable


SHAPE_CASES: dict[str, ShapeCase] = {
    "spheres": ShapeCase(
        "spheres",
        "sphere",
        make=lambda size, material: Sphere((0.0, 0.0, 0.0), size, material),
        masks=lambda settings, ball: ball_masks(settings, ball.center, ball.radius),
        area_px=lambda settings, d, ball: math.pi * disk_radius_px(settings, d, ball.radius) ** 2,
        each_t=lambda arrays, ray, leaving, t_min, naive: sphere_t(
            arrays, ray, leaving, t_min, naive=naive
        ),
    ),
}


def case_of(scene: Scene) -> tuple[ShapeCase, object]:
    """The shape case of the scene's first primitive, and that primitive."""
    first = scene.objects[0]
    for case in SHAPE_CASES.values():
        if type(first) is SHAPES[case.key].host:
            return case, first
    raise KeyError(f"no stress shape case for {type(first).__name__}")


def furnace_errors(scene: Scene, image: np.ndarray, spp: int) -> tuple[int, float, float]:
    """``(stray pixels, |darkening / closed form - 1|, its 5-sigma noise tolerance)`` for the
    on-axis albedo-0.5 object of a ``furnace_ball`` scene (its first primitive)."""
    settings = scene.camera
    case, obj = case_of(scene)
    inside, outside = case.masks(settings, obj)
    strays = stray_pixels(image, inside, outside, 0.5, 1.0)
    distance = float(np.linalg.norm(np.asarray(settings.lookfrom)))  # the object is at the origin
    expected = 0.5 * case.area_px(settings, distance, obj)
    darkening = float(np.sum(1.0 - image[..., 0]))
    # Only the edge pixels are noisy: each of their samples is 0.5 or 1, a variance <= 1/16.
    sigma = math.sqrt(np.sum(~inside & ~outside) / 16 / spp)
    return strays, abs(darkening / expected - 1), 5 * sigma / expected


def furnace_results(group, case, scene, size: Size, spp=None, depth=50) -> list[Result]:
    spp = size.spp if spp is None else spp
    fixed, naive = also_naive(
        size, lambda naive: furnace_errors(scene, render_image(scene, 1, spp, depth, naive), spp)
    )
    n_strays, n_rel = (None, None) if naive is None else naive[:2]
    return [
        Result(group, case, "stray pixels", fixed[0], 0, n_strays),
        Result(group, case, "|darkening / closed form - 1|", fixed[1], fixed[2], n_rel),
    ]


def ball_reentries(scene: Scene, rays: int, *, naive=False, t_min=T_MIN, seed=0, targets=(0,)):
    """Of ``rays`` camera rays' Lambertian bounces off the scene's sphere 0 (convex, so nothing
    that leaves it meets it again), how many meet sphere 0 again (or any of ``targets``, the
    spheres that coincide with it): each is a self-hit (acne) or a path that went inside the
    ball and is trapped there.

    Returns ``(clear, grazing)``: the count for camera hits more than 0.01 (in cosine) from
    tangent, and for the nearly tangent rest. It uses the kernel's own arrays (``world.prepare``),
    hit test and scatter; the second hit test uses ``t_min``.
    """
    camera, world = prepare(scene, naive=naive)
    k_pixel, k_camera, k_scatter = jax.random.split(jax.random.key(seed), 3)
    pixel = jax.random.randint(k_pixel, (rays,), 0, camera.image_width * camera.image_height)
    keys = jax.random.split(k_camera, rays)
    case, _ = case_of(scene)
    counts = _reentries(camera, world, pixel, keys, k_scatter, t_min, case.each_t, tuple(targets))
    return int(counts[0]), int(counts[1])


@functools.partial(jax.jit, static_argnames=("each_t", "targets"))
def _reentries(camera, world, pixel, keys, k_scatter, t_min, each_t, targets):
    ray = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, keys, pixel % camera.image_width, pixel // camera.image_width
    )
    naive = world.naive
    rec = jax.vmap(lambda r: world.nearest(world.shapes, r, Interval(), -1, None, naive))(ray)
    dtype = camera.center.dtype
    sample = random_unit_vector(k_scatter, pixel.shape, dtype)
    out = jax.vmap(scatter_lambertian, in_axes=(0, 0, None))(sample, rec, jnp.full(3, 0.5, dtype))
    first = world.shapes[0]  # the kind of primitive 0: the one bounced off
    again = jax.vmap(lambda o, d, i: each_t(first, Ray(o, d), i, t_min, naive))(
        rec.p, out.direction, rec.index
    )
    reentered = rec.hit & (rec.index == 0) & jnp.any(jnp.isfinite(again[:, list(targets)]), -1)
    cosine = jnp.abs(dot(unit(ray.direction), rec.normal))
    return jnp.sum(reentered & (cosine >= 0.01)), jnp.sum(reentered & (cosine < 0.01))
