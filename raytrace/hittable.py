"""What a shape must provide, and the nearest hit among every shape (the book's ``hittable.h``).

The book has an abstract ``hittable`` with one method, ``hit(r, ray_t, rec)``, a ``hit_record``,
and a ``hittable_list`` that asks each member in turn. Here a *shape kind* (spheres, ...) is a
struct of arrays of all the scene's primitives of that kind, a pytree that implements
:class:`Shape`, and the world holds one per kind present. ``nearest_hit`` is the list.

**The contract of the nearest-hit query** (what an acceleration structure must keep):

``nearest_hit(shapes, ray, interval, leaving, inside, naive) -> HitRecord`` for *one* ray
(vmap it for many), where

* ``shapes`` is the world's tuple of shape arrays, one :class:`Shape` per kind, in the order of
  the shape table (``SHAPES``); primitive ``k`` of the whole world is numbered by that order
  (all spheres first, then the next kind, ...), and that number indexes the material arrays;
* ``interval`` is ``Interval(t_min, t_max)``: only hits with ``t_min < t < t_max`` count;
* ``leaving`` is the number of the primitive the ray starts on (-1 for a camera ray), and
  ``inside`` whether the ray travels into it (None: let the shape read it off the direction).
  A shape must not report the primitive a ray leaves unless the ray goes *into* it (no
  self-hits); this is what keeps float32 renders free of acne;
* the result is the hit with the smallest ``t``; ties go to the lowest number; on a miss
  ``hit`` is False, ``t`` is ``inf``, ``index`` is -1 and the other fields are finite;
* ``naive`` (static) asks every shape for the book's own, float-naive test (see ``sphere``).

It is pure and traceable: no Python control flow on traced values, no side effects, and the
same inputs give the same bits. ``World.nearest`` names the function ``trace.bounce`` calls, so
an accelerated query with this signature replaces it without touching the renderer.

**A new shape kind** is one module: a frozen dataclass of arrays registered as a pytree, whose
fields are marked with ``frames.point()``, ``frames.vector()`` or ``frames.scalar()`` (so
``world.prepare`` can move them into the camera's frame), with the two methods of
:class:`Shape`; a host-side dataclass for the scene file; and one ``register_shape`` call.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp

from .ray import Ray, at

T_MIN = 0.001
"""The book's lower bound on ``t``: hits closer than this are ignored."""


class Interval(NamedTuple):
    """The open range of ray parameters a hit may have: ``t_min < t < t_max``."""

    t_min: Any = T_MIN
    t_max: Any = float("inf")


class HitRecord(NamedTuple):
    """The closest hit of one ray (leading batch axes allowed).

    ``hit``: whether anything was hit; ``t``: its ray parameter (``inf`` on a miss); ``p``: the
    point; ``normal``: unit normal facing *against* the ray; ``front_face``: whether the ray came
    from outside; ``index``: which primitive, numbered over the whole world (-1 on a miss).
    """

    hit: jax.Array
    t: jax.Array
    p: jax.Array
    normal: jax.Array
    front_face: jax.Array
    index: jax.Array


class Shape(Protocol):
    """``n`` primitives of one kind as a struct of arrays (leading axis ``n``).

    ``leaving`` below is the primitive number *within this kind* (-1: none of these).
    """

    def nearest(
        self, ray: Ray, interval: Interval, leaving: jax.Array, inside, naive: bool
    ) -> tuple[jax.Array, jax.Array]:
        """``(t, index)`` of this kind's nearest hit in ``interval`` (``inf``, any index on a
        miss); a tie goes to the lowest index."""

    def surface(
        self, ray: Ray, t: jax.Array, p: jax.Array, index: jax.Array, leaving: jax.Array,
        interval: Interval, naive: bool,
    ) -> tuple[jax.Array, jax.Array]:  # fmt: skip
        """``(outward_normal, front_face)`` at the point ``p = at(ray, t)`` of primitive
        ``index``: the unit normal pointing out of the surface and whether the ray came from
        outside. Called with any ``index`` on a miss: the result must then be finite."""


@dataclasses.dataclass(frozen=True)
class ShapeKind:
    """One entry of the shape table.

    ``key``: the scene file's list of these (``"spheres"``); ``host``: the frozen dataclass a
    :class:`~raytrace.scene.Scene` holds for one primitive (its fields other than ``material``
    are the scene-file keys, each with a ``check`` in its field metadata, see ``validate``);
    ``arrays``: the :class:`Shape` class; ``pack(objects) -> arrays``: the host primitives as
    float64 NumPy arrays (the default stacks each field of ``arrays`` from the host field of the
    same name).
    """

    key: str
    host: type
    arrays: type
    pack: Callable[[list], Any] | None = None

    def to_arrays(self, objects: list):
        if self.pack is not None:
            return self.pack(objects)
        import numpy as np

        return self.arrays(
            **{
                f.name: np.array([getattr(o, f.name) for o in objects], np.float64).reshape(
                    (len(objects),) + (3,) * (f.metadata.get("frame") in ("point", "vector"))
                )
                for f in dataclasses.fields(self.arrays)
            }
        )


SHAPES: dict[str, ShapeKind] = {}
"""The shape table, by scene-file key, in the order primitives are numbered."""


def register_shape(kind: ShapeKind) -> ShapeKind:
    """Add a shape kind to the table (after those already there); returns it."""
    if kind.key in SHAPES and SHAPES[kind.key] != kind:
        raise ValueError(f"shape kind {kind.key!r} is already registered")
    SHAPES[kind.key] = kind
    return kind


def unregister_shape(key: str) -> None:
    """Take a shape kind out of the table (for tests that register one of their own)."""
    SHAPES.pop(key)


def shape_kind_of(obj) -> ShapeKind:
    """The table entry whose host class ``obj`` is."""
    for kind in SHAPES.values():
        if type(obj) is kind.host:
            return kind
    raise TypeError(f"not a registered shape: {obj!r}")


def count(shape) -> int:
    """How many primitives a shape's arrays hold (the leading axis of its first field)."""
    return jax.tree.leaves(shape)[0].shape[0]


def nearest_hit(
    shapes: tuple, ray: Ray, interval: Interval, leaving, inside=None, naive: bool = False
) -> HitRecord:
    """The nearest hit of one ray among every shape (the book's ``hittable_list::hit``); see the
    module docstring for the contract."""
    leaving = jnp.asarray(leaving, jnp.int32)
    found = []  # (shape, t, local index, local leaving, offset)
    offset = 0
    for shape in shapes:
        n = count(shape)
        if len(shapes) == 1:
            local = leaving
        else:  # the number within this kind, or -1 for a primitive of another kind
            local = jnp.where((leaving >= offset) & (leaving < offset + n), leaving - offset, -1)
        t, index = shape.nearest(ray, interval, local, inside, naive)
        found.append((shape, t, index, local, offset))
        offset += n
    t = found[0][1]
    for _, t_k, _, _, _ in found[1:]:
        t = jnp.minimum(t, t_k)
    hit = t < jnp.inf
    p = at(ray, jnp.where(hit, t, 0.0))
    normal = front_face = index = None
    for shape, t_k, index_k, local, offset in reversed(found):  # the first kind wins a tie
        n_k, front_k = shape.surface(ray, t_k, p, index_k, local, interval, naive)
        global_k = index_k + offset if offset else index_k
        if normal is None:
            normal, front_face, index = n_k, front_k, global_k
        else:
            mine = t_k == t
            normal = jnp.where(mine, n_k, normal)
            front_face = jnp.where(mine, front_k, front_face)
            index = jnp.where(mine, global_k, index)
    normal = jnp.where(front_face, normal, -normal)
    return HitRecord(hit, t, p, normal, front_face, jnp.where(hit, index, -1).astype(jnp.int32))


__all__ = [
    "SHAPES",
    "T_MIN",
    "HitRecord",
    "Interval",
    "Shape",
    "ShapeKind",
    "count",
    "nearest_hit",
    "register_shape",
    "shape_kind_of",
    "unregister_shape",
]
