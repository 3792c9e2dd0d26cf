"""Exercise 6: defocus blur, the defocus disk and rays that start on it."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, NotJudged, Question, found_right, memo, passed, run_seed
from .ex01_camera_basis import reference as basis
from .ex04_get_ray import probe_camera
from .probe import angle_between, attempt, close, differ_number, fmt, num, parts, units, vec
from .rayprobe import (
    ACROSS,
    DOWN,
    SAMPLES,
    dependence_symptom,
    expect_deterministic,
    inside_pixel,
    many_rays,
    mean_tolerance,
    offsets,
    probe_keys,
    ray_parts,
    uniform_symptom,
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


LENS = "for defocus_angle 10 at focus_dist 3.4"


def check_disk_radius(fn):
    a, b = _disk(fn)
    want = 3.4 * math.tan(math.radians(5.0))
    for name, d in (("defocus_disk_u", a), ("defocus_disk_v", b)):
        if not close(np.linalg.norm(d), want):
            raise Failure(differ_number(np.linalg.norm(d), want, f"the length of {name}", LENS))


def _expect_axes(got, u, v, where):
    """The disk vectors lie along the lines of u and v (either way along them: a disk spanned by
    -u is the same disk, and a radius of the wrong sign is the radius check's business)."""
    for name, d, axis in (("defocus_disk_u", got[0], u), ("defocus_disk_v", got[1], v)):
        if float(np.linalg.norm(d)) == 0:
            continue  # a disk of radius 0 has no direction to judge (the radius check's)
        turn = angle_between(d, axis)
        if min(turn, np.pi - turn) > 1e-4:
            raise Failure(f"{name} {where} is {num(round(np.degrees(min(turn, np.pi - turn)), 1))} "
                          f"degrees away from the line of {name[-1]}")  # fmt: skip


def check_disk_axes(fn):
    _expect_axes(_disk(fn), U, V, LENS)


def check_disk_zero(fn):
    a, b = _disk(fn, defocus_angle=0.0)
    if not (close(a, np.zeros(3)) and close(b, np.zeros(3))):
        size = max(np.linalg.norm(a), np.linalg.norm(b))
        raise Failure(f"defocus_angle 0 (a pinhole) gives a disk {units(size)} across, not 0")


def check_disk_random(fn):
    """On fresh lenses, the properties the visible checks found right."""
    sized, along = found_right(passed(check_disk_radius) and passed(check_disk_zero),
                               check_disk_axes)  # fmt: skip
    rng = np.random.default_rng([61, run_seed()])
    for _ in range(10):
        u, v, _w = basis(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
        fd, angle = float(rng.uniform(0.2, 20)), float(rng.uniform(0, 60))
        got = _disk(fn, u, v, fd, angle)
        where = f"for defocus_angle {num(round(angle, 2))} at focus_dist {num(round(fd, 2))}"
        if along:
            _expect_axes(got, u, v, where)
        if sized:
            want = fd * math.tan(math.radians(angle / 2))
            for name, d in (("defocus_disk_u", got[0]), ("defocus_disk_v", got[1])):
                if not close(np.linalg.norm(d), want):
                    raise Failure(differ_number(np.linalg.norm(d), want,
                                                f"the length of {name}", where))  # fmt: skip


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


def lens_symptom(disk, off) -> str | None:
    """What keeps the ray origins from lying on the defocus disk, measured, or None."""
    worst = float(np.max(np.abs(off)))
    if worst > 1e-4:
        return (
            f"the ray origins are up to {units(worst)} off the lens plane (the plane through "
            "the camera centre spanned by u and v)"
        )
    r = np.hypot(disk[:, 0], disk[:, 1])
    if np.any(r > 1 + 1e-4):
        return (
            f"some ray origins lie outside the defocus disk, up to {num(r.max())} disk radii "
            "from its centre"
        )
    if r.max() < 1e-6:
        return "every ray starts at the camera centre: the origins do not spread over the disk"
    if r.max() < 0.5:
        return (
            f"the ray origins stay within {num(r.max())} disk radii of the centre: they do not "
            "spread over the defocus disk"
        )
    return None


def check_lens_origin(fn):
    _, _, disk, off = _lens_rays(fn, lens_camera(), 2, 1, 63)
    symptom = lens_symptom(disk, off)
    if symptom:
        raise Failure(symptom)


def check_lens_uniform(fn):
    _, _, disk, off = _lens_rays(fn, lens_camera(), 2, 1, 63)
    if lens_symptom(disk, off):
        raise NotJudged("not judged: it needs ray origins on the defocus disk")
    r2 = np.sum(disk**2, -1)
    inner = np.mean(r2 < 0.25)  # a quarter of a uniform disk's area lies within half its radius
    mean = disk.mean(axis=0)
    n = len(r2)
    # Within half the radius: a Bernoulli(1/4) fraction; a coordinate: standard deviation 1/2.
    if abs(inner - 0.25) > mean_tolerance(0.75**0.5 / 2, n):
        raise Failure(
            f"{inner:.0%} of the ray origins lie within half the disk's radius of its centre; "
            "that is a quarter of the disk's area, so uniform points put 25% there"
        )
    if np.any(np.abs(mean) > mean_tolerance(0.5, n)):
        raise Failure(
            f"the ray origins are off-centre on the disk: their mean is {fmt(mean)} disk radii "
            "from its centre (along u, along v)"
        )


def check_lens_focus(fn):
    camera = lens_camera()
    for i, j in ((2, 1), (7, 5)):
        origin, direction, _, _ = _lens_rays(fn, camera, i, j, 63 if i == 2 else 65 + i)
        dx, dy = offsets(camera, origin, direction, i, j)
        if not inside_pixel(dx, dy):
            bad = ~((np.abs(dx) <= 0.501) & (np.abs(dy) <= 0.501))
            raise Failure(
                f"{np.mean(bad):.0%} of the rays for pixel (i={i}, j={j}) cross the focus plane "
                "outside that pixel"
            )


def check_lens_jitter(fn):
    camera = lens_camera()
    origin, direction, _, _ = _lens_rays(fn, camera, 2, 1, 63)
    dx, dy = offsets(camera, origin, direction, 2, 1)
    if not inside_pixel(dx, dy):
        raise NotJudged("not judged: it needs rays that cross the focus plane inside their pixel")
    for what, d, ends in (("the jitter across", dx, ACROSS), ("the jitter down", dy, DOWN)):
        symptom = uniform_symptom(d, -0.5, 0.5, f"{what} (in pixels)", ends)
        if symptom:
            raise Failure(f"where the rays cross the focus plane, {symptom}")


def check_lens_independent(fn):
    camera = lens_camera()
    origin, direction, disk, off = _lens_rays(fn, camera, 2, 1, 63)
    dx, dy = offsets(camera, origin, direction, 2, 1)
    if not inside_pixel(dx, dy) or lens_symptom(disk, off):
        raise NotJudged("not judged: it needs rays that start on the disk and cross the focus "
                        "plane inside their pixel")  # fmt: skip
    if np.ptp(dx) < 1e-6 or np.ptp(disk[:, 0]) < 1e-6:
        raise NotJudged("not judged: it needs a jitter and a lens point that both vary")
    symptom = dependence_symptom(np.stack([dx, dy], -1), disk)
    if symptom:
        raise Failure(symptom)


def check_lens_keys(fn):
    camera = lens_camera()
    expect_deterministic(
        lambda k: np.concatenate(ray_parts(fn(camera, k, 3, 3))), 67,
        "the same key gave two different rays: is there random state outside the key?",
        "two different keys gave the same ray: it does not come from the key",
    )  # fmt: skip


def check_lens_other_camera(fn):
    """On a fresh camera and lens, the properties the visible checks found right."""
    on_disk, focused = found_right(check_lens_origin, check_lens_focus)
    rng = np.random.default_rng([68, run_seed()])
    width, height = (int(n) for n in rng.integers(4, 16, 2))
    i, j = int(rng.integers(width)), int(rng.integers(height))
    camera = lens_camera(
        image_width=width, image_height=height, lookfrom=tuple(rng.uniform(-5, 5, 3)),
        lookat=(0.0, 0.5, 0.0), vfov=float(rng.uniform(30, 90)),
        defocus_angle=float(rng.uniform(5, 40)), focus_dist=float(rng.uniform(2, 8)),
    )  # fmt: skip
    origin, direction, disk, off = _lens_rays(fn, camera, i, j, run_seed())
    where = f"of another {width} x {height} camera, pixel (i={i}, j={j})"
    symptom = lens_symptom(disk, off) if on_disk else None
    if symptom:
        raise Failure(f"for the rays {where}, {symptom}")
    dx, dy = offsets(camera, origin, direction, i, j)
    if focused and not inside_pixel(dx, dy):
        bad = ~((np.abs(dx) <= 0.501) & (np.abs(dy) <= 0.501))
        raise Failure(f"{np.mean(bad):.0%} of the rays {where} cross the focus plane outside "
                      "that pixel")  # fmt: skip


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


def lens_follows_jitter(fn):
    got = _lens_sample(fn)
    if got is None or not _on_lens_plane(got):
        return False
    camera, (origin, direction, disk, _) = got
    dx, dy = offsets(camera, origin, direction, 2, 1)
    if not inside_pixel(dx, dy) or np.ptp(dx) < 1e-6 or np.ptp(disk[:, 0]) < 1e-6:
        return False
    return dependence_symptom(np.stack([dx, dy], -1), disk) is not None


def starts_at_center(fn):
    got = _lens_sample(fn)
    return got is not None and np.max(np.hypot(*got[1][2].T)) < 1e-6


def _on_lens_plane(got) -> bool:
    return bool(np.max(np.abs(got[1][3])) <= 1e-4)


def disk_from_square(fn):
    got = _lens_sample(fn)
    if got is None or not _on_lens_plane(got):
        return False
    disk = got[1][2]
    return np.max(np.abs(disk)) <= 1 + 1e-4 and np.max(np.hypot(*disk.T)) > 1.05


def disk_not_uniform(fn):
    got = _lens_sample(fn)
    if got is None or not _on_lens_plane(got):
        return False
    r2 = np.sum(got[1][2] ** 2, -1)  # reaching the edge, but crowding the centre
    return bool(0.9 < np.max(r2) <= 1 + 1e-4 and np.mean(r2 < 0.25) > 0.38)


QUESTIONS = (
    Question(
        EXERCISE,
        "defocus_disk",
        "The defocus disk",
        (
            Check("returns two 3-vectors (defocus_disk_u, defocus_disk_v)", 1, check_disk_shape),
            Check("the disk's radius matches defocus_angle and focus_dist", 2, check_disk_radius),
            Check("the disk lies along u and v", 1, check_disk_axes),
            Check("defocus_angle 0 gives a pinhole", 1, check_disk_zero),
            Check("10 random lenses", 1, check_disk_random, hidden=True),
        ),
        (
            Mistake(
                "degrees used as radians",
                "defocus_angle is in degrees, but the tangent takes its angle in radians: "
                "convert the angle first.",
                disk_degrees,
            ),
            Mistake(
                "tan(theta) instead of tan(theta/2)",
                "defocus_angle is the cone's whole angle at its apex on the focus plane; the "
                "right triangle from the apex to the disk's edge has only half of it.",
                disk_full_angle,
            ),
            Mistake(
                "diameter instead of radius",
                "the vectors are twice too long: each reaches from the disk's centre to its edge, "
                "the radius, not across it.",
                disk_diameter,
            ),
            Mistake(
                "focus_dist ignored",
                "the disk does not grow with focus_dist: the cone's apex is on the focus plane, "
                "focus_dist away, so the same angle makes a wider disk for a farther plane.",
                disk_no_focus,
            ),
        ),
        holds_back=("raytrace.camera.initialize",),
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
            Check("the rays spread uniformly over the pixel", 1, check_lens_jitter),
            Check("the lens point is independent of the pixel jitter", 1, check_lens_independent),
            Check("the same key gives the same ray, another key another", 1, check_lens_keys),
            Check("another camera and lens", 1, check_lens_other_camera, hidden=True),
        ),
        (
            Mistake(
                "aimed from the camera centre",
                "the ray starts on the disk but is aimed as if it started at the camera centre, "
                "so the rays of a pixel miss it on the focus plane: aim each ray from where it "
                "starts.",
                aimed_from_center,
            ),
            Mistake(
                "ray starts at the centre",
                "every ray starts at the camera centre, so nothing blurs: the rays must start at "
                "random points of the defocus disk, spanned by the two disk vectors.",
                starts_at_center,
            ),
            Mistake(
                "square instead of disk",
                "the lens points fill a square, past the disk's edge: a point of the unit disk "
                "is never 1 or more from its centre.",
                disk_from_square,
            ),
            Mistake(
                "disk not uniform",
                "the lens points crowd the disk's centre: a radius drawn uniformly puts as many "
                "points on the small inner rings as on the large outer ones. How should the "
                "radius be drawn so that equal areas get equal numbers of points?",
                disk_not_uniform,
            ),
            Mistake(
                "lens point follows the jitter",
                "the lens point and the pixel jitter come from the same random numbers, so each "
                "jitter always goes with the same lens point: draw them from separate keys.",
                lens_follows_jitter,
            ),
        ),
        holds_back=("raytrace.camera.get_ray",),
    ),
)
