"""Spheres as a struct of arrays, and a ray-sphere test that float32 can trust.

A ray ``P(t) = o + t d`` meets the sphere ``|P - c|² = r²`` where
``a t² - 2 h t + c' = 0`` with ``a = d·d``, ``h = d·(c - o)``, ``c' = |c - o|² - r²``.

Two float32 traps, and how this module avoids them:

* **Far small spheres.** The textbook discriminant ``h² - a c'`` subtracts two numbers of size
  ``|c - o|⁴`` to find something of size ``r²``: a sphere of radius 1 at distance 1e4 loses all its
  digits and gets false hits (or misses). Instead we measure the ray's closest approach directly,
  ``l = (c - o) - (h / a) d``, and use ``h² - a c' = a (r² - |l|²)`` (Ray Tracing Gems, ch. 7).
  The roots are ``s -+ sqrt(disc / a)`` about the closest approach ``s = h / a``; their absolute
  error, about float32's epsilon times the distance to the centre, is what the data allows.
* **Self-hits ("acne").** A scattered ray starts on the sphere it left, where the near root is 0
  plus rounding noise, which ``t_min = 0.001`` does not always reject (the radius-1000 ground at
  grazing angles). We know which sphere the ray left, so we do not ask the quadratic: a ray that
  leaves outward cannot meet that (convex) sphere again, and one that goes inward meets it only at
  the far root, ``t = 2 h / a`` for an origin on the surface.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from . import frames
from .hittable import T_MIN, HitRecord, Interval, ShapeKind, register_shape
from .ray import Ray
from .vec import dot, unit


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Spheres:
    """``n`` spheres: ``center: [n, 3]``, ``radius: [n]``. A :class:`~raytrace.hittable.Shape`."""

    center: jax.Array = frames.point()
    radius: jax.Array = frames.scalar()

    def nearest(self, ray: Ray, interval: Interval, leaving, inside, naive: bool):
        return nearest(self, ray, leaving, interval.t_min, naive=naive, inside=inside,
                       t_max=interval.t_max)  # fmt: skip

    def surface(self, ray: Ray, t, p, index, leaving, interval: Interval, naive: bool):
        return _surface(self, ray, t, p, index, leaving, interval.t_min, naive)


@dataclasses.dataclass(frozen=True)
class Sphere:
    """One sphere of a scene (host side, Python floats): the scene file's ``spheres[i]``."""

    center: tuple[float, float, float] = dataclasses.field(metadata={"check": "vec3"})
    radius: float = dataclasses.field(metadata={"check": "positive"})
    material: object = dataclasses.field(metadata={"check": "material"})


def sphere_t(
    spheres: Spheres,
    ray: Ray,
    left: jax.Array,
    t_min: float = T_MIN,
    *,
    naive: bool = False,
    inside: jax.Array | None = None,
    t_max: float = jnp.inf,
    ids: jax.Array | None = None,
) -> jax.Array:
    """For one ray, the nearest ``t`` in ``(t_min, t_max)`` on each sphere, ``[n]`` (``inf``
    where none).

    ``left`` is the index of the sphere the ray leaves, the one it starts on (-1 for a camera
    ray); ``inside``, whether the ray travels into it, as the scatter that made the ray knows (by
    default it is read off the direction, ``h > 0``, which rounding can get wrong for grazing
    rays). Written on coordinate arrays (``center[:, 0]``, ...) so that, vmapped over a wavefront
    of rays, XLA fuses the whole test into one loop over ``[rays, spheres]``. ``naive=True`` is
    the book's own test, without either fix (to show, in float32, what they fix). ``ids: [n]``,
    the numbers ``left`` is compared with (default ``0 .. n - 1``): a cluster of the
    acceleration structure passes its spheres' numbers in the world, and needs no search for
    the one the ray leaves.
    """
    if naive:
        t = naive_sphere_t(spheres, ray, t_min)
    else:
        near, far, hits_line, h = roots(spheres.center, spheres.radius, ray)
        t = jnp.where(near > t_min, near, far)
        # The sphere this ray leaves: only an inward ray meets it, at the far root.
        inward = h > 0 if inside is None else inside
        ids = jnp.arange(spheres.radius.shape[-1]) if ids is None else ids
        leaves = ids == left
        t = jnp.where(leaves, jnp.where(inward, far, jnp.inf), t)
        t = jnp.where(hits_line & (t > t_min), t, jnp.inf)
    return jnp.where(t < t_max, t, jnp.inf)


def roots(center: jax.Array, radius: jax.Array, ray: Ray):
    """``(near, far, hits_line, h)`` for one ray against spheres ``center: [..., 3]``,
    ``radius: [...]``: the two roots of the quadratic (equal to the closest approach when the
    line misses, ``hits_line`` False), and ``h = d·(c - o)``, positive when the centre is ahead."""
    (ox, oy, oz), (dx, dy, dz) = _xyz(ray.origin), _xyz(ray.direction)
    ocx, ocy, ocz = _xyz(center)
    ocx, ocy, ocz = ocx - ox, ocy - oy, ocz - oz
    inv_a = 1.0 / (dx * dx + dy * dy + dz * dz)
    h = dx * ocx + dy * ocy + dz * ocz
    s = h * inv_a  # t of the closest approach to the centre
    # The closest approach itself, as a vector: its length is accurate even for far spheres.
    lx, ly, lz = ocx - s * dx, ocy - s * dy, ocz - s * dz
    disc = radius * radius - (lx * lx + ly * ly + lz * lz)  # (h^2 - a c) / a, no cancellation
    # The double-where pattern: sqrt never sees a negative or zero argument, so neither the
    # value nor its gradient is ever NaN (sqrt's slope is infinite at 0, as for a tangent ray).
    positive = disc > 0
    half_chord = jnp.where(positive, jnp.sqrt(jnp.where(positive, disc, 1.0) * inv_a), 0.0)
    return s - half_chord, s + half_chord, disc >= 0, h


def naive_sphere_t(spheres: Spheres, ray: Ray, t_min: float = T_MIN) -> jax.Array:
    """The book's ``sphere::hit``: ``disc = h² - a c``, then ``(h ∓ sqrt(disc)) / a``."""
    oc = spheres.center - ray.origin
    a = dot(ray.direction, ray.direction)
    h = oc @ ray.direction
    c = dot(oc, oc) - spheres.radius * spheres.radius
    disc = h * h - a * c
    sqrtd = jnp.sqrt(jnp.where(disc > 0, disc, 0.0))
    near, far = (h - sqrtd) / a, (h + sqrtd) / a
    t = jnp.where(near > t_min, near, far)
    return jnp.where((disc >= 0) & (t > t_min), t, jnp.inf)


def _xyz(v):
    v = jnp.asarray(v)
    return v[..., 0], v[..., 1], v[..., 2]


BLOCK = 32
"""Spheres per block when ``nearest`` looks for the index of the nearest one."""


def _first_index(t_all: jax.Array, t: jax.Array) -> jax.Array:
    """The first index where ``t_all == t`` (a min over integers vectorises; argmin does not)."""
    n = t_all.shape[-1]
    return jnp.min(jnp.where(t_all == t, jnp.arange(n, dtype=jnp.int32), n))


def nearest(
    spheres: Spheres, ray: Ray, left, t_min=T_MIN, *, naive=False, inside=None, t_max=jnp.inf
):
    """``(t, index)`` of the nearest sphere along one ray (``t = inf`` on a miss).

    With many spheres, finding *which* sphere is nearest costs as much as the test itself if it
    takes a second pass over all of them. So the spheres are taken in blocks of ``BLOCK``: one
    pass finds each block's nearest ``t`` (a plain float min, which vectorises), and only the
    winning block is tested again to find the sphere.
    """
    options = {"naive": naive, "inside": inside, "t_max": t_max}
    t_all = sphere_t(spheres, ray, left, t_min, **options)
    n = t_all.shape[-1]
    n_blocks = n // BLOCK
    if n_blocks < 2:
        t = jnp.min(t_all)
        return t, _first_index(t_all, t)
    block_min = jnp.min(t_all[: n_blocks * BLOCK].reshape(n_blocks, BLOCK), axis=-1)
    rest = t_all[n_blocks * BLOCK :]
    t = jnp.minimum(jnp.min(block_min), jnp.min(rest, initial=jnp.inf))
    block = jnp.minimum(_first_index(block_min, t), n_blocks - 1)
    start = block * BLOCK
    again = Spheres(
        jax.lax.dynamic_slice_in_dim(spheres.center, start, BLOCK),
        jax.lax.dynamic_slice_in_dim(spheres.radius, start, BLOCK),
    )
    t_block = sphere_t(again, ray, left - start, t_min, **options)
    index = start + _first_index(t_block, jnp.min(t_block))
    if rest.shape[-1]:
        in_rest = jnp.min(rest) < jnp.min(block_min)
        index = jnp.where(in_rest, n_blocks * BLOCK + _first_index(rest, t), index)
    return t, index


def _surface(spheres: Spheres, ray: Ray, t, p, index, left, t_min, naive):
    """``(outward_normal, front_face)`` at the point ``p = at(ray, t)`` of sphere ``index``."""
    center = spheres.center[index]
    radius = spheres.radius[index]
    if naive:  # the book: the normal from the radius, the side from a dot product
        outward_normal = (p - center) / radius
        return outward_normal, dot(ray.direction, outward_normal) < 0
    # The unit normal of the very point the next ray starts from: a Lambertian bounce
    # normal + unit vector then never points into the sphere it leaves, however far away.
    # (A miss has no point: keep its made-up normal finite.)
    outward_normal = unit(jnp.where(t < jnp.inf, p - center, jnp.ones_like(p)))
    # The side from the root taken, not from the sign of a dot product that rounds to 0
    # for tangent hits: the near root is the outside; the far root, or the sphere the ray
    # leaves (only ever met from inside), is the inside.
    near, _, _, _ = roots(center, radius, ray)
    return outward_normal, (index != left) & (near > t_min)


def hit_spheres(
    spheres: Spheres,
    ray: Ray,
    left: jax.Array,
    t_min: float = T_MIN,
    *,
    naive: bool = False,
    inside: jax.Array | None = None,
) -> HitRecord:
    """The closest hit of one ray among spheres alone (the world's ``hittable.nearest_hit``
    with spheres only); ``left`` and ``inside`` as for ``sphere_t``."""
    from .hittable import nearest_hit

    return nearest_hit((spheres,), ray, Interval(t_min), left, inside, naive)


def _pack(spheres: list) -> Spheres:
    import numpy as np

    centers = np.array([s.center for s in spheres], np.float64).reshape(-1, 3)
    return Spheres(centers, np.array([s.radius for s in spheres], np.float64))


SPHERES = register_shape(ShapeKind("spheres", Sphere, Spheres, _pack))


__all__ = [
    "BLOCK",
    "SPHERES",
    "T_MIN",
    "HitRecord",
    "Sphere",
    "Spheres",
    "hit_spheres",
    "naive_sphere_t",
    "nearest",
    "roots",
    "sphere_t",
]
