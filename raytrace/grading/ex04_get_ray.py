"""Exercise 4: jitter from explicit keys, ``get_ray``, and the rays of a whole image."""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np

from .. import camera as rtcamera
from .answer import StudentError
from .core import Check, Failure, Mistake, NotJudged, Question, found_right, memo, needs, run_seed
from .probe import attempt, close, fmt, num, units, vec
from .rayprobe import (
    ACROSS,
    DOWN,
    SAMPLES,
    correlation_symptom,
    expect_deterministic,
    first_repeat,
    flat_symptom,
    inside_pixel,
    mean_tolerance,
    offsets,
    over_keys,
    probe_keys,
    ray_parts,
    rays_through,
    spread_symptom,
    uniform_symptom,
)

EXERCISE = "04-get-ray"
UNIFORM_SD = 12**-0.5  # the standard deviation of a uniform offset in [-0.5, 0.5)


def probe_camera(**kw):
    """The checks' camera (8 x 6 pixels unless ``kw`` says otherwise), made once per process."""
    settings = {
        "image_width": 8, "image_height": 6, "vfov": 40.0, "lookfrom": (-2.0, 2.0, 1.0),
        "lookat": (0.0, 0.0, -1.0), "focus_dist": 3.4,
    }  # fmt: skip
    settings.update(kw)
    return _camera(tuple(sorted(settings.items())))


@functools.lru_cache(maxsize=64)
def _camera(settings: tuple):
    return rtcamera.initialize(**dict(settings))


# --- sample_square ------------------------------------------------------------------------------


def _squares(fn, count=SAMPLES, seed=41):
    return memo(("squares", fn, count, seed), lambda: _draw_squares(fn, count, seed))


def _draw_squares(fn, count, seed):
    """The offsets of ``count`` keys, ``[count, 2]``. More than two numbers per key are judged by
    their first two (the shape check says so, once)."""
    drawn = np.asarray(over_keys(fn, probe_keys(count, seed)), np.float64)
    if drawn.ndim == 2 and drawn.shape[1] > 2:
        drawn = drawn[:, :2]
    return vec(drawn, "sample_square(key)", size=2)


def check_square_shape(fn):
    vec(fn(jax.random.key(0)), "sample_square(key)", size=2)


def check_square_keys(fn):
    expect_deterministic(
        lambda k: np.asarray(fn(k)), 1,
        "the same key gave two different offsets: is there random state outside the key?",
        "two different keys gave the same offsets: they do not come from the key",
    )  # fmt: skip


OFFSETS = (("the first offset (across)", ACROSS), ("the second offset (down)", DOWN))


def _varying_squares(fn):
    """The offsets of many keys; not judged when they never vary (the keys' check says why)."""
    s = _squares(fn)
    if np.all(np.ptp(s, axis=0) < 1e-9):
        needs(check_square_keys, "offsets that change from key to key")
    return s


def check_square_range(fn):
    """Where the offsets lie: in the pixel's square, centred on it (their spread is next)."""
    s = _varying_squares(fn)
    for axis, (what, ends) in enumerate(OFFSETS):
        symptom = uniform_symptom(s[:, axis], -0.5, 0.5, what, ends)
        if symptom and "tenth" not in symptom and "nothing varies" not in symptom:
            raise Failure(symptom)


def check_square_uniform(fn):
    """How the offsets spread over the range they cover: evenly, each independent of the other
    (where that range lies is the check above's)."""
    s = _varying_squares(fn)
    for axis, (what, ends) in enumerate(OFFSETS):
        symptom = flat_symptom(s[:, axis], what, ends)
        if symptom:
            raise Failure(symptom)
    symptom = correlation_symptom(s[:, 0], s[:, 1], "the two offsets")
    if symptom:
        raise Failure(symptom)


def _square_stats(fn):
    s = attempt(_squares, fn)
    return None if s is None else (s.min(axis=0), s.max(axis=0), s.mean(axis=0))


def jitter_zero_one(fn):
    st = _square_stats(fn)
    return st is not None and np.all(st[0] >= 0) and np.all(np.abs(st[2] - 0.5) < 0.1)


def jitter_minus_one_one(fn):
    st = _square_stats(fn)
    return (
        st is not None
        and np.all((-1.0 <= st[0]) & (st[0] < -0.8))
        and np.all((0.8 < st[1]) & (st[1] <= 1.0))
    )


def jitter_normal(fn):
    st = _square_stats(fn)
    return st is not None and np.all(st[1] - st[0] > 2.0) and np.all(np.abs(st[2]) < 0.2)


def ignores_key(fn):
    a, b = jax.random.split(jax.random.key(2))
    x, y = attempt(fn, a), attempt(fn, b)
    return x is not None and y is not None and np.array_equal(np.asarray(x), np.asarray(y))


# --- get_ray ---------------------------------------------------------------------------------------


def _one(fn, camera, key, i, j):
    return ray_parts(fn(camera, key, i, j))


def check_ray_shape(fn):
    _one(fn, probe_camera(), jax.random.key(3), 2, 1)


def _expect_origin(origin, camera, where: str = ""):
    if not close(origin, np.broadcast_to(np.asarray(camera.center, np.float64), origin.shape)):
        gap = np.max(np.linalg.norm(origin - np.asarray(camera.center, np.float64), axis=-1))
        at = f" {where}" if where else ""
        raise Failure(f"the rays{at} start up to {units(gap)} away from the camera centre")


def check_ray_origin(fn):
    camera = probe_camera()
    origin, _ = _one(fn, camera, jax.random.key(4), 2, 1)
    _expect_origin(origin, camera)


PIXELS = ((2, 1), (7, 0), (0, 5), (3, 2))  # the probe camera's pixels the checks aim at
SPREAD_PIXEL = (3, 2)


def _aims(fn, camera, pixels, seed):
    """Where the rays of each pixel cross the viewport, seen from the camera centre (where they
    start is the origin check's business): ``{pixel: (dx, dy)}`` in pixels from its centre."""

    def compute():
        rays = rays_through(fn, camera, pixels, seed)
        center = np.asarray(camera.center, np.float64)
        return {p: offsets(camera, center, d, *p) for p, (_, d) in rays.items()}

    key = ("aims", fn, camera.image_width, camera.image_height, tuple(pixels), seed)
    return memo(key, compute)


def _centred_symptom(dx, dy, i, j, where: str = "") -> str | None:
    """Whether the rays of pixel (i, j) go through it, centred on its centre, or what they do."""
    at = f" {where}" if where else ""
    if not np.all(np.isfinite(dx) & np.isfinite(dy)):
        return (f"some rays for pixel (i={i}, j={j}){at} never reach the viewport (they point "
                "away from it)")  # fmt: skip
    n = len(dx)
    mean = np.array([np.mean(dx), np.mean(dy)])
    tolerance = max(0.02, float(mean_tolerance(max(np.std(dx), np.std(dy), UNIFORM_SD), n)))
    if np.all(np.abs(mean) <= tolerance):
        return None
    at_pixel = fmt(np.round(mean + (i, j), 2))
    return (f"rays for pixel (i={i}, j={j}){at} cross the viewport on average at pixel "
            f"{at_pixel}, off that pixel's centre")  # fmt: skip


def _spread_symptom(dx, dy, i, j, where: str = "") -> str | None:
    """Whether the rays spread evenly over one pixel's width in each direction, wherever they
    go (where that is, is the centring check's business), or what they do."""
    at = f"rays for pixel (i={i}, j={j}){' ' + where if where else ''}"
    for what, d, ends in (("the jitter across", dx, ACROSS), ("the jitter down", dy, DOWN)):
        symptom = spread_symptom(d, 1.0, f"{what} (in pixels)", "a pixel", ends)
        if symptom:
            return f"{at}: {symptom}"
    symptom = correlation_symptom(dx, dy, "the jitter across and the jitter down")
    return f"{at}: {symptom}" if symptom else None


def _spread(fn, camera, pixel, seed):
    """The jitter of ``pixel``'s rays, or not judged when they do not reach near that pixel."""
    dx, dy = _aims(fn, camera, PIXELS, seed)[pixel]
    if not np.all(np.isfinite(dx) & np.isfinite(dy)) or np.hypot(np.mean(dx), np.mean(dy)) > 1.5:
        raise NotJudged("not judged: it needs rays that reach the pixel they are made for")
    return dx, dy


def check_ray_pixel(fn):
    aims = _aims(fn, probe_camera(), PIXELS, 5)
    for (i, j), (dx, dy) in aims.items():
        symptom = _centred_symptom(dx, dy, i, j)
        if symptom:
            raise Failure(symptom)


def check_ray_jitter(fn):
    dx, dy = _spread(fn, probe_camera(), SPREAD_PIXEL, 5)
    symptom = _spread_symptom(dx, dy, *SPREAD_PIXEL)
    if symptom:
        raise Failure(symptom)


def check_ray_keys(fn):
    dx, dy = _aims(fn, probe_camera(), PIXELS, 5)[SPREAD_PIXEL]
    if np.ptp(dx) < 1e-9 and np.ptp(dy) < 1e-9:
        needs(check_ray_jitter, "rays that vary at all")
    camera = probe_camera()
    expect_deterministic(
        lambda k: _one(fn, camera, k, 1, 1)[1], 7,
        "the same key gave two different rays: is there random state outside the key?",
        "two different keys gave the same ray: the jitter does not come from the key",
    )  # fmt: skip


def check_ray_jit(fn):
    """Jit-ability only: the jitted function gives what the same function gives without jit
    (whether that is right is the other checks' business)."""
    camera = probe_camera(image_width=5, image_height=3, lookfrom=(1.0, 0.5, 4.0), vfov=70.0)
    args = (camera, jax.random.key(8), 4, 2)  # jit traces the numbers
    plain = ray_parts(fn(*args))
    try:
        jitted = ray_parts(fn.jit(*args))
    except StudentError as err:
        if err.type_name == "NotImplementedError":
            raise
        raise Failure(
            f"get_ray fails under jax.jit, where i and j are traced: {err.type_name}: {err.message}"
        ) from err
    for name, a, b in zip(("origin", "direction"), plain, jitted):
        if not close(a, b, rtol=1e-3):
            raise Failure(f"under jax.jit get_ray returns another ray {name} than without it")


def check_ray_other_camera(fn):
    """On a fresh camera and pixel, the properties the visible checks found right."""
    candidates = (check_ray_origin, check_ray_pixel, check_ray_jitter)
    judged = [c for c, ok in zip(candidates, found_right(*candidates)) if ok]
    rng = np.random.default_rng([70, run_seed()])
    width, height = (int(n) for n in rng.integers(3, 16, 2))
    i, j = int(rng.integers(width)), int(rng.integers(height))
    camera = probe_camera(
        image_width=width, image_height=height, lookfrom=tuple(rng.uniform(-5, 5, 3)),
        lookat=(0.0, 0.5, 0.0), vup=(0.2, 1.0, 0.1), vfov=float(rng.uniform(20, 120)),
    )  # fmt: skip
    rays = rays_through(fn, camera, [(i, j)], run_seed())[(i, j)]
    where = f"of another {width} x {height} camera"
    if check_ray_origin in judged:
        _expect_origin(rays[0], camera, where)
    dx, dy = offsets(camera, np.asarray(camera.center, np.float64), rays[1], i, j)
    for check, symptom in ((check_ray_pixel, _centred_symptom),
                           (check_ray_jitter, _spread_symptom)):  # fmt: skip
        if check in judged:
            found = symptom(dx, dy, i, j, where)
            if found:
                raise Failure(found)


def _mean_offset(fn):
    got = attempt(_aims, fn, probe_camera(), PIXELS, 5)
    if got is None or not np.all(np.isfinite(got[SPREAD_PIXEL])):  # rays that miss the viewport
        return None
    dx, dy = got[SPREAD_PIXEL]
    return np.mean(dx), np.mean(dy), np.ptp(dx)


def ray_jitter_zero_one(fn):
    m = _mean_offset(fn)
    return m is not None and abs(m[0] - 0.5) < 0.1 and abs(m[1] - 0.5) < 0.1


def ray_no_jitter(fn):
    m = _mean_offset(fn)
    return m is not None and m[2] < 1e-6


def ij_swapped(fn):
    camera = probe_camera()
    got = attempt(_one, fn, camera, jax.random.key(10), 4, 1)
    if got is None:
        return False
    dx, dy = offsets(camera, *got, 1, 4)
    return inside_pixel(dx, dy) or inside_pixel(dx - 0.5, dy - 0.5)


def direction_from_origin(fn):
    camera = probe_camera()
    got = attempt(_one, fn, camera, jax.random.key(11), 2, 1)
    if got is None:
        return False
    dx, dy = offsets(camera, np.zeros(3), got[1], 2, 1)
    return inside_pixel(dx, dy, slack=0.6)


RAY_MISTAKES = (
    Mistake(
        "jitter in [0, 1)",
        "the rays cross the viewport half a pixel right of and below the pixel's centre on "
        "average, so the whole picture shifts: the jitter must be centred on the pixel.",
        ray_jitter_zero_one,
    ),
    Mistake(
        "no jitter",
        "every ray goes through the pixel's centre: without a random offset across the pixel, "
        "averaging samples cannot smooth the edges. The offset is measured in pixels; which "
        "vectors turn pixels into steps on the viewport?",
        ray_no_jitter,
    ),
    Mistake(
        "i and j swapped",
        "the ray goes through pixel (j, i) instead of (i, j): i counts columns, across the "
        "picture, and j counts rows, down it.",
        ij_swapped,
    ),
    Mistake(
        "direction is the pixel sample",
        "the direction is the point on the viewport itself, as if every ray started at the "
        "world's origin: the direction must lead from the ray's start to that point.",
        direction_from_origin,
    ),
)

# --- camera_rays ----------------------------------------------------------------------------------


def _image_rays(fn, camera, seed, spp):
    size = (camera.image_width, camera.image_height)
    return memo(("image", fn, size, seed, spp), lambda: _trace_image(fn, camera, seed, spp))


def _trace_image(fn, camera, seed, spp):
    """``(dx, dy, transposed)``: each ray's offset from its own pixel's centre, ``[rows, columns,
    samples]``. Rays laid out (columns, rows, ...) are read transposed: the layout is said once,
    by the shape's check, and everything else is judged as if it were right."""
    ray = fn(camera, jax.random.key(seed), spp)
    origin, direction = ray_parts(ray, "camera_rays(...)")
    shape = (camera.image_height, camera.image_width, spp, 3)
    transposed = direction.shape == (shape[1], shape[0], *shape[2:]) and shape[0] != shape[1]
    if transposed:
        direction = np.swapaxes(direction, 0, 1)
        if origin.ndim == 4:
            origin = np.swapaxes(origin, 0, 1)
    if direction.shape != shape:
        raise Failure(
            f"the rays should have shape {shape} (rows, columns, samples, 3); they have "
            f"{direction.shape}"
        )
    origin = np.broadcast_to(origin, shape)
    j, i = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    dx, dy = offsets(camera, origin, direction, i[..., None], j[..., None])
    return dx, dy, transposed


def check_image_shape(fn):
    camera = probe_camera()
    if _image_rays(fn, camera, 13, 4)[2]:
        shape = (camera.image_height, camera.image_width, 4, 3)
        raise Failure(
            f"the rays should have shape {shape} (rows, columns, samples, 3); they come back as "
            f"{(shape[1], shape[0], *shape[2:])}, columns first (the other checks read them "
            "the right way round)"
        )


def check_image_pixels(fn):
    dx, dy, _ = _image_rays(fn, probe_camera(), 13, 4)
    if not inside_pixel(dx, dy):
        r, c, k = np.argwhere(~((np.abs(dx) <= 0.501) & (np.abs(dy) <= 0.501)))[0]
        x, y = dx[r, c, k] + c, dy[r, c, k] + r
        raise Failure(
            f"ray [row {r}, column {c}, sample {k}] crosses the viewport at pixel "
            f"({num(round(x, 2))}, {num(round(y, 2))}), outside its own pixel (i={c}, j={r})"
        )


def _samples_repeat(dx, dy):
    return bool(
        np.allclose(dx, dx[:, :, :1], atol=1e-6) and np.allclose(dy, dy[:, :, :1], atol=1e-6)
    )


def _pixels_repeat(dx, dy):
    return bool(np.allclose(dx, dx[:1, :1], atol=1e-5) and np.allclose(dy, dy[:1, :1], atol=1e-5))


def _repeat(dx, dy, within: bool):
    """The first two rays with the same jitter: two samples of one pixel (``within``), or of two
    different pixels, comparing every pair."""
    h, w, n = dx.shape
    if within:
        for r in range(h):
            for c in range(w):
                pair = first_repeat(np.stack([dx[r, c], dy[r, c]], -1))
                if pair:
                    return (r, c, pair[0]), (r, c, pair[1])
        return None
    pixels = np.concatenate([dx.reshape(h * w, n), dy.reshape(h * w, n)], -1)
    pair = first_repeat(pixels)
    if pair is None:
        return None
    a, b = divmod(pair[0], w), divmod(pair[1], w)
    return (*a, None), (*b, None)


def check_image_samples_differ(fn):
    dx, dy, _ = _image_rays(fn, probe_camera(), 13, 4)
    pair = _repeat(dx, dy, within=True)
    if pair:
        (r, c, a), (_, _, b) = pair
        raise Failure(
            f"samples {a} and {b} of pixel (i={c}, j={r}) are the same ray: do they share a key?"
        )


def check_image_pixels_differ(fn):
    dx, dy, _ = _image_rays(fn, probe_camera(), 13, 4)
    pair = _repeat(dx, dy, within=False)
    if pair:
        (ra, ca, _), (rb, cb, _) = pair
        raise Failure(
            f"pixels (i={ca}, j={ra}) and (i={cb}, j={rb}) got the same jitter in every "
            "sample: do they share their keys?"
        )


def check_image_keys(fn):
    a = _image_rays(fn, probe_camera(), 13, 4)
    b = _trace_image(fn, probe_camera(), 13, 4)
    if not (np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])):
        raise Failure("the same key gave different rays: is there random state outside the key?")


def check_image_uniform(fn):
    """The jitter over larger images is even: judged only where every ray has its own jitter
    and stays in its pixel (the visible checks say when not)."""
    for check, what in ((check_image_pixels, "every ray inside its own pixel"),
                        (check_image_samples_differ, "a key of its own for every sample"),
                        (check_image_pixels_differ, "keys of their own for every pixel")):  # fmt: skip
        needs(check, what)
    # Three images of the probe's size (the same shapes: nothing new to compile), 576 rays.
    seeds = np.random.default_rng([71, run_seed()]).integers(2**31, size=3)
    images = [_image_rays(fn, probe_camera(), int(seed), 4) for seed in seeds]
    dx, dy = (np.concatenate([image[k].ravel() for image in images]) for k in (0, 1))
    if first_repeat(np.stack([dx, dy], -1)) is not None:
        raise Failure("on a larger image two rays have the same jitter: do they share a key?")
    for what, d, ends in (("the jitter across", dx, ACROSS), ("the jitter down", dy, DOWN)):
        symptom = uniform_symptom(d, -0.5, 0.5, what, ends)
        if symptom:
            raise Failure(symptom)


def _image_offsets(fn):
    return attempt(_image_rays, fn, probe_camera(), 13, 4)


def key_per_sample_reused(fn):
    got = _image_offsets(fn)
    return got is not None and _samples_repeat(*got[:2])


def key_per_pixel_reused(fn):
    got = _image_offsets(fn)
    return got is not None and _pixels_repeat(*got[:2]) and not _samples_repeat(*got[:2])


def image_axes(fn):
    camera = probe_camera()
    try:
        ray = fn(camera, jax.random.key(19), 3)
        shape = np.shape(ray_parts(ray)[1])
    except Exception:  # noqa: BLE001
        return False
    return shape == (camera.image_width, camera.image_height, 3, 3)


QUESTIONS = (
    Question(
        EXERCISE,
        "sample_square",
        "Jitter from an explicit key",
        (
            Check("returns two numbers", 1, check_square_shape),
            Check("the same key gives the same offsets, another key others", 2, check_square_keys),
            Check("offsets lie in [-0.5, 0.5) and average 0", 1, check_square_range),
            Check("offsets spread evenly, each independent of the other", 1,
                  check_square_uniform),
        ),
        (
            Mistake(
                "jitter in [0, 1)",
                "the offsets never go below 0: they fill [0, 1), so a sample sits half a pixel "
                "off the pixel's centre on average. The pixel's square is centred on 0; how do "
                "you move the range there?",
                jitter_zero_one,
            ),
            Mistake(
                "jitter in [-1, 1)",
                "the offsets span [-1, 1), two pixels wide, so neighbours blur into each other: "
                "the pixel's square is one pixel wide.",
                jitter_minus_one_one,
            ),
            Mistake(
                "normal jitter",
                "the offsets spread like a bell curve, past the pixel's edges: every point of "
                "the pixel's square should be equally likely.",
                jitter_normal,
            ),
            Mistake(
                "key ignored",
                "different keys give the same offsets: the randomness must come from the key "
                "you are given, not from NumPy's global generator or a constant.",
                ignores_key,
            ),
        ),
        holds_back=("raytrace.sampling.pixel_jitter", "raytrace.camera.get_ray"),
    ),
    Question(
        EXERCISE,
        "get_ray",
        "get_ray: a jittered ray through pixel (i, j)",
        (
            Check("returns a ray (origin, direction)", 1, check_ray_shape),
            Check("the ray starts at the camera centre", 1, check_ray_origin),
            Check("rays for pixel (i, j) aim at that pixel's centre", 2, check_ray_pixel),
            Check("rays spread evenly over one pixel's square", 2, check_ray_jitter),
            Check("the same key gives the same ray, another key another", 1, check_ray_keys),
            Check("works under jax.jit, as without it (traced i and j)", 1, check_ray_jit),
            Check("another camera and pixel", 1, check_ray_other_camera, hidden=True),
        ),
        RAY_MISTAKES,
        holds_back=("raytrace.camera.get_ray",),
    ),
    Question(
        EXERCISE,
        "camera_rays",
        "All the rays of an image, one key each",
        (
            Check("returns rays of shape (rows, columns, samples, 3)", 1, check_image_shape),
            Check("every ray crosses the viewport inside its own pixel", 2, check_image_pixels),
            Check("no two samples of a pixel are the same ray", 1, check_image_samples_differ),
            Check("no two pixels get the same jitter", 1, check_image_pixels_differ),
            Check("the same key gives the same rays", 1, check_image_keys),
            Check("the jitter over a larger image is uniform", 1, check_image_uniform, hidden=True),
        ),
        (
            Mistake(
                "one key for every sample",
                "one key is reused for every sample: all samples of a pixel are the same ray, so "
                "averaging them removes no noise. Every sample needs a key of its own, made "
                "from the one key you are given.",
                key_per_sample_reused,
            ),
            Mistake(
                "one key for every pixel",
                "the same keys are used in every pixel: every pixel gets the same jitter pattern, "
                "and the noise repeats across the image. Each pixel needs keys of its own.",
                key_per_pixel_reused,
            ),
            Mistake(
                "columns and rows swapped",
                "the rays come back as (columns, rows, samples, 3): an image is indexed by its "
                "row first, then its column.",
                image_axes,
            ),
        ),
        holds_back=("raytrace.camera.get_ray",),
    ),
)


def reference_square(key):
    """The book's ``sample_square``: uniform in ``[-0.5, 0.5)²``."""
    return jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)


# Each question is graded with correct versions of the earlier functions it calls, so one
# mistake costs one question: get_ray with a correct sample_square, camera_rays with a
# correct get_ray.
QUESTIONS = (
    dataclasses.replace(QUESTIONS[0], reference=reference_square),
    dataclasses.replace(QUESTIONS[1], reference=rtcamera.get_ray, helpers=("sample_square",)),
    dataclasses.replace(QUESTIONS[2], helpers=("get_ray",)),
)
