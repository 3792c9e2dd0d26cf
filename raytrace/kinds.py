"""The table of material kinds: each kind declared once, everything else reads the table.

The book's ``material`` class hierarchy becomes a closed, tagged set (pbrt's habit). A kind is
one :class:`MaterialKind`: its scene-file name, its host dataclass (whose fields are the
scene-file keys, each with a ``check`` in its metadata, see ``validate.CHECKS``; the same fields
become the kernel's parameter arrays), its ``scatter`` and its ``emit``. From the table:

* ``scene`` parses and writes a kind's JSON object (``{"type": name, field: value, ...}``);
* ``pack`` turns the scene's materials into :class:`Materials`, one code per primitive and one
  ``[n, ...]`` array per parameter name (kinds share a name such as ``albedo``);
* ``scatter`` and ``emitted`` compute only the kinds a scene holds. Which those are is static
  (``World.kinds``), decided when the kernel is traced, so a scene without glass does no Fresnel
  work at all and one without lights no emission.

A kind's ``scatter(samples, ray_direction, rec, params) -> Scattered`` reads this primitive's
parameters from ``params`` (a dict by field name) and its random numbers from ``samples``: every
kind that asks for ``"unit_vector"`` gets the same random unit vector and every kind that asks
for ``"uniform"`` the same uniform number, since a ray meets only one material. ``emit(rec,
params) -> [3]`` is the radiance the surface sends back along the ray.

**A random choice belongs to the kind that makes it** (pbrt's ``BSDF::Sample_f`` returns its
pdf). A kind whose ``scatter`` picks between discrete options (glass: reflect with chance
``R``, else refract) says how likely the option it took was, in ``Scattered.chance``. The
renderers never ask which kind it was: the differentiable one weights the path by
``chance / stop_gradient(chance)``, 1 in value, whose derivative is the choice's score
``chance' / chance`` (see ``trace.bounce``). A kind with no discrete choice leaves it at 1: its
randomness is a direction that moves smoothly with the parameters, and automatic
differentiation follows it.

The random numbers of one scatter are drawn once, from the bounce's key (``draws``): the
renderers may draw them ahead of time and hand ``scatter`` the numbers instead of the key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import rng
from .hittable import HitRecord
from .sampling import unit_vector_from_uniform
from .validate import VECTOR_CHECKS

SAMPLES = ("unit_vector", "uniform")
"""The random numbers a kind may ask for, in the order they are drawn from the key."""


class Samples(NamedTuple):
    """The random numbers of one scatter: ``unit_vector: [3]`` and ``uniform: []`` in [0, 1)
    (None when no kind present asks for it)."""

    unit_vector: jax.Array | None
    uniform: jax.Array | None


class Scattered(NamedTuple):
    """``direction: [3]`` of the scattered ray, ``attenuation: [3]``, ``scattered``: False when
    the ray was absorbed; ``refracted``: True when it crossed the surface (so the next ray knows
    which side of it it travels on without asking a rounded dot product); ``chance``: the
    probability of the discrete option this scatter chose (1 for a kind that chooses none; see
    the module docstring)."""

    direction: jax.Array
    attenuation: jax.Array
    scattered: jax.Array
    refracted: jax.Array = False
    chance: jax.Array = 1.0


@dataclasses.dataclass(frozen=True)
class MaterialKind:
    """One entry of the table; see the module docstring. ``scatter=None``: the surface absorbs
    every ray; ``emit=None``: it sends no light of its own."""

    name: str
    host: type
    scatter: Callable[..., Scattered] | None = None
    emit: Callable[[HitRecord, dict], jax.Array] | None = None
    samples: tuple[str, ...] = ()

    def params(self) -> dict[str, tuple[tuple[int, ...], float]]:
        """``{field: (shape per primitive, fill value for primitives of other kinds)}``."""
        out = {}
        for f in dataclasses.fields(self.host):
            shape = (3,) if f.metadata.get("check") in VECTOR_CHECKS else ()
            out[f.name] = (shape, float(f.metadata.get("fill", 0.0)))
        return out


MATERIALS: dict[str, MaterialKind] = {}
"""The table, by scene-file name; a kind's code is its position here."""


def register_material(kind: MaterialKind) -> MaterialKind:
    """Add a kind at the end of the table; returns it. Its parameter names may be shared with
    other kinds only with the same shape."""
    if kind.name in MATERIALS and MATERIALS[kind.name] != kind:
        raise ValueError(f"material kind {kind.name!r} is already registered")
    for sample in kind.samples:
        if sample not in SAMPLES:
            raise ValueError(f"{kind.name}: unknown sample {sample!r} (known: {SAMPLES})")
    shapes = parameter_shapes()
    for name, (shape, _) in kind.params().items():
        if name in shapes and shapes[name][0] != shape:
            raise ValueError(f"{kind.name}.{name}: shape {shape} differs from another kind's")
    MATERIALS[kind.name] = kind
    return kind


def unregister_material(name: str) -> None:
    """Take a kind out of the table (for tests that register one of their own)."""
    MATERIALS.pop(name)


def code(name: str) -> int:
    """The kind's code in ``Materials.kind``."""
    return list(MATERIALS).index(name)


def kind_of(material) -> MaterialKind:
    """The table entry whose host class ``material`` is."""
    for kind in MATERIALS.values():
        if type(material) is kind.host:
            return kind
    raise TypeError(f"not a registered material: {material!r}")


def parameter_shapes() -> dict[str, tuple[tuple[int, ...], float]]:
    """Every parameter name in the table with its shape and fill value (first kind wins)."""
    out: dict[str, tuple[tuple[int, ...], float]] = {}
    for kind in MATERIALS.values():
        for name, spec in kind.params().items():
            out.setdefault(name, spec)
    return out


class Materials(NamedTuple):
    """Per-primitive material data, ``n`` primitives: ``kind: [n]`` int32 codes (see ``code``)
    and ``params``, one ``[n, ...]`` array per parameter name of the table. Parameters of other
    kinds hold their fill value and are ignored."""

    kind: jax.Array
    params: dict[str, jax.Array]


def pack(materials: list) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(kind codes, parameter arrays)`` of the host materials, as float64 NumPy arrays."""
    n = len(materials)
    kinds = np.array([code(kind_of(m).name) for m in materials], np.int32).reshape(n)
    params = {
        name: np.full((n, *shape), fill, np.float64)
        for name, (shape, fill) in parameter_shapes().items()
    }
    for i, m in enumerate(materials):
        for f in dataclasses.fields(m):
            params[f.name][i] = getattr(m, f.name)
    return kinds, params


def present(kinds: np.ndarray, *, every: bool = False) -> tuple[str, ...]:
    """The names of the kinds among ``kinds`` codes, in table order (``every``: all of them)."""
    codes = set(np.asarray(kinds).tolist())
    return tuple(name for i, name in enumerate(MATERIALS) if every or i in codes)


def _params_at(materials: Materials, index, names) -> dict[str, jax.Array]:
    return {name: materials.params[name][index] for name in names}


def _wanted(table: list[MaterialKind]) -> tuple[bool, bool]:
    wanted = {s for k in table if k.scatter is not None for s in k.samples}
    return "unit_vector" in wanted, "uniform" in wanted


def _table(kinds) -> list[MaterialKind]:
    kinds = tuple(MATERIALS) if kinds is None else tuple(kinds)
    if not kinds:
        raise ValueError("scatter needs at least one material kind present")
    return [MATERIALS[name] for name in kinds]


def n_draws(kinds: tuple[str, ...] | None = None) -> int:
    """How many uniform numbers one scatter among ``kinds`` (static) draws: 2 for a random unit
    vector, 1 for a uniform number, each only if a kind present asks for it."""
    vector, uniform = _wanted(_table(kinds))
    return 2 * vector + uniform


def draws(key: jax.Array, kinds: tuple[str, ...] | None = None, dtype=jnp.float32) -> jax.Array:
    """The uniform numbers ``[n_draws(kinds)]`` one scatter reads, drawn from ``key`` in one
    go: ``jax.random.uniform(key, (n,), dtype)``."""
    return rng.uniform(key, n_draws(kinds), dtype)


def scatter(
    key: jax.Array,
    materials: Materials,
    ray_direction: jax.Array,
    rec: HitRecord,
    kinds: tuple[str, ...] | None = None,
) -> Scattered:
    """Scatter one ray at ``rec`` by the material of the primitive it hit.

    ``kinds`` (static) names the kinds the scene contains (default: every kind in the table);
    the others are not computed at all. One draw from the key serves every kind present;
    ``key`` may also be those numbers themselves (``draws(key, kinds)``, drawn ahead of time).
    """
    table = _table(kinds)
    index = jnp.maximum(rec.index, 0)
    kind = materials.kind[index]
    dtype = ray_direction.dtype
    vector, uniform = _wanted(table)
    if jax.dtypes.issubdtype(jnp.result_type(key), jax.dtypes.prng_key):
        u = draws(key, kinds, dtype)
    else:
        u = jnp.asarray(key, dtype)
    samples = Samples(
        unit_vector_from_uniform(u[:2]) if vector else None, u[-1] if uniform else None
    )
    options: list[tuple[int, Scattered]] = []
    for k in table:
        params = _params_at(materials, index, k.params())
        if k.scatter is None:
            out = Scattered(ray_direction, jnp.zeros_like(ray_direction), jnp.bool_(False),
                            jnp.bool_(False))  # fmt: skip
        else:
            out = k.scatter(samples, ray_direction, rec, params)
        out = out._replace(
            refracted=jnp.asarray(out.refracted, jnp.bool_), chance=jnp.asarray(out.chance, dtype)
        )
        options.append((code(k.name), out))
    _, result = options[-1]
    for c, option in reversed(options[:-1]):
        result = jax.tree.map(lambda a, b, c=c: jnp.where(kind == c, a, b), option, result)
    return result


def emitted(materials: Materials, rec: HitRecord, kinds: tuple[str, ...]) -> jax.Array | None:
    """The radiance ``[3]`` the surface at ``rec`` emits, or None when no kind in ``kinds``
    (static) emits: then no emission code is traced at all."""
    table = [MATERIALS[name] for name in kinds if MATERIALS[name].emit is not None]
    if not table:
        return None
    index = jnp.maximum(rec.index, 0)
    kind = materials.kind[index]
    result: Any = jnp.zeros_like(rec.p)
    for k in table:
        light = k.emit(rec, _params_at(materials, index, k.params()))
        result = jnp.where(kind == code(k.name), light, result)
    return result


__all__ = [
    "MATERIALS",
    "SAMPLES",
    "MaterialKind",
    "Materials",
    "Samples",
    "Scattered",
    "code",
    "draws",
    "emitted",
    "kind_of",
    "n_draws",
    "pack",
    "parameter_shapes",
    "present",
    "register_material",
    "scatter",
    "unregister_material",
]
