"""Exercise 4: jitter from explicit keys, ``get_ray``, and the rays of a whole image."""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np

from .. import camera as rtcamera
from .answer import StudentError
from .core import Check, Failure, Mistake, Question, memo, run_seed
from .probe import attempt, close, fmt, num, vec
from .rayprobe import (
    ACROSS,
    DOWN,
    SAMPLES,
    expect_deterministic,
    first_repeat,
    inside_pixel,
    many_rays,
    mean_tolerance,
    offsets,
    over_keys,
    probe_keys,
    ray_parts,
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
    drawn = over_keys(fn, probe_keys(count, seed))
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


def check_square_range(fn):
    s = _squares(fn)
    for axis, (what, ends) in enumerate(OFFSETS):
        symptom = uniform_symptom(s[:, axis], -0.5, 0.5, what, ends)
        if symptom and "tenth" not in symptom:  # the range and the centre; the spread is next
            raise Failure(symptom)


def check_square_uniform(fn):
    s = _squares(fn)
    for axis, (what, ends) in enumerate(OFFSETS):
        symptom = uniform_symptom(s[:, axis], -0.5, 0.5, what, ends)
        if symptom:
            raise Failure(symptom)
    r = float(np.corrcoef(s[:, 0], s[:, 1])[0, 1])
    if abs(r) > mean_tolerance(1.0, len(s)):
        raise Failure(
            f"the two offsets move together (correlation {r:.2f}; independent draws have about 0)"
        )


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


def check_ray_origin(fn):
    camera = probe_camera()
    origin, _ = _one(fn, camera, jax.random.key(4), 2, 1)
    if not close(origin, camera.center):
        gap = np.linalg.norm(origin - np.asarray(camera.center, np.float64))
        raise Failure(f"the ray starts {num(gap)} units away from the camera centre")


def _through_pixel(fn, camera, i, j, seed):
    def compute():
        origin, direction = many_rays(fn, camera, probe_keys(SAMPLES, seed), i, j)
        return offsets(camera, origin, direction, i, j)

    return memo(("pixel", fn, camera.image_width, camera.image_height, i, j, seed), compute)


def check_ray_pixel(fn):
    camera = probe_camera()
    for i, j in ((2, 1), (7, 0), (0, 5)):
        dx, dy = _through_pixel(fn, camera, i, j, seed=5 + i)
        if not inside_pixel(dx, dy):
            if not np.all(np.isfinite(dx) & np.isfinite(dy)):
                raise Failure(
                    f"some rays for pixel (i={i}, j={j}) never reach the viewport (they point "
                    "away from it)"
                )
            mean = fmt(np.round([np.mean(dx) + i, np.mean(dy) + j], 2))
            raise Failure(
                f"rays for pixel (i={i}, j={j}) cross the viewport outside that pixel: on "
                f"average at pixel {mean}"
            )


def check_ray_jitter(fn):
    camera = probe_camera()
    dx, dy = _through_pixel(fn, camera, 3, 2, seed=6)
    for what, d, ends in (("the jitter across", dx, ACROSS), ("the jitter down", dy, DOWN)):
        symptom = uniform_symptom(d, -0.5, 0.5, f"{what} (in pixels)", ends)
        if symptom:
            raise Failure(f"rays for pixel (i=3, j=2): {symptom}")


def check_ray_keys(fn):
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
    rng = np.random.default_rng([70, run_seed()])
    width, height = (int(n) for n in rng.integers(3, 16, 2))
    i, j = int(rng.integers(width)), int(rng.integers(height))
    camera = probe_camera(
        image_width=width, image_height=height, lookfrom=tuple(rng.uniform(-5, 5, 3)),
        lookat=(0.0, 0.5, 0.0), vup=(0.2, 1.0, 0.1), vfov=float(rng.uniform(20, 120)),
    )  # fmt: skip
    origin, direction = many_rays(fn, camera, probe_keys(SAMPLES, run_seed()), i, j)
    dx, dy = offsets(camera, origin, direction, i, j)
    if not (inside_pixel(dx, dy) and close(origin, np.broadcast_to(camera.center, origin.shape))):
        raise Failure("wrong rays for another camera")


def _mean_offset(fn):
    got = attempt(_through_pixel, fn, probe_camera(), 3, 2, 6)
    if got is None or not np.all(np.isfinite(got)):  # rays that never reach the viewport
        return None
    return np.mean(got[0]), np.mean(got[1]), np.ptp(got[0])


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
    ray = fn(camera, jax.random.key(seed), spp)
    origin, direction = ray_parts(ray, "camera_rays(...)")
    shape = (camera.image_height, camera.image_width, spp, 3)
    if direction.shape != shape:
        raise Failure(
            f"the rays should have shape {shape} (rows, columns, samples, 3); they have "
            f"{direction.shape}"
        )
    origin = np.broadcast_to(origin, shape)
    j, i = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    dx, dy = offsets(camera, origin, direction, i[..., None], j[..., None])
    return dx, dy


def check_image_shape(fn):
    _image_rays(fn, probe_camera(), 13, 4)


def check_image_pixels(fn):
    dx, dy = _image_rays(fn, probe_camera(), 13, 4)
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
    dx, dy = _image_rays(fn, probe_camera(), 13, 4)
    pair = _repeat(dx, dy, within=True)
    if pair:
        (r, c, a), (_, _, b) = pair
        raise Failure(
            f"samples {a} and {b} of pixel (i={c}, j={r}) are the same ray: do they share a key?"
        )


def check_image_pixels_differ(fn):
    dx, dy = _image_rays(fn, probe_camera(), 13, 4)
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
    # Three images of the probe's size (the same shapes: nothing new to compile), 576 rays.
    seeds = np.random.default_rng([71, run_seed()]).integers(2**31, size=3)
    images = [_image_rays(fn, probe_camera(), int(seed), 4) for seed in seeds]
    dx, dy = (np.concatenate([image[k].ravel() for image in images]) for k in (0, 1))
    for what, d, ends in (("the jitter across", dx, ACROSS), ("the jitter down", dy, DOWN)):
        symptom = uniform_symptom(d, -0.5, 0.5, what, ends)
        if symptom:
            raise Failure(symptom)


def _image_offsets(fn):
    return attempt(_image_rays, fn, probe_camera(), 13, 4)


def key_per_sample_reused(fn):
    got = _image_offsets(fn)
    return got is not None and _samples_repeat(*got)


def key_per_pixel_reused(fn):
    got = _image_offsets(fn)
    return got is not None and _pixels_repeat(*got) and not _samples_repeat(*got)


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
            Check("the same key gives the same offsets, another key others", 1, check_square_keys),
            Check("offsets lie in [-0.5, 0.5) and average 0", 2, check_square_range),
            Check("offsets are uniform and independent", 1, check_square_uniform),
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
            Check("rays for pixel (i, j) cross the viewport inside that pixel", 2, check_ray_pixel),
            Check("rays spread uniformly over the pixel, centred on it", 2, check_ray_jitter),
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
