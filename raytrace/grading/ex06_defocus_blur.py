"""Exercise 6: defocus blur, the defocus disk and rays that start on it."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, memo, run_seed
from .ex01_camera_basis import reference as basis
from .ex04_get_ray import probe_camera
from .probe import attempt, close, expect_close, fmt, parts, vec
from .rayprobe import (
    SAMPLES,
    expect_deterministic,
    inside_pixel,
    many_rays,
    mean_tolerance,
    offsets,
    probe_keys,
    ray_parts,
)

EXERCISE = "06-defocus-blur"

U, V, _W = basis((-2.0, 2.0, 1.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))


def reference_disk(u, v, focus_dist, defocus_angle):
    radius = focus_dist * math.tan(math.radians(defocus_angle / 2))
    return radius * np.asarray(u), radius * np.asarray(v)


def _disk(fn, u=U, v=V, focus_dist=3.4, defocus_angle=10.0):
    got = fn(jnp.asarray(u, float), jnp.asarray(v, float), focus_dist, defocus_angle)
    a, b = parts(got, 2, "defocus_disk_u, defocus_disk_v")
    return vec(a, "defocus_disk_u"), vec(b, "defocus_disk_v")


def check_disk_shape(fn):
    _disk(fn)


def check_disk_radius(fn):
    a, b = _disk(fn)
    want = 3.4 * math.tan(math.radians(5.0))
    for name, d in (("defocus_disk_u", a), ("defocus_disk_v", b)):
        if not close(np.linalg.norm(d), want):
            raise Failure(
                f"defocus_angle 10 at focus_dist 3.4: {name} should be {want:.5f} long (the "
                f"disk's radius), got {np.linalg.norm(d):.5f}"
            )


def check_disk_axes(fn):
    a, b = _disk(fn)
    want_a, want_b = reference_disk(U, V, 3.4, 10.0)
    expect_close(a, want_a, "defocus_disk_u (along u)")
    expect_close(b, want_b, "defocus_disk_v (along v)")


def check_disk_zero(fn):
    a, b = _disk(fn, defocus_angle=0.0)
    if not (close(a, np.zeros(3)) and close(b, np.zeros(3))):
        raise Failure("defocus_angle 0 (a pinhole) should give a disk of radius 0")


def check_disk_random(fn):
    rng = np.random.default_rng([61, run_seed()])
    for _ in range(10):
        u, v, _w = basis(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
        fd, angle = float(rng.uniform(0.2, 20)), float(rng.uniform(0, 60))
        got = _disk(fn, u, v, fd, angle)
        for g, want, name in zip(got, reference_disk(u, v, fd, angle), "uv"):
            expect_close(g, want, f"defocus_disk_{name}")


def _radius_is(fn, value):
    got = attempt(_disk, fn)
    return got is not None and close(np.linalg.norm(got[0]), abs(value))


def disk_degrees(fn):
    return _radius_is(fn, 3.4 * math.tan(5.0)) or _radius_is(fn, 3.4 * math.tan(10.0))


def disk_full_angle(fn):
    return _radius_is(fn, 3.4 * math.tan(math.radians(10.0)))


def disk_diameter(fn):
    return _radius_is(fn, 2 * 3.4 * math.tan(math.radians(5.0)))


def disk_no_focus(fn):
    return _radius_is(fn, math.tan(math.radians(5.0)))


# --- defocus_ray ----------------------------------------------------------------------------------


def lens_camera(**kw):
    return probe_camera(defocus_angle=kw.pop("defocus_angle", 10.0), **kw)


def _lens_rays(fn, camera, i, j, seed, count=SAMPLES):
    key = ("lens", fn, camera.image_width, camera.image_height, i, j, seed, count)
    return memo(key, lambda: _trace_lens(fn, camera, i, j, seed, count))


def _trace_lens(fn, camera, i, j, seed, count):
    origin, direction = many_rays(fn, camera, probe_keys(count, seed), i, j)
    cam = jax.tree.map(lambda x: np.asarray(x, np.float64), camera)
    radius = np.linalg.norm(cam.defocus_disk_u)
    local = origin - cam.center
    disk = np.stack([local @ cam.u, local @ cam.v], -1) / radius
    off_plane = local @ cam.w
    return origin, direction, disk, off_plane


def check_lens_shape(fn):
    ray_parts(fn(lens_camera(), jax.random.key(62), 2, 1))


def check_lens_origin(fn):
    camera = lens_camera()
    _, _, disk, off = _lens_rays(fn, camera, 2, 1, 63)
    if np.any(np.abs(off) > 1e-4):
        raise Failure(
            "ray origins should lie on the lens: the plane through center spanned by u and v"
        )
    r = np.hypot(disk[:, 0], disk[:, 1])
    if np.any(r > 1 + 1e-4):
        raise Failure(
            f"ray origins should stay inside the defocus disk; one is {r.max():.2f} radii from the centre"
        )
    if r.max() < 0.5:
        raise Failure("ray origins should spread over the defocus disk; they stay near the centre")


def check_lens_uniform(fn):
    _, _, disk, _ = _lens_rays(fn, lens_camera(), 2, 1, 63)
    r2 = np.sum(disk**2, -1)
    inner = np.mean(r2 < 0.25)  # a quarter of a uniform disk's area lies within half its radius
    mean = disk.mean(axis=0)
    n = len(r2)
    # Within half the radius: a Bernoulli(1/4) fraction; a coordinate: standard deviation 1/2.
    if abs(inner - 0.25) > mean_tolerance(0.75**0.5 / 2, n) or np.any(
        np.abs(mean) > mean_tolerance(0.5, n)
    ):
        raise Failure(
            f"ray origins should be uniform over the disk: {inner:.0%} lie within half the radius "
            f"(uniform: 25%), their mean is {fmt(mean)} radii from the centre"
        )


def check_lens_focus(fn):
    camera = lens_camera()
    for i, j in ((2, 1), (7, 5)):
        origin, direction, _, _ = _lens_rays(fn, camera, i, j, 63 if i == 2 else 65 + i)
        dx, dy = offsets(camera, origin, direction, i, j)
        if not inside_pixel(dx, dy):
            raise Failure(
                f"rays for pixel (i={i}, j={j}) should cross the focus plane inside that pixel, "
                "whichever point of the disk they start from"
            )


def check_lens_keys(fn):
    camera = lens_camera()
    expect_deterministic(
        lambda k: ray_parts(fn(camera, k, 3, 3))[0], 67,
        "the same key should give the same ray",
        "two different keys gave the same ray origin",
    )  # fmt: skip


def check_lens_other_camera(fn):
    rng = np.random.default_rng([68, run_seed()])
    width, height = (int(n) for n in rng.integers(4, 16, 2))
    i, j = int(rng.integers(width)), int(rng.integers(height))
    camera = lens_camera(
        image_width=width, image_height=height, lookfrom=tuple(rng.uniform(-5, 5, 3)),
        lookat=(0.0, 0.5, 0.0), vfov=float(rng.uniform(30, 90)),
        defocus_angle=float(rng.uniform(5, 40)), focus_dist=float(rng.uniform(2, 8)),
    )  # fmt: skip
    origin, direction, disk, _ = _lens_rays(fn, camera, i, j, run_seed(), count=500)
    dx, dy = offsets(camera, origin, direction, i, j)
    if not inside_pixel(dx, dy) or np.max(np.hypot(*disk.T)) > 1 + 1e-4:
        raise Failure("wrong rays for another camera")


def _lens_sample(fn):
    camera = lens_camera()
    got = attempt(_lens_rays, fn, camera, 2, 1, 63)
    return None if got is None else (camera, got)


def aimed_from_center(fn):
    got = _lens_sample(fn)
    if got is None:
        return False
    camera, (origin, direction, disk, _) = got
    dx, dy = offsets(
        camera,
        np.broadcast_to(np.asarray(camera.center, np.float64), origin.shape),
        direction,
        2,
        1,
    )
    return np.max(np.hypot(*disk.T)) > 0.5 and inside_pixel(dx, dy)


def starts_at_center(fn):
    got = _lens_sample(fn)
    return got is not None and np.max(np.hypot(*got[1][2].T)) < 1e-6


def disk_from_square(fn):
    got = _lens_sample(fn)
    if got is None:
        return False
    disk = got[1][2]
    return np.max(np.abs(disk)) <= 1 + 1e-4 and np.max(np.hypot(*disk.T)) > 1.05


def disk_not_uniform(fn):
    got = _lens_sample(fn)
    if got is None:
        return False
    r2 = np.sum(got[1][2] ** 2, -1)
    return bool(np.max(r2) <= 1 + 1e-4 and np.mean(r2 < 0.25) > 0.38)


QUESTIONS = (
    Question(
        EXERCISE,
        "defocus_disk",
        "The defocus disk",
        (
            Check("returns two 3-vectors (defocus_disk_u, defocus_disk_v)", 1, check_disk_shape),
            Check("the disk's radius is focus_dist * tan(defocus_angle / 2)", 2, check_disk_radius),
            Check("the disk lies along u and v", 1, check_disk_axes),
            Check("defocus_angle 0 gives a pinhole", 1, check_disk_zero),
            Check("10 random lenses", 1, check_disk_random, hidden=True),
        ),
        (
            Mistake(
                "degrees used as radians",
                "defocus_angle is in degrees but tan() takes radians: convert it first.",
                disk_degrees,
            ),
            Mistake(
                "tan(theta) instead of tan(theta/2)",
                "defocus_angle is the cone's whole angle at the focus plane; the radius uses half "
                "of it, tan(defocus_angle / 2).",
                disk_full_angle,
            ),
            Mistake(
                "diameter instead of radius",
                "the vectors are twice too long: defocus_disk_u is the disk's radius times u.",
                disk_diameter,
            ),
            Mistake(
                "focus_dist ignored",
                "the cone's apex is on the focus plane, focus_dist away: the radius is "
                "focus_dist * tan(defocus_angle / 2).",
                disk_no_focus,
            ),
        ),
    ),
    Question(
        EXERCISE,
        "defocus_ray",
        "Rays from the defocus disk",
        (
            Check("returns a ray (origin, direction)", 1, check_lens_shape),
            Check("rays start on the defocus disk", 2, check_lens_origin),
            Check("ray origins are uniform over the disk", 1, check_lens_uniform),
            Check("every ray still crosses the focus plane inside its pixel", 2, check_lens_focus),
            Check("the same key gives the same ray, another key another", 1, check_lens_keys),
            Check("another camera and lens", 1, check_lens_other_camera, hidden=True),
        ),
        (
            Mistake(
                "aimed from the camera centre",
                "the ray starts on the disk but is aimed as if it started at the camera centre: "
                "its direction must be pixel_sample - ray_origin, so every ray of a pixel meets "
                "at the same point of the focus plane.",
                aimed_from_center,
            ),
            Mistake(
                "ray starts at the centre",
                "every ray starts at the camera centre, so nothing blurs: start it at "
                "center + p[0] * defocus_disk_u + p[1] * defocus_disk_v, p random in the unit disk.",
                starts_at_center,
            ),
            Mistake(
                "square instead of disk",
                "the lens points fill a square: p must be random in the unit disk (reject points "
                "with length >= 1, or use sqrt of a uniform radius).",
                disk_from_square,
            ),
            Mistake(
                "disk not uniform",
                "the lens points crowd the centre: a uniform radius r gives too many small r; "
                "use r = sqrt(uniform), or rejection sampling.",
                disk_not_uniform,
            ),
        ),
    ),
)
