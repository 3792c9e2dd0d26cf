"""A change of frame by declared field kinds: points move and turn, vectors only turn.

``world.prepare`` moves the whole scene into the camera's frame (origin at ``lookfrom``, axes
``u, v, w``): a point ``x`` becomes ``R (x - origin)``, a vector ``R x``, and a scalar (a radius,
a colour) stays as it is. Which a field is, is declared once, where the field is declared::

    center: jax.Array = frames.point()
    radius: jax.Array = frames.scalar()

so that a field added to the camera or to a shape is either moved correctly or refused by name
(``to_frame`` raises for a traced field that declares nothing), never left in world coordinates
without a word. Static fields (``metadata={"static": True}``) are not touched.
"""

from __future__ import annotations

import dataclasses

import numpy as np

POINT, VECTOR, SCALAR = "point", "vector", "scalar"


def point(**kwargs):
    """A dataclass field holding positions ``[..., 3]``."""
    return dataclasses.field(metadata={"frame": POINT}, **kwargs)


def vector(**kwargs):
    """A dataclass field holding directions or offsets ``[..., 3]``."""
    return dataclasses.field(metadata={"frame": VECTOR}, **kwargs)


def scalar(**kwargs):
    """A dataclass field that no change of frame affects (lengths, colours, indices)."""
    return dataclasses.field(metadata={"frame": SCALAR}, **kwargs)


def frame_of(cls, name: str) -> str:
    """``"point"``, ``"vector"`` or ``"scalar"`` for field ``name`` of dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            kind = f.metadata.get("frame")
            if kind not in (POINT, VECTOR, SCALAR):
                raise TypeError(
                    f"{cls.__name__}.{name}: declare it frames.point(), frames.vector() or "
                    "frames.scalar(), so a change of frame knows what to do with it"
                )
            return kind
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def to_frame(obj, rotation, origin, cast=None):
    """``obj`` (a dataclass of arrays) in the frame whose axes are the rows of ``rotation`` and
    whose origin is ``origin`` (world coordinates), each leaf passed through ``cast`` (default:
    kept as computed).

    Given NumPy ``rotation`` and ``origin`` it computes in float64 NumPy on the host: this is
    the step float32 cannot do (``world.prepare``). Given JAX arrays it computes in their own
    type with JAX operations, so that a gradient goes through the change of frame
    (``differentiable.camera_and_world``)."""
    host = isinstance(rotation, np.ndarray) and isinstance(origin, np.ndarray)
    cast = (lambda x: x) if cast is None else cast
    changes = {}
    for f in dataclasses.fields(obj):
        if f.metadata.get("static"):
            continue
        x = getattr(obj, f.name)
        x = np.asarray(x, np.float64) if host else x
        kind = frame_of(type(obj), f.name)
        if kind == POINT:
            x = (x - origin) @ rotation.T
        elif kind == VECTOR:
            x = x @ rotation.T
        changes[f.name] = cast(x)
    return dataclasses.replace(obj, **changes)


__all__ = ["POINT", "SCALAR", "VECTOR", "frame_of", "point", "scalar", "to_frame", "vector"]
