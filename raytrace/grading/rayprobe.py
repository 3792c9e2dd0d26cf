"""Where a student's camera rays go: read a ray back, and find the pixel it passes through."""

from __future__ import annotations

import jax
import numpy as np

from .core import Failure
from .probe import vec

SAMPLES = 2000  # rays per statistical check: the mean jitter is then known to about 0.006 pixel


def ray_fields(ray, name: str = "the ray"):
    """``(origin, direction)`` of a Ray, a tuple or anything with ``.origin``/``.direction``, as
    they are (also on tracers, inside ``vmap``)."""
    if hasattr(ray, "origin") and hasattr(ray, "direction"):
        return ray.origin, ray.direction
    if isinstance(ray, (tuple, list)) and len(ray) == 2:
        return tuple(ray)
    raise Failure(f"{name} should be a Ray(origin, direction), got {type(ray).__name__}")


def ray_parts(ray, name: str = "the ray"):
    """``ray_fields`` checked and read back as float64 arrays."""
    origin, direction = ray_fields(ray, name)
    origin, direction = vec(origin, "the ray's origin"), vec(direction, "the ray's direction")
    if np.any(np.linalg.norm(direction, axis=-1) == 0):
        raise Failure("the ray's direction is the zero vector")
    return origin, direction


def probe_keys(count: int, seed: int) -> jax.Array:
    return jax.random.split(jax.random.key(seed), count)


def over_keys(fn, keys, *, before: tuple = (), after: tuple = ()):
    """``fn(*before, key, *after)`` for every key, stacked: vmapped over the keys when the function
    allows it (it should: it is pure JAX), else called for the first few keys one at a time."""
    axes = (None,) * len(before) + (0,) + (None,) * len(after)
    return fn.over(axes, *before, keys, *after)


def many_rays(fn, camera, keys, i, j):
    """``fn(camera, key, i, j)`` for every key, as float64 ``(origins, directions)``."""
    return ray_parts(over_keys(fn, keys, before=(camera,), after=(i, j)))


def expect_deterministic(answer, seed: int, same: str, different: str) -> None:
    """``answer(key)`` (an array) is the same for the same key and differs for another one:
    randomness from the key, not from hidden state. ``same``/``different``: the failure texts."""
    a, b = jax.random.split(jax.random.key(seed))
    first = answer(a)
    if not np.array_equal(first, answer(a)):
        raise Failure(same)
    if np.array_equal(first, answer(b)):
        raise Failure(different)


def pixel_coordinates(camera, origin, direction, plane_point=None):
    """Where the rays cross the viewport plane, in pixel units: ``(x, y)`` with pixel ``(i, j)``'s
    centre at ``(i, j)``; NaN for a ray parallel to the plane or pointing away from it.

    The plane is the one through ``plane_point`` (default ``pixel00_loc``) facing ``w``.
    """
    cam = jax.tree.map(lambda x: np.asarray(x, np.float64), camera)
    p0 = cam.pixel00_loc if plane_point is None else np.asarray(plane_point, np.float64)
    denom = direction @ cam.w
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((p0 - origin) @ cam.w) / denom
        t = np.where(t > 0, t, np.nan)
    hit = origin + t[..., None] * direction - cam.pixel00_loc
    du, dv = cam.pixel_delta_u, cam.pixel_delta_v
    return hit @ du / (du @ du), hit @ dv / (dv @ dv)


def offsets(camera, origin, direction, i, j):
    """The jitter of each ray: where it crosses the viewport, relative to pixel ``(i, j)``'s centre,
    in pixels (each in ``[-0.5, 0.5)`` for a ray through that pixel)."""
    x, y = pixel_coordinates(camera, origin, direction)
    return np.asarray(x) - i, np.asarray(y) - j


def inside_pixel(dx, dy, slack: float = 1e-3) -> bool:
    d = np.stack([dx, dy])
    return bool(np.all(np.isfinite(d)) and np.all(np.abs(d) <= 0.5 + slack))


def uniform_chi2(x, low: float, high: float, bins: int = 10) -> float:
    """Pearson's chi-square of ``x`` against the uniform density on ``[low, high)``."""
    counts, _ = np.histogram(x, bins=bins, range=(low, high))
    expected = len(x) / bins
    outside = len(x) - counts.sum()
    return float(np.sum((counts - expected) ** 2) / expected + outside * 1e6)


def mean_tolerance(sd: float, count: int, sigmas: float = 5.0) -> float:
    """How far the mean of ``count`` draws of standard deviation ``sd`` may stray: 5 sigma, so
    a correct sampler fails about once in two million checks, whatever the sample count (a
    function that cannot be vmapped is sampled with fewer rays)."""
    return sigmas * sd / count**0.5


CHI2_LIMIT_9DOF = 50.0  # chance of a correct sampler exceeding it: about 1e-7
