"""Spheres as a struct of arrays, and a ray-sphere test that float32 can trust.

A ray ``P(t) = o + t d`` meets the sphere ``|P - c|² = r²`` where
``a t² - 2 h t + c' = 0`` with ``a = d·d``, ``h = d·(c - o)``, ``c' = |c - o|² - r²``.

Two float32 traps, and how this module avoids them:

* **Far small spheres.** The textbook discriminant ``h² - a c'`` subtracts two numbers of size
  ``|c - o|⁴`` to find something of size ``r²``: a sphere of radius 1 at distance 1e4 loses all its
  digits and gets false hits (or misses). Instead we measure the ray's closest approach directly,
  ``l = (c - o) - (h / a) d``, and use ``h² - a c' = a (r² - |l|²)`` (Ray Tracing Gems, ch. 7).
  The roots then come from ``q = h + sign(h) sqrt(disc)`` as ``q / a`` and ``c' / q``, never as a
  difference of nearly equal numbers.
* **Self-hits ("acne").** A scattered ray starts on the sphere it left, where the near root is 0
  plus rounding noise, which ``t_min = 0.001`` does not always reject (the radius-1000 ground at
  grazing angles). We know which sphere the ray left, so we do not ask the quadratic: a ray that
  leaves outward cannot meet that (convex) sphere again, and one that goes inward meets it only at
  the far root ``q / a``, which has no cancellation.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .ray import Ray, at
from .vec import dot

T_MIN = 0.001
"""The book's lower bound on ``t``: hits closer than this are ignored."""


class Spheres(NamedTuple):
    """``n`` spheres: ``center: [n, 3]``, ``radius: [n]``."""

    center: jax.Array
    radius: jax.Array


class HitRecord(NamedTuple):
    """The closest hit of one ray (leading batch axes allowed).

    ``hit``: whether anything was hit; ``t``: its ray parameter (``inf`` on a miss); ``p``: the
    point; ``normal``: unit normal facing *against* the ray; ``front_face``: whether the ray came
    from outside; ``index``: which sphere (-1 on a miss).
    """

    hit: jax.Array
    t: jax.Array
    p: jax.Array
    normal: jax.Array
    front_face: jax.Array
    index: jax.Array


def sphere_t(spheres: Spheres, ray: Ray, left: jax.Array, t_min: float = T_MIN) -> jax.Array:
    """For one ray, the nearest ``t > t_min`` on each sphere, ``[n]`` (``inf`` where none).

    ``left`` is the index of the sphere the ray starts on (-1 for a camera ray).
    """
    d = ray.direction
    oc = spheres.center - ray.origin  # [n, 3]
    a = dot(d, d)
    h = oc @ d  # [n]
    r2 = spheres.radius * spheres.radius
    closest = oc - (h / a)[:, None] * d  # the perpendicular from the centre to the line
    disc = a * (r2 - dot(closest, closest))
    sqrtd = jnp.sqrt(jnp.where(disc > 0, disc, 0.0))  # double-where: no NaN, no NaN gradient
    q = h + jnp.where(h >= 0, sqrtd, -sqrtd)
    c = dot(oc, oc) - r2
    safe_q = jnp.where(q == 0, 1.0, q)
    t_a = q / a
    t_b = jnp.where(q == 0, jnp.inf, c / safe_q)
    near = jnp.minimum(t_a, t_b)
    far = jnp.maximum(t_a, t_b)
    t = jnp.where(near > t_min, near, jnp.where(far > t_min, far, jnp.inf))
    t = jnp.where(disc >= 0, t, jnp.inf)

    # The sphere this ray leaves: only an inward ray (h > 0) meets it, at the far root q / a.
    is_left = jnp.arange(spheres.radius.shape[0]) == left
    t_left = jnp.where((h > 0) & (disc >= 0) & (t_a > t_min), t_a, jnp.inf)
    return jnp.where(is_left, t_left, t)


def hit_spheres(spheres: Spheres, ray: Ray, left: jax.Array, t_min: float = T_MIN) -> HitRecord:
    """The closest hit of one ray among all spheres (the book's ``hittable_list::hit``)."""
    t_all = sphere_t(spheres, ray, left, t_min)
    index = jnp.argmin(t_all)
    t = t_all[index]
    hit = jnp.isfinite(t)
    t_safe = jnp.where(hit, t, 0.0)
    p = at(ray, t_safe)
    center = spheres.center[index]
    radius = spheres.radius[index]
    # p - center as (o - center) + t d keeps its digits when both are far from the origin.
    outward_normal = ((ray.origin - center) + t_safe * ray.direction) / radius
    front_face = dot(ray.direction, outward_normal) < 0
    normal = jnp.where(front_face, outward_normal, -outward_normal)
    return HitRecord(hit, t, p, normal, front_face, jnp.where(hit, index, -1).astype(jnp.int32))


__all__ = ["T_MIN", "HitRecord", "Spheres", "hit_spheres", "sphere_t"]
