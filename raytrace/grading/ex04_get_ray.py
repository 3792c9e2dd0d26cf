"""Exercise 4: jitter from explicit keys, ``get_ray``, and the rays of a whole image."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .. import camera as rtcamera
from .answer import StudentError
from .core import Check, Failure, Mistake, Question, memo, run_seed
from .probe import attempt, close, fmt, vec
from .rayprobe import (
    CHI2_LIMIT_9DOF,
    SAMPLES,
    expect_deterministic,
    inside_pixel,
    many_rays,
    mean_tolerance,
    offsets,
    over_keys,
    probe_keys,
    ray_parts,
    uniform_chi2,
)

EXERCISE = "04-get-ray"
UNIFORM_SD = 12**-0.5  # the standard deviation of a uniform offset in [-0.5, 0.5)


def probe_camera(**kw):
    settings = {
        "image_width": 8, "image_height": 6, "vfov": 40.0, "lookfrom": (-2.0, 2.0, 1.0),
        "lookat": (0.0, 0.0, -1.0), "focus_dist": 3.4,
    }  # fmt: skip
    settings.update(kw)
    return rtcamera.initialize(**settings)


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
        "the same key should give the same offsets (no hidden random state)",
        "two different keys gave the same offsets: draw them from the key",
    )  # fmt: skip


def check_square_range(fn):
    s = _squares(fn)
    lo, hi, mean = s.min(axis=0), s.max(axis=0), s.mean(axis=0)
    if np.any(lo < -0.5) or np.any(hi >= 0.5 + 1e-6):
        raise Failure(f"offsets should lie in [-0.5, 0.5); they range from {fmt(lo)} to {fmt(hi)}")
    if np.any(np.abs(mean) > mean_tolerance(UNIFORM_SD, len(s))):
        raise Failure(f"offsets should average 0 (the pixel's centre); they average {fmt(mean)}")


def check_square_uniform(fn):
    s = _squares(fn)
    for axis in (0, 1):
        chi2 = uniform_chi2(s[:, axis], -0.5, 0.5)
        if chi2 > CHI2_LIMIT_9DOF:
            raise Failure(
                f"offset {axis} is not uniform over [-0.5, 0.5): chi-square {chi2:.1f} on 9 "
                "degrees of freedom"
            )
    if abs(np.corrcoef(s[:, 0], s[:, 1])[0, 1]) > mean_tolerance(1.0, len(s)):
        raise Failure("the two offsets are correlated: draw two independent numbers")


def _square_stats(fn):
    s = attempt(_squares, fn)
    return None if s is None else (s.min(axis=0), s.max(axis=0), s.mean(axis=0))


def jitter_zero_one(fn):
    st = _square_stats(fn)
    return st is not None and np.all(st[0] >= 0) and np.all(np.abs(st[2] - 0.5) < 0.1)


def jitter_minus_one_one(fn):
    st = _square_stats(fn)
    return st is not None and np.all(st[0] < -0.8) and np.all(st[1] > 0.8)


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
        raise Failure(
            f"the ray should start at the camera centre {fmt(camera.center)}, got {fmt(origin)}"
        )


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
            mean = fmt([np.nanmean(dx) + i, np.nanmean(dy) + j])
            raise Failure(
                f"rays for pixel (i={i}, j={j}) should cross the viewport inside that pixel; "
                f"on average they cross at pixel {mean}"
            )


def check_ray_jitter(fn):
    camera = probe_camera()
    dx, dy = _through_pixel(fn, camera, 3, 2, seed=6)
    for name, d in (("across", dx), ("down", dy)):
        if np.ptp(d) < 0.5:
            raise Failure(
                f"rays should be spread over the whole pixel; {name} they span {np.ptp(d):.3f} pixel"
            )
        if abs(np.mean(d)) > mean_tolerance(UNIFORM_SD, len(d)):
            raise Failure(
                f"rays should centre on the pixel; {name} they are {np.mean(d):+.3f} pixel off"
            )
        if uniform_chi2(d, -0.5, 0.5) > CHI2_LIMIT_9DOF:
            raise Failure(f"rays should spread uniformly over the pixel ({name})")


def check_ray_keys(fn):
    camera = probe_camera()
    expect_deterministic(
        lambda k: _one(fn, camera, k, 1, 1)[1], 7,
        "the same key should give the same ray",
        "two different keys gave the same ray: draw the jitter from the key",
    )  # fmt: skip


def check_ray_jit(fn):
    camera = probe_camera(image_width=5, image_height=3, lookfrom=(1.0, 0.5, 4.0), vfov=70.0)
    try:
        ray = fn.jit(camera, jax.random.key(8), jnp.int32(4), jnp.int32(2))
    except StudentError as err:
        if err.type_name == "NotImplementedError":
            raise
        raise Failure(f"get_ray should work under jax.jit ({err.type_name})") from err
    origin, direction = ray_parts(ray)
    dx, dy = offsets(camera, origin, direction, 4, 2)
    if not inside_pixel(dx, dy):
        raise Failure("under jit the ray missed its pixel")


def check_ray_other_camera(fn):
    rng = np.random.default_rng([70, run_seed()])
    width, height = (int(n) for n in rng.integers(3, 16, 2))
    i, j = int(rng.integers(width)), int(rng.integers(height))
    camera = probe_camera(
        image_width=width, image_height=height, lookfrom=tuple(rng.uniform(-5, 5, 3)),
        lookat=(0.0, 0.5, 0.0), vup=(0.2, 1.0, 0.1), vfov=float(rng.uniform(20, 120)),
    )  # fmt: skip
    origin, direction = many_rays(fn, camera, probe_keys(300, run_seed()), i, j)
    dx, dy = offsets(camera, origin, direction, i, j)
    if not (inside_pixel(dx, dy) and close(origin, np.broadcast_to(camera.center, origin.shape))):
        raise Failure("wrong rays for another camera")


def _mean_offset(fn):
    got = attempt(_through_pixel, fn, probe_camera(), 3, 2, 6)
    return None if got is None else (np.nanmean(got[0]), np.nanmean(got[1]), np.ptp(got[0]))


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
        "the jitter is in [0, 1) instead of [-0.5, 0.5): the samples sit half a pixel to the "
        "right and below the pixel's centre, and the picture shifts. Subtract 0.5.",
        ray_jitter_zero_one,
    ),
    Mistake(
        "no jitter",
        "every ray goes through the pixel's centre: add the random offsets of sample_square(key) "
        "times pixel_delta_u and pixel_delta_v, or averaging samples cannot smooth edges.",
        ray_no_jitter,
    ),
    Mistake(
        "i and j swapped",
        "i is the column (it moves along pixel_delta_u) and j the row (along pixel_delta_v).",
        ij_swapped,
    ),
    Mistake(
        "direction is the pixel sample",
        "the direction is the point on the viewport itself; it should point from the origin to "
        "it: direction = pixel_sample - ray_origin.",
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
            f"expected rays of shape {shape} (rows, columns, samples, 3), got {direction.shape}"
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
        bad = np.argwhere(~((np.abs(dx) <= 0.501) & (np.abs(dy) <= 0.501)))[0]
        raise Failure(f"ray [row {bad[0]}, column {bad[1]}, sample {bad[2]}] misses its pixel")


def _samples_repeat(dx, dy):
    return bool(
        np.allclose(dx, dx[:, :, :1], atol=1e-6) and np.allclose(dy, dy[:, :, :1], atol=1e-6)
    )


def _pixels_repeat(dx, dy):
    return bool(np.allclose(dx, dx[:1, :1], atol=1e-5) and np.allclose(dy, dy[:1, :1], atol=1e-5))


def check_image_samples_differ(fn):
    dx, dy = _image_rays(fn, probe_camera(), 13, 4)
    if _samples_repeat(dx, dy):
        raise Failure("all samples of a pixel are the same ray")


def check_image_pixels_differ(fn):
    dx, dy = _image_rays(fn, probe_camera(), 13, 4)
    if _pixels_repeat(dx, dy):
        raise Failure("every pixel has the same jitter pattern")


def check_image_keys(fn):
    a = _trace_image(fn, probe_camera(), 16, 2)
    b = _trace_image(fn, probe_camera(), 16, 2)
    if not (np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])):
        raise Failure("the same key should give the same rays")


def check_image_uniform(fn):
    dx, dy = _image_rays(fn, probe_camera(image_width=20, image_height=10), run_seed(), 10)
    for d in (dx.ravel(), dy.ravel()):
        if uniform_chi2(d, -0.5, 0.5) > CHI2_LIMIT_9DOF:
            raise Failure("the jitter over the image is not uniform over the pixel")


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
                "the offsets are in [0, 1) instead of [-0.5, 0.5): a sample would sit half a "
                "pixel off the pixel's centre. Subtract 0.5 (or use minval=-0.5, maxval=0.5).",
                jitter_zero_one,
            ),
            Mistake(
                "jitter in [-1, 1)",
                "the offsets span [-1, 1): that is two pixels wide, so neighbours blur into each "
                "other. The pixel's square is [-0.5, 0.5).",
                jitter_minus_one_one,
            ),
            Mistake(
                "normal jitter",
                "the offsets look normally distributed: use jax.random.uniform for a uniform "
                "square.",
                jitter_normal,
            ),
            Mistake(
                "key ignored",
                "different keys give the same offsets: draw them with jax.random.uniform(key, "
                "...), not from NumPy's global generator or a constant.",
                ignores_key,
            ),
        ),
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
            Check("works under jax.jit (traced i and j)", 1, check_ray_jit),
            Check("another camera and pixel", 1, check_ray_other_camera, hidden=True),
        ),
        RAY_MISTAKES,
    ),
    Question(
        EXERCISE,
        "camera_rays",
        "All the rays of an image, one key each",
        (
            Check("returns rays of shape (rows, columns, samples, 3)", 1, check_image_shape),
            Check("every ray crosses the viewport inside its own pixel", 2, check_image_pixels),
            Check("the samples of one pixel differ", 1, check_image_samples_differ),
            Check("different pixels get different jitter", 1, check_image_pixels_differ),
            Check("the same key gives the same rays", 1, check_image_keys),
            Check("the jitter over a larger image is uniform", 1, check_image_uniform, hidden=True),
        ),
        (
            Mistake(
                "one key for every sample",
                "one key is reused for every sample: all samples of a pixel are the same ray, so "
                "averaging them removes no noise. Split the key, one per sample "
                "(jax.random.split(key, n) or jax.random.fold_in(key, sample)).",
                key_per_sample_reused,
            ),
            Mistake(
                "one key for every pixel",
                "one key is reused for every pixel: every pixel gets the same jitter pattern, and "
                "the noise repeats across the image. Give each pixel its own key.",
                key_per_pixel_reused,
            ),
            Mistake(
                "columns and rows swapped",
                "the rays come back as (columns, rows, ...): images are indexed [row j, "
                "column i], so the shape is (image_height, image_width, samples, 3).",
                image_axes,
            ),
        ),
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
