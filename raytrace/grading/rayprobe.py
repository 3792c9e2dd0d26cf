"""Where a student's camera rays go: read a ray back, and find the pixel it passes through."""

from __future__ import annotations

import functools

import jax
import numpy as np

from .core import Failure
from .probe import num, ordinal, vec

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


@functools.lru_cache(maxsize=256)
def probe_keys(count: int, seed: int) -> jax.Array:
    """``count`` keys from ``seed`` (made once per process: key arrays are immutable)."""
    return jax.random.split(jax.random.key(seed), count)


def over_keys(fn, keys, *, before: tuple = (), after: tuple = ()):
    """``fn(*before, key, *after)`` for every key, stacked: vmapped over the keys when the function
    allows it (it should: it is pure JAX), else called for the first few keys one at a time."""
    axes = (None,) * len(before) + (0,) + (None,) * len(after)
    return fn.over(axes, *before, keys, *after)


def many_rays(fn, camera, keys, i, j):
    """``fn(camera, key, i, j)`` for every key, as float64 ``(origins, directions)``."""
    return ray_parts(over_keys(fn, keys, before=(camera,), after=(i, j)))


def rays_through(fn, camera, pixels, seed: int, count: int = SAMPLES) -> dict:
    """``fn(camera, key, i, j)`` for ``count`` keys at each of ``pixels`` (``[(i, j), ...]``):
    ``{pixel: (origins, directions)}`` as float64. One vmapped call over the keys and the pixels
    together (one compilation, not one per pixel); a function that cannot take traced ``i`` and
    ``j`` is then called pixel by pixel, with ``i`` and ``j`` as plain numbers."""
    n = len(pixels)
    keys = probe_keys(count * n, seed)
    i = np.tile(np.array([p[0] for p in pixels], np.int32), count)  # item k * n + p: pixel p
    j = np.tile(np.array([p[1] for p in pixels], np.int32), count)
    origin, direction = ray_parts(fn.over((None, 0, 0, 0), camera, keys, i, j))
    if direction.shape[0] == count * n:
        origin = np.broadcast_to(origin, direction.shape)
        return {p: (origin[k::n], direction[k::n]) for k, p in enumerate(pixels)}
    out = {}  # the function was called one item at a time: pixel by pixel instead
    for k, (pi, pj) in enumerate(pixels):
        o, d = ray_parts(over_keys(fn, keys[k::n], before=(camera,), after=(pi, pj)))
        out[(pi, pj)] = (np.broadcast_to(o, d.shape), d)
    return out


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
ACROSS, DOWN = ("left", "right"), ("top", "bottom")  # the ends of a pixel, across and down


def _tenth(k: int, bins: int, ends: tuple[str, str]) -> str:
    if k == 0:
        return f"{ends[0]} tenth"
    if k == bins - 1:
        return f"{ends[1]} tenth"
    return f"{ordinal(k + 1)} tenth from the {ends[0]}"


def uniform_symptom(x, low: float, high: float, what: str, ends=ACROSS, slack: float = 1e-3):
    """What keeps ``x`` from being uniform over ``[low, high)``, in words ("the jitter across
    never goes below 0", "never falls in the left tenth of the pixel"), or None when it is.

    A correct sampler is flagged about once in ten million runs (chi-square over ten bins beyond
    50, a mean 5 standard errors off)."""
    x = np.asarray(x, np.float64).ravel()
    if not np.all(np.isfinite(x)):
        return f"{what} is not a finite number for some rays"
    width = high - low
    lo, hi = float(x.min()), float(x.max())
    if hi - lo < 1e-6 * width:
        return f"{what} is always {num(round(lo, 4))}: nothing varies"
    out = []
    if lo < low - slack * width:
        out.append(f"goes as low as {num(round(lo, 2))}")
    elif lo > low + 0.1 * width:
        out.append(f"never goes below {num(round(lo, 2))}")
    if hi > high + slack * width:
        out.append(f"goes as high as {num(round(hi, 2))}")
    elif hi < high - 0.1 * width:
        out.append(f"never goes above {num(round(hi, 2))}")
    if out:
        return f"{what} {' and '.join(out)}, where it should span {num(low)} to {num(high)}"
    mid, sd = (low + high) / 2, width / 12**0.5
    mean = float(x.mean())
    if abs(mean - mid) > mean_tolerance(sd, len(x)):
        side = ends[1] if mean > mid else ends[0]
        return (
            f"{what} is off-centre: it averages {num(mean)}, towards the {side}, where the "
            f"middle is {num(mid)}"
        )
    bins = 10
    counts, _ = np.histogram(x, bins=bins, range=(low, high))
    expected = len(x) / bins
    if np.sum((counts - expected) ** 2) / expected > CHI2_LIMIT_9DOF:
        k = int(np.argmax(np.abs(counts - expected)))
        where = _tenth(k, bins, ends)
        if counts[k] == 0:
            return f"{what} never falls in the {where}"
        share = counts[k] / len(x)
        return f"{share:.0%} of the values of {what} fall in the {where} (uniform: 10%)"
    return None


def flat_symptom(x, what: str, ends=ACROSS):
    """What keeps ``x`` from being spread evenly over the range it covers, in words, or None:
    the shape of the distribution only (where the range lies and how wide it is are other
    checks' business). Judged on ``x`` moved and scaled onto ``[0, 1]``, so a jitter of the
    right shape in the wrong place passes here. A correct sampler is flagged about once in ten
    million runs (as :func:`uniform_symptom`)."""
    x = np.asarray(x, np.float64).ravel()
    if not np.all(np.isfinite(x)):
        return f"{what} is not a finite number for some rays"
    lo, hi = float(x.min()), float(x.max())
    if hi - lo < 1e-4 * max(1.0, abs(lo)):
        return f"{what} is always {num(round(float(np.mean(x)), 4))}: nothing varies"
    t = (x - lo) / (hi - lo)
    n, bins = len(t), 10
    if abs(float(t.mean()) - 0.5) > mean_tolerance(12**-0.5, n):
        side = ends[1] if t.mean() > 0.5 else ends[0]
        return (f"{what} crowds towards the {side} of the range it covers: its values "
                f"average {float(t.mean()):.0%} of the way across that range, where an even "
                "spread averages 50%")  # fmt: skip
    counts, _ = np.histogram(t, bins=bins, range=(0.0, 1.0))
    expected = n / bins
    if np.sum((counts - expected) ** 2) / expected > CHI2_LIMIT_9DOF:
        k = int(np.argmax(np.abs(counts - expected)))
        return (f"{what} is not spread evenly over the range it covers: "
                f"{counts[k] / n:.0%} of its values fall in the {_tenth(k, bins, ends)} of that "
                "range (an even spread: 10%)")  # fmt: skip
    return None


def spread_symptom(x, width: float, what: str, unit: str, ends=ACROSS):
    """Whether ``x`` spreads evenly over a range ``width`` wide, wherever that range lies, in
    words, or None: nothing varies, too narrow, too wide, or not even (see
    :func:`flat_symptom`)."""
    x = np.asarray(x, np.float64).ravel()
    if not np.all(np.isfinite(x)):
        return f"{what} is not a finite number for some rays"
    span = float(np.ptp(x))
    if span < 1e-4 * width:  # float32 rounding is not a spread
        return f"{what} is always {num(round(float(np.mean(x)), 4))}: nothing varies"
    if span > width * (1 + 2e-3):
        return f"{what} spans {num(span)}, wider than {unit} ({num(width)})"
    if span < 0.9 * width:
        return f"{what} spans only {num(span)}, where {unit} is {num(width)} wide"
    return flat_symptom(x, what, ends)


def correlation_symptom(a, b, what: str):
    """Whether the draws ``a`` and ``b`` move together (a correlation an independent pair has
    at most once in two million runs), in words, or None."""
    a, b = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    if np.std(a) == 0 or np.std(b) == 0:
        return None
    r = float(np.corrcoef(a, b)[0, 1])
    if abs(r) > mean_tolerance(1.0, len(a)):
        return f"{what} move together (correlation {r:.2f}; independent draws have about 0)"
    return None


def first_repeat(points, atol: float = 2e-5):
    """The first pair ``(a, b)``, ``a < b``, of rows of ``points`` ``[n, d]`` that are equal
    within ``atol``, or None: all pairs are compared, not only against the first row."""
    p = np.asarray(points, np.float64)
    same = np.all(np.abs(p[:, None, :] - p[None, :, :]) <= atol, axis=-1)
    same = np.triu(same, k=1)
    if not same.any():
        return None
    a, b = np.argwhere(same)[0]
    return int(a), int(b), int(same.sum())


def dependence_symptom(jitter, lens, count_limit: int = 4000):
    """Whether the lens points ``[n, 2]`` (in disk radii) depend on the pixel jitter ``[n, 2]``
    (in pixels): a correlation between any two coordinates, or lens points that follow the
    jitter (rays whose jitter is nearly the same start close together on the lens). Returns the
    symptom in words, or None."""
    jitter, lens = np.asarray(jitter, np.float64), np.asarray(lens, np.float64)
    n = len(jitter)
    limit = mean_tolerance(1.0, n)
    for a, name_a in ((0, "across"), (1, "down")):
        for b, name_b in ((0, "along u"), (1, "along v")):
            if np.std(jitter[:, a]) == 0 or np.std(lens[:, b]) == 0:
                continue
            r = float(np.corrcoef(jitter[:, a], lens[:, b])[0, 1])
            if abs(r) > limit:
                return (
                    f"the lens point follows the pixel jitter: the jitter {name_a} and the lens "
                    f"point {name_b} have correlation {r:.2f}, where independent draws have "
                    "about 0"
                )
    from scipy.spatial import cKDTree

    m = min(n, count_limit)
    _, nearest = cKDTree(jitter[:m]).query(jitter[:m], k=2)
    near = np.linalg.norm(lens[:m] - lens[nearest[:, 1]], axis=-1)
    # Against the same lens points paired at random: whatever their distribution on the disk,
    # independent draws put a jitter's nearest neighbour as far away on the lens as anyone.
    partner = np.random.default_rng(0).permutation(m)
    anyone = np.linalg.norm(lens[:m] - lens[partner], axis=-1)
    diff = anyone - near
    if np.mean(diff) > 6 * np.std(diff) / m**0.5 and np.mean(diff) > 0.05 * np.mean(anyone):
        return (
            f"the lens point follows the pixel jitter: rays whose jitter is nearly the same start "
            f"{num(np.mean(near))} disk radii apart on average, where two rays chosen at random "
            f"start {num(np.mean(anyone))} apart"
        )
    return None
