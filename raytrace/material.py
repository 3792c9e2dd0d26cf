"""Materials: how a ray that hits a surface scatters (or is absorbed).

The book's ``material`` class hierarchy becomes a closed, tagged set (pbrt's habit): every sphere
carries a ``kind`` code and the parameters of all three kinds in a struct of arrays. ``scatter``
computes only the kinds a scene contains; which those are is static, decided when the kernel is
traced, so a scene without glass does no Fresnel work at all.

* **Lambertian(albedo)**: direction ``normal + random_unit_vector()``, which is cosine-distributed
  about the normal; a direction that (almost) cancels becomes the normal.
* **Metal(albedo, fuzz)**: mirror reflection perturbed by ``fuzz`` times a random unit vector;
  absorbed when the perturbation pushes it below the surface.
* **Dielectric(refraction_index)**: Snell refraction, or reflection when refraction is impossible
  (total internal reflection) or by chance with Schlick's reflectance.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from .sampling import unit_vector_from_uniform
from .sphere import HitRecord
from .vec import dot, near_zero, unit

LAMBERTIAN, METAL, DIELECTRIC = 0, 1, 2
KIND_NAMES = ("lambertian", "metal", "dielectric")


class Materials(NamedTuple):
    """Per-sphere material parameters, ``n`` spheres: ``kind: [n]`` int32 (``LAMBERTIAN``,
    ``METAL`` or ``DIELECTRIC``), ``albedo: [n, 3]``, ``fuzz: [n]`` (already ``min(fuzz, 1)``),
    ``refraction_index: [n]``. Parameters of the other kinds are ignored."""

    kind: jax.Array
    albedo: jax.Array
    fuzz: jax.Array
    refraction_index: jax.Array


class Scattered(NamedTuple):
    """``direction: [3]`` of the scattered ray, ``attenuation: [3]``, ``scattered``: False when
    the ray was absorbed; ``refracted``: True when it crossed the surface (so the next ray knows
    which side of it it travels on without asking a rounded dot product)."""

    direction: jax.Array
    attenuation: jax.Array
    scattered: jax.Array
    refracted: jax.Array = False


def reflect(v: ArrayLike, n: ArrayLike) -> jax.Array:
    """Mirror ``v`` about the unit normal ``n``: ``v - 2 (v·n) n``."""
    v, n = jnp.asarray(v), jnp.asarray(n)
    return v - 2 * dot(v, n)[..., None] * n


def refract(uv: ArrayLike, n: ArrayLike, etai_over_etat: ArrayLike) -> jax.Array:
    """Snell's law for a unit direction ``uv`` through a surface with unit normal ``n`` (facing
    ``uv``), split into the parts perpendicular and parallel to ``n``."""
    uv, n = jnp.asarray(uv), jnp.asarray(n)
    etai_over_etat = jnp.asarray(etai_over_etat)
    cos_theta = jnp.minimum(dot(-uv, n), 1.0)
    r_out_perp = etai_over_etat[..., None] * (uv + cos_theta[..., None] * n)
    r_out_parallel = -jnp.sqrt(jnp.abs(1.0 - dot(r_out_perp, r_out_perp)))[..., None] * n
    return r_out_perp + r_out_parallel


def reflectance(cosine: ArrayLike, refraction_index: ArrayLike) -> jax.Array:
    """Schlick's approximation of the Fresnel reflectance. As the book does, ``refraction_index``
    here is the *ratio* ``ri`` used for refraction, not the material's own index."""
    r0 = ((1 - refraction_index) / (1 + refraction_index)) ** 2
    return r0 + (1 - r0) * (1 - cosine) ** 5


def scatter_lambertian(direction_sample: jax.Array, rec: HitRecord, albedo: jax.Array) -> Scattered:
    """``direction_sample`` is a random unit vector."""
    scatter_direction = rec.normal + direction_sample
    # A sample (almost) opposite the normal would give a zero direction: use the normal instead.
    scatter_direction = jnp.where(near_zero(scatter_direction), rec.normal, scatter_direction)
    return Scattered(scatter_direction, albedo, jnp.bool_(True), jnp.bool_(False))


def scatter_metal(
    direction_sample: jax.Array, ray_direction: jax.Array, rec: HitRecord, albedo, fuzz
) -> Scattered:
    """``direction_sample`` is a random unit vector; ``fuzz`` is at most 1."""
    reflected = unit(reflect(ray_direction, rec.normal)) + fuzz * direction_sample
    return Scattered(reflected, albedo, dot(reflected, rec.normal) > 0, jnp.bool_(False))


def scatter_dielectric(
    u: jax.Array, ray_direction: jax.Array, rec: HitRecord, refraction_index
) -> Scattered:
    """``u`` is uniform in [0, 1): the chance of reflecting instead of refracting."""
    ri = jnp.where(rec.front_face, 1.0 / refraction_index, refraction_index)
    unit_direction = unit(ray_direction)
    cos_theta = jnp.minimum(dot(-unit_direction, rec.normal), 1.0)
    sin_theta = jnp.sqrt(jnp.maximum(0.0, 1.0 - cos_theta * cos_theta))
    cannot_refract = ri * sin_theta > 1.0
    reflects = cannot_refract | (reflectance(cos_theta, ri) > u)
    direction = jnp.where(
        reflects, reflect(unit_direction, rec.normal), refract(unit_direction, rec.normal, ri)
    )
    return Scattered(direction, jnp.ones_like(unit_direction), jnp.bool_(True), ~reflects)


def scatter(
    key: jax.Array,
    materials: Materials,
    ray_direction: jax.Array,
    rec: HitRecord,
    kinds: tuple[bool, bool, bool] = (True, True, True),
) -> Scattered:
    """Scatter one ray at ``rec`` by the material of the sphere it hit.

    ``kinds`` (static) says which of lambertian, metal and dielectric the scene contains; the
    others are not computed at all. Lambertian and metal share one random unit vector (a ray meets
    only one material), and the dielectric its own uniform number.
    """
    index = jnp.maximum(rec.index, 0)
    kind = materials.kind[index]
    albedo = materials.albedo[index]
    dtype = ray_direction.dtype
    options: list[tuple[int, Scattered]] = []
    # One draw from the key: two numbers for a random unit vector, one for the Fresnel choice.
    needs_vector = kinds[LAMBERTIAN] or kinds[METAL]
    u = jax.random.uniform(key, (2 * needs_vector + kinds[DIELECTRIC],), dtype)
    if needs_vector:
        sample = unit_vector_from_uniform(u[:2])
    if kinds[LAMBERTIAN]:
        options.append((LAMBERTIAN, scatter_lambertian(sample, rec, albedo)))
    if kinds[METAL]:
        fuzz = materials.fuzz[index]
        options.append((METAL, scatter_metal(sample, ray_direction, rec, albedo, fuzz)))
    if kinds[DIELECTRIC]:
        ri = materials.refraction_index[index]
        options.append((DIELECTRIC, scatter_dielectric(u[-1], ray_direction, rec, ri)))
    if not options:
        raise ValueError("scatter needs at least one material kind present")
    _, result = options[-1]
    for code, option in reversed(options[:-1]):
        result = jax.tree.map(lambda a, b, c=code: jnp.where(kind == c, a, b), option, result)
    return result


__all__ = [
    "DIELECTRIC",
    "KIND_NAMES",
    "LAMBERTIAN",
    "METAL",
    "Materials",
    "Scattered",
    "reflect",
    "reflectance",
    "refract",
    "scatter",
    "scatter_dielectric",
    "scatter_lambertian",
    "scatter_metal",
]
