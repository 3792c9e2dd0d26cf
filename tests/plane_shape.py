"""An example of a new shape kind, all in one module: infinite planes.

What a shape kind provides (see ``raytrace.hittable``): the kernel's struct of arrays with each
field's frame declared, the two methods of ``hittable.Shape``, a host dataclass whose fields are
the scene-file keys, and a table entry. ``tests/test_kinds.py`` registers it and renders it;
nothing in ``world``, ``trace`` or ``render`` knows about planes.
"""

import dataclasses

import jax
import jax.numpy as jnp

from raytrace import frames
from raytrace.hittable import ShapeKind
from raytrace.vec import dot, unit


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Planes:
    """``n`` planes through ``point: [n, 3]`` with normal ``normal: [n, 3]``."""

    point: jax.Array = frames.point()
    normal: jax.Array = frames.vector()

    def nearest(self, ray, interval, leaving, inside, naive):
        denom = self.normal @ ray.direction
        t = jnp.sum((self.point - ray.origin) * self.normal, axis=-1) / denom
        ok = (denom != 0) & (t > interval.t_min) & (t < interval.t_max)
        ok &= jnp.arange(t.shape[0]) != leaving  # a ray never meets the plane it leaves again
        t = jnp.where(ok, t, jnp.inf)
        best = jnp.min(t)
        return best, jnp.argmin(t).astype(jnp.int32)

    def surface(self, ray, t, p, index, leaving, interval, naive):
        outward = unit(self.normal[index])
        return outward, dot(ray.direction, outward) < 0


@dataclasses.dataclass(frozen=True)
class Plane:
    point: tuple = dataclasses.field(metadata={"check": "vec3"})
    normal: tuple = dataclasses.field(metadata={"check": "vec3"})
    material: object = dataclasses.field(metadata={"check": "material"})


PLANES = ShapeKind("planes", Plane, Planes)
