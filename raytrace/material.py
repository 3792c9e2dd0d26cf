"""Materials: how a ray that hits a surface scatters (or is absorbed).

The book's three materials, each declared once in the material table (``kinds``): its scene-file
fields (the host dataclass), its ``scatter`` and the random numbers that reads.

* **Lambertian(albedo)**: direction ``normal + random_unit_vector()``, which is cosine-distributed
  about the normal; a direction that (almost) cancels becomes the normal.
* **Metal(albedo, fuzz)**: mirror reflection perturbed by ``min(fuzz, 1)`` times a random unit
  vector; absorbed when the perturbation pushes it below the surface.
* **Dielectric(refraction_index)**: Snell refraction, or reflection when refraction is impossible
  (total internal reflection) or by chance with Schlick's reflectance; its ``chance`` is the
  probability of the option taken (``R`` or ``1 - R``), which a gradient needs (``kinds``).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from .hittable import HitRecord
from .kinds import MaterialKind, Samples, Scattered, register_material
from .vec import dot, near_zero, unit

Vec3 = tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class Lambertian:
    albedo: Vec3 = dataclasses.field(metadata={"check": "color"})


@dataclasses.dataclass(frozen=True)
class Metal:
    albedo: Vec3 = dataclasses.field(metadata={"check": "color"})
    fuzz: float = dataclasses.field(default=0.0, metadata={"check": "nonnegative"})


@dataclasses.dataclass(frozen=True)
class Dielectric:
    # fill 1: the index other kinds' primitives carry, harmless in 1 / refraction_index
    refraction_index: float = dataclasses.field(metadata={"check": "positive", "fill": 1.0})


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
    # The chance of reflecting: 1 under total internal reflection, else Schlick's.
    p_reflect = jnp.where(cannot_refract, 1.0, reflectance(cos_theta, ri))
    reflects = cannot_refract | (p_reflect > u)
    direction = jnp.where(
        reflects, reflect(unit_direction, rec.normal), refract(unit_direction, rec.normal, ri)
    )
    chance = jnp.where(reflects, p_reflect, 1.0 - p_reflect)  # of the option taken
    return Scattered(direction, jnp.ones_like(unit_direction), jnp.bool_(True), ~reflects, chance)


def _lambertian(samples: Samples, ray_direction, rec: HitRecord, params) -> Scattered:
    return scatter_lambertian(samples.unit_vector, rec, params["albedo"])


def _metal(samples: Samples, ray_direction, rec: HitRecord, params) -> Scattered:
    fuzz = jnp.minimum(params["fuzz"], 1.0)  # the book clamps fuzz to 1
    return scatter_metal(samples.unit_vector, ray_direction, rec, params["albedo"], fuzz)


def _dielectric(samples: Samples, ray_direction, rec: HitRecord, params) -> Scattered:
    return scatter_dielectric(samples.uniform, ray_direction, rec, params["refraction_index"])


LAMBERTIAN = register_material(
    MaterialKind("lambertian", Lambertian, _lambertian, None, ("unit_vector",))
)
METAL = register_material(MaterialKind("metal", Metal, _metal, None, ("unit_vector",)))
DIELECTRIC = register_material(
    MaterialKind("dielectric", Dielectric, _dielectric, None, ("uniform",))
)


__all__ = [
    "DIELECTRIC",
    "LAMBERTIAN",
    "METAL",
    "Dielectric",
    "Lambertian",
    "Metal",
    "reflect",
    "reflectance",
    "refract",
    "scatter_dielectric",
    "scatter_lambertian",
    "scatter_metal",
]
