"""The numerical stress suite: float32 is the default everywhere, and it must not lie.

Each case renders (or traces) something whose right answer is known without a renderer, measures
how far raytrace's float32 result is from it, and says what error it tolerates. Most answers are
exact, thanks to the *white furnace*: under a constant white sky a convex Lambertian (or zero-fuzz
metal) ball of albedo 0.5 gives exactly 0.5 for every sample that sees it (one bounce, then the
sky) and the sky exactly 1, so a pixel wholly on the ball is exactly 0.5, one wholly off it exactly
1, and the summed darkening is ``0.5 ×`` the ball's projected area. Glass under a white sky is
exactly 1 wherever its light escapes. Any other value is a float32 lie: a self-hit, a ray trapped
inside the ball, a false hit or miss.

Every case is also measured in the deliberately naive mode (``render(..., naive=True)``: the
book's textbook quadratic in float32, world coordinates, no knowledge of the sphere a ray left)
to show what each of raytrace's defences is for. ``run_cases`` runs them all and
``format_table`` prints the report that ``raytrace stress`` shows.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .camera import get_ray
from .material import scatter_lambertian
from .ray import Ray
from .render import render
from .sampling import random_unit_vector
from .scene import (
    CameraSettings,
    ConstantSky,
    Dielectric,
    GradientSky,
    Lambertian,
    Metal,
    Scene,
    Sphere,
    builtin_scene,
    white_furnace_scene,
)
from .sphere import T_MIN, Spheres, hit_spheres, sphere_t
from .trace import bounce, camera_path, ray_color
from .vec import dot, unit
from .world import camera_from_settings, prepare

GREY = Lambertian((0.5, 0.5, 0.5))
EXACT = 1e-6
"""Slack for pixels that must be exact (an average of samples that are all 0.5 is exactly 0.5)."""


@dataclasses.dataclass(frozen=True)
class Result:
    """One measured error. ``error``: raytrace in float32; ``naive``: the same measure in the
    naive mode (None where not measured); the case passes when ``error <= tolerance``."""

    group: str
    case: str
    measure: str
    error: float
    tolerance: float
    naive: float | None = None

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.error) and self.error <= self.tolerance)


@dataclasses.dataclass(frozen=True)
class Size:
    """How hard to push: image width, samples per pixel, rays for the ray-level cases,
    independent runs for the float32/float64 comparisons, fuzzed scenes; ``naive``: also measure
    the naive mode."""

    width: int
    spp: int
    rays: int
    runs: int
    fuzz: int
    naive: bool = True

    @classmethod
    def of(cls, quick: bool, naive: bool = True) -> Size:
        if quick:
            return cls(32, 16, 1 << 20, 6, 12, naive)
        return cls(64, 64, 1 << 22, 8, 60, naive)


def _render(scene: Scene, seed: int, spp: int, depth: int, naive=False, precision="float32"):
    image = render(None, scene, jax.random.key(seed), spp, depth, naive=naive, precision=precision)
    return np.asarray(image, np.float64)


def _also_naive(size: Size, measure: Callable[[bool], object]):
    """``(measure(False), measure(True))``, the second None unless ``size.naive``."""
    return measure(False), (measure(True) if size.naive else None)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --- what a pixel sees, decided in float64 ----------------------------------------------------


def pixel_rays(settings: CameraSettings, grid: int) -> np.ndarray:
    """Directions ``[H, W, grid + 1, grid + 1, 3]`` from the camera to a lattice spanning each
    pixel's jitter square (edges included), in float64."""
    cam = camera_from_settings(settings)
    offsets = np.linspace(-0.5, 0.5, grid + 1)
    jj, ii = np.mgrid[0 : settings.image_height, 0 : settings.image_width].astype(np.float64)
    dy, dx = np.meshgrid(offsets, offsets, indexing="ij")
    x, y = ii[..., None, None] + dx, jj[..., None, None] + dy
    points = cam.pixel00_loc + x[..., None] * cam.pixel_delta_u + y[..., None] * cam.pixel_delta_v
    return points - cam.center


def cone_masks(settings: CameraSettings, axis, half_angle: float, grid: int = 8):
    """``(inside, outside)``, boolean ``[H, W]``: pixels whose whole jitter square lies within
    (beyond) ``half_angle`` of the direction ``axis`` from the camera.

    The square is sampled on a lattice; every point of it is within one lattice step ``delta``
    (an angle) of a lattice point, so the margin ``delta`` makes the decision rigorous.
    """
    d = _unit(pixel_rays(settings, grid))
    theta = np.arccos(np.clip(d @ _unit(axis), -1.0, 1.0))

    def largest_step(a, b):
        return np.arccos(np.clip(np.sum(a * b, -1), -1.0, 1.0)).max(axis=(-2, -1))

    delta = np.maximum(
        largest_step(d[..., 1:, :, :], d[..., :-1, :, :]),
        largest_step(d[..., :, 1:, :], d[..., :, :-1, :]),
    )
    inside = theta.max(axis=(-2, -1)) < half_angle - delta
    outside = theta.min(axis=(-2, -1)) > half_angle + delta
    return inside, outside


def ball_masks(settings: CameraSettings, center, radius: float, grid: int = 8):
    """``cone_masks`` for a ball seen from outside: the rays that meet it form the cone of
    half-angle ``asin(r / D)`` about the direction to its centre."""
    axis = np.asarray(center, np.float64) - np.asarray(settings.lookfrom, np.float64)
    return cone_masks(settings, axis, math.asin(radius / np.linalg.norm(axis)), grid)


def disk_radius_px(settings: CameraSettings, distance: float, radius: float) -> float:
    """The image radius, in pixels, of an on-axis ball: ``tan(asin(r/D)) / (2 tan(vfov/2) / H)``."""
    pixel = 2 * math.tan(math.radians(settings.vfov) / 2) / settings.image_height
    return math.tan(math.asin(radius / distance)) / pixel


def stray_pixels(image, inside, outside, inside_value: float, outside_value: float) -> int:
    """Pixels wholly inside (outside) whose colour is not exactly ``inside_value``
    (``outside_value``)."""
    bad_in = np.any(np.abs(image - inside_value) > EXACT, axis=-1) & inside
    bad_out = np.any(np.abs(image - outside_value) > EXACT, axis=-1) & outside
    return int(np.sum(bad_in) + np.sum(bad_out))


# --- the white furnace: far, tiny and huge balls, narrow fields of view -----------------------


def fill_vfov(distance: float, radius: float = 1.0, fill: float = 0.6) -> float:
    """The ``vfov`` (degrees) at which an on-axis ball fills ``fill`` of the frame's height."""
    return math.degrees(2 * math.atan(math.tan(math.asin(radius / distance)) / fill))


def furnace_ball(distance, radius=1.0, *, width=32, vfov=None, material=GREY, focus_dist=None):
    """A ball of ``radius`` at the origin seen on-axis from ``(0, 0, distance)`` under a white
    sky, in a square image; ``vfov`` defaults to one where the ball fills 60% of the frame,
    ``focus_dist`` to ``10 radius`` (so ``t_min``, in units of the ray direction, scales too)."""
    scene = white_furnace_scene(
        0.5,
        image_width=width,
        lookfrom=(0.0, 0.0, float(distance)),
        vfov=fill_vfov(distance, radius) if vfov is None else vfov,
        focus_dist=10.0 * radius if focus_dist is None else focus_dist,
    )
    return dataclasses.replace(scene, spheres=(Sphere((0.0, 0.0, 0.0), radius, material),))


def furnace_errors(scene: Scene, image: np.ndarray, spp: int) -> tuple[int, float, float]:
    """``(stray pixels, |darkening / closed form - 1|, its 5-sigma noise tolerance)`` for the
    on-axis albedo-0.5 ball of a ``furnace_ball`` scene (its first sphere)."""
    settings, ball = scene.camera, scene.spheres[0]
    distance = float(np.linalg.norm(np.subtract(settings.lookfrom, ball.center)))
    inside, outside = ball_masks(settings, ball.center, ball.radius)
    strays = stray_pixels(image, inside, outside, 0.5, 1.0)
    expected = 0.5 * math.pi * disk_radius_px(settings, distance, ball.radius) ** 2
    darkening = float(np.sum(1.0 - image[..., 0]))
    # Only the edge pixels are noisy: each of their samples is 0.5 or 1, a variance <= 1/16.
    sigma = math.sqrt(np.sum(~inside & ~outside) / 16 / spp)
    return strays, abs(darkening / expected - 1), 5 * sigma / expected


def _furnace_results(group, case, scene, size: Size, spp=None, depth=50) -> list[Result]:
    spp = size.spp if spp is None else spp
    fixed, naive = _also_naive(
        size, lambda naive: furnace_errors(scene, _render(scene, 1, spp, depth, naive), spp)
    )
    n_strays, n_rel = (None, None) if naive is None else naive[:2]
    return [
        Result(group, case, "stray pixels", fixed[0], 0, n_strays),
        Result(group, case, "|darkening / closed form - 1|", fixed[1], fixed[2], n_rel),
    ]


def far_small_sphere(distance: float, size: Size) -> list[Result]:
    """Radius 1 at ``distance``, with a ``vfov`` so narrow that it fills the frame."""
    scene = furnace_ball(distance, width=size.width)
    return _furnace_results("far sphere", f"r=1 at D={distance:g}", scene, size)


def ball_reentries(scene: Scene, rays: int, *, naive=False, t_min=T_MIN, seed=0, targets=(0,)):
    """Of ``rays`` camera rays' Lambertian bounces off the scene's sphere 0 (convex, so nothing
    that leaves it meets it again), how many meet sphere 0 again (or any of ``targets``, the
    spheres that coincide with it): each is a self-hit (acne) or a path that went inside the
    ball and is trapped there.

    Returns ``(clear, grazing)``: the count for camera hits more than 0.01 (in cosine) from
    tangent, and for the nearly tangent rest. It uses the kernel's own arrays (``world.prepare``),
    hit test and scatter; the second hit test uses ``t_min``.
    """
    camera, world = prepare(scene, naive=naive)
    k_pixel, k_camera, k_scatter = jax.random.split(jax.random.key(seed), 3)
    pixel = jax.random.randint(k_pixel, (rays,), 0, camera.image_width * camera.image_height)
    keys = jax.random.split(k_camera, rays)
    counts = _reentries(
        camera, world.shapes[0], pixel, keys, k_scatter, t_min, world.naive, tuple(targets)
    )
    return int(counts[0]), int(counts[1])


@functools.partial(jax.jit, static_argnames=("naive", "targets"))
def _reentries(camera, spheres, pixel, keys, k_scatter, t_min, naive, targets):
    ray = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, keys, pixel % camera.image_width, pixel // camera.image_width
    )
    rec = jax.vmap(lambda r: hit_spheres(spheres, r, jnp.int32(-1), naive=naive))(ray)
    dtype = camera.center.dtype
    sample = random_unit_vector(k_scatter, pixel.shape, dtype)
    out = jax.vmap(scatter_lambertian, in_axes=(0, 0, None))(sample, rec, jnp.full(3, 0.5, dtype))
    again = jax.vmap(lambda o, d, i: sphere_t(spheres, Ray(o, d), i, t_min, naive=naive))(
        rec.p, out.direction, rec.index
    )
    reentered = rec.hit & (rec.index == 0) & jnp.any(jnp.isfinite(again[:, list(targets)]), -1)
    cosine = jnp.abs(dot(unit(ray.direction), rec.normal))
    return jnp.sum(reentered & (cosine >= 0.01)), jnp.sum(reentered & (cosine < 0.01))


def far_sphere_reentry(distance: float, size: Size) -> list[Result]:
    """Ray-level: of a million bounces off the far ball, none may meet it again."""
    scene = furnace_ball(distance, width=size.width)
    fixed, naive = _also_naive(size, lambda naive: ball_reentries(scene, size.rays, naive=naive))
    what = f"of {size.rays:,} bounces: re-entering the ball"
    return [
        Result("far sphere", f"r=1 at D={distance:g}", what, fixed[0], 0, naive and naive[0]),
    ]


def tangent_hits(size: Size) -> list[Result]:
    """Camera rays that graze a unit ball (angles from ``asin(1/D) (1 - 1e-2)`` to
    ``(1 - 1e-7)`` off its centre) hit it from outside: every hit is a front face. A back face
    here turns the normal inward, and the Lambertian bounce goes into the ball."""
    n = size.rays // 16
    rng = np.random.default_rng(1)
    results = []
    for distance in (10.0, 1e3, 1e5):
        alpha = math.asin(1.0 / distance) * (1 - np.geomspace(1e-7, 1e-2, n))
        phi = rng.uniform(0, 2 * math.pi, n)
        direction = 10.0 * np.stack(
            [np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), -np.cos(alpha)], -1
        )
        center = np.broadcast_to([0.0, 0.0, -distance], direction.shape)
        args = tuple(jnp.asarray(x, jnp.float32) for x in (center, 0 * direction, direction))

        def back_faces(naive, args=args):
            rec = _hit_pairs(*args, naive=naive)
            return int(np.sum(np.asarray(rec.hit & ~rec.front_face)))

        fixed, naive = _also_naive(size, back_faces)
        results.append(
            Result(
                "grazing",
                f"tangent camera rays, D={distance:g}",
                f"of {n:,} hits from outside: back faces",
                fixed,
                0,
                naive,
            )
        )
    return results


@functools.partial(jax.jit, static_argnames="naive")
def _hit_pairs(center, origin, direction, naive=False):
    """``hit_spheres`` for ray ``k`` against a unit ball at ``center[k]`` alone."""

    def one(c, o, d):
        return hit_spheres(
            Spheres(c[None], jnp.ones(1, c.dtype)), Ray(o, d), jnp.int32(-1), naive=naive
        )

    return jax.vmap(one)(center, origin, direction)


def tangent_rays(size: Size) -> list[Result]:
    """Rays passing a unit ball at ``1 + e`` from its centre, 10 and 1e4 units away: a hit
    exactly when ``e < 0``, for every ``|e|`` above what float32 data can hold at that distance
    (``20 eps D``, the closest approach's own error); and an exactly tangent ray: a hit at 5."""
    rng = np.random.default_rng(0)
    n = size.rays // 64
    results = []
    for distance in (10.0, 1e4):
        floor = 20 * 2.0**-24 * distance
        e = np.concatenate([s * np.geomspace(floor, 1e-1, n // 2) for s in (-1.0, 1.0)])
        direction = _unit(rng.normal(size=(len(e), 3)))
        side = _unit(np.cross(direction, rng.normal(size=(len(e), 3))))
        origin = rng.uniform(-1, 1, (len(e), 3))
        center = origin + distance * direction + (1.0 + e)[:, None] * side
        # The truth for the float32 numbers the kernel sees, in float64.
        center, origin, direction = (
            np.float32(x).astype(np.float64) for x in (center, origin, direction)
        )
        oc = center - origin
        along = np.sum(oc * direction, -1) / np.sum(direction * direction, -1)
        closest = np.linalg.norm(oc - along[:, None] * direction, axis=-1)
        decidable = np.abs(closest - 1.0) > floor
        args = tuple(jnp.asarray(x, jnp.float32) for x in (center, origin, direction))

        def wrong(naive, args=args, truth=closest < 1.0, decidable=decidable):
            hit = np.asarray(_hit_pairs(*args, naive=naive).hit)
            return int(np.sum((hit != truth) & decidable))

        fixed, naive = _also_naive(size, wrong)
        results.append(
            Result(
                "grazing",
                f"passing at 1 + e, D={distance:g}, |e| > {floor:.1g}",
                f"of {int(decidable.sum()):,}: wrong hit or miss",
                fixed,
                0,
                naive,
            )
        )
    # Exactly tangent in float32: from (0, 1, 0) along -z past a unit ball at (0, 0, -5).
    args = (jnp.float32([[0, 0, -5]]), jnp.float32([[0, 1, 0]]), jnp.float32([[0, 0, -1]]))

    def tangent_error(naive):
        rec = _hit_pairs(*args, naive=naive)
        return abs(float(rec.t[0]) - 5.0)

    fixed, naive = _also_naive(size, tangent_error)
    results.append(Result("grazing", "exactly tangent ray", "|t - 5|", fixed, 1e-5, naive))
    return results


def tiny_and_huge(radius: float, size: Size) -> list[Result]:
    """A ball of ``radius`` at distance ``4 radius`` (``vfov`` 40): the furnace must not care
    about scale."""
    scene = furnace_ball(4.0 * radius, radius, width=size.width, vfov=40.0)
    return _furnace_results("radius", f"r={radius:g} at 4r", scene, size)


def zero_fuzz_metal(size: Size) -> list[Result]:
    """A perfect mirror of albedo 0.5 under the white sky: one reflection, then the sky."""
    scene = furnace_ball(4.0, width=size.width, vfov=40.0, material=Metal((0.5,) * 3, 0.0))
    return _furnace_results("materials", "zero-fuzz metal ball", scene, size)


# --- moving the whole world -------------------------------------------------------------------

OFFSET_DIRECTION = (0.7431, -0.3113, 0.5919)
"""Moves along this have digits that float64 cannot hold exactly at 1e6: not trivially exact."""


def translated(scene: Scene, offset) -> Scene:
    """``scene`` with every sphere and the camera (``lookfrom``, ``lookat``) moved by ``offset``."""
    offset = np.asarray(offset, np.float64)

    def move(p):
        return tuple(float(x) for x in np.asarray(p, np.float64) + offset)

    spheres = tuple(dataclasses.replace(s, center=move(s.center)) for s in scene.spheres)
    moved = dataclasses.replace(scene, spheres=spheres)
    return moved.with_camera(lookfrom=move(scene.camera.lookfrom), lookat=move(scene.camera.lookat))


def _lesson(width: int) -> Scene:
    return builtin_scene("lesson_camera").with_camera(image_width=width)


@functools.lru_cache(maxsize=8)
def _lesson_render(width: int, spp: int, depth: int, naive: bool) -> np.ndarray:
    return _render(_lesson(width), 5, spp, depth, naive)


def moved_scene(distance: float, size: Size) -> list[Result]:
    """The lesson scene and its camera moved ``distance`` from the origin, same key: the same
    image (the kernel works in the camera's frame, set up in float64 on the host)."""
    moved = translated(_lesson(size.width), distance * np.asarray(OFFSET_DIRECTION))
    spp, depth = max(2, size.spp // 4), 10

    def difference(naive):
        return np.abs(
            _render(moved, 5, spp, depth, naive) - _lesson_render(size.width, spp, depth, naive)
        )

    diff, diff_naive = _also_naive(size, difference)
    case = f"lesson scene moved {distance:g}"
    few = max(1, diff.shape[0] * diff.shape[1] // 200)

    def changed(d):
        return None if d is None else int(np.sum(d.max(-1) > 0.01))

    return [
        Result(
            "moved",
            case,
            "mean |difference|",
            float(diff.mean()),
            1e-4,
            None if diff_naive is None else float(diff_naive.mean()),
        ),
        Result(
            "moved", case, "pixels differing by > 0.01", changed(diff), few, changed(diff_naive)
        ),
    ]


# --- the radius-1000 ground -------------------------------------------------------------------


def ground_scene(width: int, vfov: float = 30.0, lookat=(0.0, 0.5, -10.0)) -> Scene:
    """The book's radius-1000 ground, Lambertian 0.5, alone under a white sky, seen from 2 units
    above it looking a little down: near ground, grazing far ground, the horizon and the sky."""
    settings = CameraSettings(
        image_width=width, vfov=vfov, lookfrom=(0.0, 2.0, 0.0), lookat=lookat, max_depth=50
    )
    return Scene(settings, (Sphere((0.0, -1000.0, 0.0), 1000.0, GREY),), ConstantSky())


def _ground_errors(scene: Scene, image: np.ndarray) -> tuple[int, float]:
    """``(stray pixels, max |row mean - 0.5|)`` over the rows of pixels wholly on the ground."""
    ball = scene.spheres[0]
    inside, outside = ball_masks(scene.camera, ball.center, ball.radius)
    strays = stray_pixels(image, inside, outside, 0.5, 1.0)
    rows = [0.5 - image[j, inside[j], 0].mean() for j in range(image.shape[0]) if inside[j].any()]
    return strays, float(np.max(np.abs(rows)))


def ground(size: Size) -> list[Result]:
    """No self-hits (acne) anywhere on the ground, no darkening toward the horizon."""
    scene = ground_scene(size.width * 2)
    fixed, naive = _also_naive(
        size, lambda naive: _ground_errors(scene, _render(scene, 2, size.spp, 50, naive))
    )
    naive = (None, None) if naive is None else naive
    case = "radius-1000 ground"
    return [
        Result("ground", case, "stray pixels", fixed[0], 0, naive[0]),
        Result(
            "ground", case, "max |row mean - 0.5| toward the horizon", fixed[1], EXACT, naive[1]
        ),
    ]


T_MIN_SWEEP = (0.0, 1e-5, 1e-4, 1e-3, 1e-2)


def ground_t_min_sweep(size: Size) -> list[Result]:
    """Bounces off the ground that meet it again, for each ``t_min`` (bounces from nearly
    tangent camera hits apart: see ``tangent_hits``). The naive test needs ``t_min`` to hide its
    acne, and no value hides all of it; raytrace needs none."""
    scene = ground_scene(size.width * 2)
    what = f"of {size.rays:,} bounces: re-hitting the ground"
    results = []
    for t_min in T_MIN_SWEEP:

        def count(naive, t_min=t_min):
            return ball_reentries(scene, size.rays, naive=naive, t_min=t_min, seed=3)[0]

        fixed, naive = _also_naive(size, count)
        results.append(Result("ground", f"t_min = {t_min:g}", what, fixed, 0, naive))
    return results


# --- glass and overlaps -----------------------------------------------------------------------


def inside_glass(size: Size) -> list[Result]:
    """The camera inside a glass ball (index 1.5, radius 1), 0.9 from its centre, looking through
    it. By the sphere's symmetry a ray meets the surface at the same angle every time, so a ray
    whose line passes the centre closer than ``1/1.5`` escapes (exactly 1: glass attenuates
    nothing) and one farther is trapped by total internal reflection for good (exactly 0)."""
    b, n = 0.9, 1.5
    settings = CameraSettings(
        image_width=size.width,
        aspect_ratio=1.0,
        vfov=130.0,
        lookfrom=(0.0, 0.0, b),
        lookat=(0.0, 0.0, -1.0),
        max_depth=20,
    )
    scene = Scene(settings, (Sphere((0.0, 0.0, 0.0), 1.0, Dielectric(n)),), ConstantSky())
    # The line at angle phi to the axis passes the centre at b sin(phi).
    inside, outside = cone_masks(settings, (0.0, 0.0, -1.0), math.asin(1 / (n * b)))
    fixed, naive = _also_naive(
        size,
        lambda naive: stray_pixels(_render(scene, 3, size.spp, 20, naive), inside, outside, 1, 0),
    )
    return [Result("glass", "camera inside glass: TIR cone", "stray pixels", fixed, 0, naive)]


def nested_bubble(size: Size, depth: int = 1000) -> list[Result]:
    """The book's hollow glass ball (radius 0.5, index 1.5, with an air bubble of radius 0.4,
    index 1/1.5, inside) under a white sky is exactly 1: glass attenuates nothing, and every
    path escapes (``depth`` is deep enough that none is cut short).

    Except on one ring, in the book's model itself: a camera ray passing the centre at just under
    0.4 refracts into the bubble within a hair of the critical angle, and its chord through the
    bubble is shorter than ``t_min``; the exit is skipped and total internal reflection traps the
    ray in the glass (float64 does this too, for rays within about 1e-5 of the ring). So the
    pixels the ring crosses (the cone of rays passing the centre at 0.4) are not judged.
    """
    settings = CameraSettings(
        image_width=size.width,
        aspect_ratio=1.0,
        vfov=40.0,
        lookfrom=(0.0, 0.0, 2.0),
        lookat=(0.0, 0.0, 0.0),
        max_depth=depth,
    )
    spheres = (
        Sphere((0.0, 0.0, 0.0), 0.5, Dielectric(1.5)),
        Sphere((0.0, 0.0, 0.0), 0.4, Dielectric(1.0 / 1.5)),
    )
    scene = Scene(settings, spheres, ConstantSky())
    inside, outside = ball_masks(settings, (0.0, 0.0, 0.0), 0.4)  # off the critical ring
    fixed, naive = _also_naive(
        size,
        lambda naive: stray_pixels(
            _render(scene, 4, size.spp, depth, naive), inside, outside, 1, 1
        ),
    )
    return [Result("glass", "nested bubble", "pixels not exactly 1", fixed, 0, naive)]


def overlapping(size: Size) -> list[Result]:
    """A coincident duplicate, and a ball hidden inside another, render as the single ball."""
    base = furnace_ball(4.0, width=size.width, vfov=40.0)
    ball = base.spheres[0]
    variants = {
        "coincident duplicate ball": (ball, ball),
        "ball hidden inside a ball": (ball, Sphere((0.2, -0.1, 0.1), 0.6, GREY)),
    }
    results = []
    for case, spheres in variants.items():
        scene = dataclasses.replace(base, spheres=spheres)
        results += _furnace_results("overlap", case, scene, size)
    return results


def coincident_twins(size: Size) -> list[Result]:
    """Ray-level: no bounce off a ball meets its coincident duplicate (a second copy, which the
    ray did not leave and so tests in full)."""
    base = furnace_ball(4.0, width=size.width, vfov=40.0)
    twins = dataclasses.replace(base, spheres=base.spheres * 2)

    def count(naive):
        return ball_reentries(twins, size.rays, naive=naive, targets=(0, 1))[0]

    fixed, naive = _also_naive(size, count)
    what = f"of {size.rays:,} bounces: hitting either twin"
    return [Result("overlap", "coincident duplicate ball", what, fixed, 0, naive)]


def overlapping_f32_f64(size: Size) -> list[Result]:
    """A Lambertian ball and a glass ball intersecting (light bounces in the crease and through
    the seam): float32 against float64."""
    scene = dataclasses.replace(
        furnace_ball(4.0, width=size.width, vfov=50.0),
        spheres=(
            Sphere((-0.5, 0.0, 0.0), 0.8, Lambertian((0.7, 0.3, 0.2))),
            Sphere((0.5, 0.1, 0.0), 0.8, Dielectric(1.5)),
        ),
        sky=GradientSky(),
    )
    z2, zmax = f32_f64_agreement(scene, size, spp=max(4, size.spp // 4), depth=20)
    return _z_results("overlap", "intersecting matte and glass", z2, zmax, size)


# --- camera extremes --------------------------------------------------------------------------


def narrow_vfov(size: Size) -> list[Result]:
    """``vfov`` 1e-3 degrees: a radius-1 ball placed where it fills the frame (D about 1.9e5)."""
    vfov = 1e-3
    distance = 1.0 / math.sin(math.atan(0.6 * math.tan(math.radians(vfov) / 2)))
    scene = furnace_ball(distance, width=size.width, vfov=vfov)
    return _furnace_results("camera", "vfov 1e-3", scene, size)


def wide_vfov(size: Size) -> list[Result]:
    """``vfov`` 179.9 degrees over the radius-1000 ground (the frame's edges look almost at right
    angles to the view).

    ``t_min`` is in units of the camera ray's direction ``pixel_sample - origin``, which at this
    frame's corners is 2300 focus distances long: with the default ``focus_dist`` of 10 the book
    ignores ground nearer than 23 units there. A small ``focus_dist`` (no defocus, so it changes
    nothing else) keeps all of the ground in view and leaves only float32 to judge.
    """
    scene = ground_scene(size.width * 2, vfov=179.9, lookat=(0.0, 2.0, -10.0))
    scene = scene.with_camera(focus_dist=0.1)
    fixed, naive = _also_naive(
        size, lambda naive: _ground_errors(scene, _render(scene, 6, size.spp, 50, naive))[0]
    )
    return [Result("camera", "vfov 179.9 over the ground", "stray pixels", fixed, 0, naive)]


def vup_near_view(size: Size, angle: float = 1e-6) -> list[Result]:
    """``vup`` ``angle`` radians from the view direction: the same image as with ``vup`` at right
    angles to the view in the same plane (the camera's basis is computed in float64)."""
    scene = _lesson(size.width).with_camera(lookfrom=(2.7, 3.1, 1.3))  # no symmetry to help
    c = scene.camera
    view = _unit(np.subtract(c.lookat, c.lookfrom))
    up = np.asarray(c.vup, np.float64)
    perpendicular = _unit(up - (up @ view) * view)
    tilted = math.cos(angle) * view + math.sin(angle) * perpendicular
    spp = max(2, size.spp // 4)

    def difference(naive):
        ref = _render(scene.with_camera(vup=tuple(perpendicular)), 7, spp, 10, naive)
        got = _render(scene.with_camera(vup=tuple(tilted)), 7, spp, 10, naive)
        return float(np.abs(got - ref).mean())

    fixed, naive = _also_naive(size, difference)
    case = f"vup {angle:g} rad from the view"
    return [Result("camera", case, "mean |difference|", fixed, 1e-4, naive)]


def one_pixel(size: Size) -> list[Result]:
    """A 1x1 image of the furnace ball: the pixel's mean is ``1 - 0.5 x`` the covered fraction."""
    scene = furnace_ball(4.0, width=1, vfov=40.0)
    spp = size.spp * 256
    covered = math.pi * disk_radius_px(scene.camera, 4.0, 1.0) ** 2  # the disk is in the pixel
    value = float(_render(scene, 8, spp, 50)[0, 0, 0])
    sigma = 0.5 * math.sqrt(covered * (1 - covered) / spp)
    z = abs(value - (1 - 0.5 * covered)) / sigma
    return [Result("camera", "1x1 image", "|value - exact| / sigma", z, 5.0)]


def one_sample(size: Size) -> list[Result]:
    """1 sample per pixel: still exact where the answer is exact."""
    scene = furnace_ball(10.0, width=size.width)
    inside, outside = ball_masks(scene.camera, (0.0, 0.0, 0.0), 1.0)
    strays = stray_pixels(_render(scene, 9, 1, 50), inside, outside, 0.5, 1.0)
    return [Result("camera", "1 spp", "stray pixels", strays, 0)]


# The child reads its own high-water mark from /proc (VmHWM): Linux carries ru_maxrss over an
# exec from the forked parent, so a big parent would make every child look as big.
_PEAK = """
import re, resource, sys, jax, raytrace as rt
w, h, spp = (int(x) for x in sys.argv[1:4])
scene = rt.scene.white_furnace_scene(0.5, image_width=w, image_height=h)
image = rt.render(None, scene, jax.random.key(0), spp, 2)
assert image.shape == (h, w, 3)
try:
    with open("/proc/self/status") as f:
        print(re.search(r"VmHWM:\\s*(\\d+) kB", f.read()).group(1))
except OSError:
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def peak_mib(width: int, height: int, spp: int) -> float:
    """The peak memory (MiB) of a fresh process that renders a ``width x height`` furnace."""
    args = [sys.executable, "-c", _PEAK, str(width), str(height), str(spp)]
    out = subprocess.run(args, capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1]) / 1024  # KiB


def large_image(size: Size) -> list[Result]:
    """A very large image, in a fresh process: the peak memory above a 1x1 render stays within
    160 bytes per pixel (the float32 image is 12; the renderer keeps one per device, the result
    and a few temporaries) and does not grow with the sample count."""
    width, height = (1920, 1080) if size.width <= 32 else (3840, 2160)
    base = peak_mib(1, 1, 1)
    one, two = peak_mib(width, height, 1), peak_mib(width, height, 2)
    case = f"{width}x{height} image"
    per_pixel = (one - base) * 2**20 / (width * height)
    return [
        Result("camera", case, "peak bytes per pixel above a 1x1 render", per_pixel, 160),
        Result("camera", case, "peak MiB growth from 1 to 2 spp", two - one, 16),
    ]


# --- float32 against float64 ------------------------------------------------------------------


def _block_means(x: np.ndarray, block: int) -> np.ndarray:
    h, w = (s - s % block for s in x.shape[1:3])
    x = x[:, :h, :w].reshape(x.shape[0], h // block, block, w // block, block, 3)
    return x.mean(axis=(2, 4))


def f32_f64_agreement(scene: Scene, size: Size, spp: int, depth: int, block: int = 4):
    """``(mean z², max |z|)`` over 4x4-block means of ``size.runs`` independent float32 renders
    against as many float64 ones (other seeds): near 1 and a few when they agree within noise.
    A block without any noise must agree exactly (else ``mean z²`` is huge)."""
    runs = size.runs
    a = np.stack([_render(scene, 100 + s, spp, depth) for s in range(runs)])
    b = np.stack([_render(scene, 200 + s, spp, depth, precision="float64") for s in range(runs)])
    ba, bb = _block_means(a, block), _block_means(b, block)
    var = ba.var(axis=0, ddof=1) / runs + bb.var(axis=0, ddof=1) / runs
    noisy = var > 1e-12
    mismatched = np.sum(~noisy & (np.abs(ba.mean(0) - bb.mean(0)) > 1e-5))
    z = (ba.mean(0) - bb.mean(0))[noisy] / np.sqrt(var[noisy])
    return float(np.mean(z**2)) + 1e6 * float(mismatched), float(np.max(np.abs(z), initial=0))


def _z_results(group, case, z2, zmax, size: Size) -> list[Result]:
    # A t-like statistic with nu = 2 (runs - 1) degrees of freedom has E[z^2] = nu / (nu - 2):
    # allow 60% over it, and 6 for the largest of a few hundred |z|.
    nu = 2 * (size.runs - 1)
    return [
        Result(group, case, "f32 vs f64: mean z^2 of 4x4 blocks", z2, 1.6 * nu / (nu - 2)),
        Result(group, case, "f32 vs f64: max |z| of 4x4 blocks", zmax, 6.0),
    ]


def book_scene_f32_f64(name: str, size: Size) -> list[Result]:
    """A book scene's converged means agree, float32 against float64 (other seeds)."""
    width = {"final_cover": size.width * 3 // 4}.get(name, size.width)
    scene = builtin_scene(name).with_camera(image_width=width)
    z2, zmax = f32_f64_agreement(scene, size, max(2, size.spp // 4), depth=20)
    return _z_results("f32 vs f64", name, z2, zmax, size)


# --- never a NaN: fuzzed scenes, debug_nans, checkify, gradients ------------------------------

FUZZ_NUMBERS = 48
"""How many numbers in [0, 1] ``fuzzed_scene`` turns into a scene."""


def fuzzed_scene(u: Sequence[float], width: int = 8) -> Scene:
    """A scene and camera from ``FUZZ_NUMBERS`` numbers in [0, 1] (0 and 1 are the extremes):
    four balls (a matte, a metal of fuzz 0..2, a glass of index 0.3..3, a glass of index 1.5, so
    every scene traces the same kernel) of radii 1e-3..1e4 up to 1e6 from the origin; a camera
    0.1..100 sizes away, ``vfov`` 1e-3..179.9, ``vup`` 1e-6 rad..90 degrees from the view,
    sometimes defocus; a gradient or constant sky."""
    u = iter(np.clip(np.asarray(u, np.float64), 0.0, 1.0))

    def take(low=0.0, high=1.0):
        return low + (high - low) * next(u)

    def log(low, high):
        return 10.0 ** take(math.log10(low), math.log10(high))

    def direction():
        z, phi = take(-1, 1), take(0, 2 * math.pi)
        r = math.sqrt(max(0.0, 1 - z * z))
        return np.array([r * math.cos(phi), r * math.sin(phi), z])

    def colour():
        return tuple(take() for _ in range(3))

    scale = log(1e-2, 1e3)
    origin = (log(1.0, 1e6 + 1) - 1) * direction()
    materials = [
        Lambertian(colour()),
        Metal(colour(), take(0, 2)),
        Dielectric(log(0.3, 3.0)),
        Dielectric(1.5),
    ]
    spheres = []
    for material in materials:
        radius = scale * log(0.1, 10.0)
        center = origin + scale * np.array([take(-3, 3) for _ in range(3)])
        spheres.append(Sphere(tuple(float(x) for x in center), radius, material))
    lookat = origin + scale * np.array([take(-1, 1) for _ in range(3)])
    lookfrom = lookat + scale * log(0.1, 100.0) * direction()
    view = _unit(lookat - lookfrom)
    # vup at an angle 1e-6 rad .. 90 degrees from the view, toward a direction across it
    helper = np.eye(3)[int(np.argmin(np.abs(view)))]
    across = _unit(np.cross(view, helper))
    turn = take(0, 2 * math.pi)
    across = math.cos(turn) * across + math.sin(turn) * np.cross(view, across)
    tilt = log(1e-6, math.pi / 2)
    vup = math.cos(tilt) * view * (1 if take() < 0.5 else -1) + math.sin(tilt) * across
    defocus = max(0.0, take(-10.0, 10.0))
    distance = float(np.linalg.norm(lookat - lookfrom))
    settings = CameraSettings(
        image_width=width,
        aspect_ratio=1.0,
        vfov=log(1e-3, 179.9),
        lookfrom=tuple(float(x) for x in lookfrom),
        lookat=tuple(float(x) for x in lookat),
        vup=tuple(float(x) for x in vup),
        defocus_angle=defocus,
        focus_dist=distance * log(0.1, 10.0),
        samples_per_pixel=2,
        max_depth=8,
    )
    sky = GradientSky() if take() < 0.7 else ConstantSky(tuple(2 * c for c in colour()))
    return Scene(settings, tuple(spheres), sky).with_camera()  # validated


def non_finite_values(scene: Scene, seed: int = 0, naive: bool = False) -> int:
    """How many values of the scene's render (its own spp and depth) are NaN or infinite."""
    image = render(None, scene, jax.random.key(seed), naive=naive)
    return int(np.sum(~np.isfinite(np.asarray(image))))


def fuzzed_scenes(size: Size, seed: int = 0) -> list[Result]:
    """Random scenes and cameras: never a NaN or Inf, also with ``jax_debug_nans`` on (which
    raises on a NaN in any kernel's output, the wavefront's whole state included)."""
    rng = np.random.default_rng(seed)
    scenes = [fuzzed_scene(rng.random(FUZZ_NUMBERS)) for _ in range(size.fuzz)]
    fixed, naive = _also_naive(
        size, lambda naive: sum(non_finite_values(s, k, naive) for k, s in enumerate(scenes))
    )
    raised = 0
    with jax.debug_nans(True):
        for k, s in enumerate(scenes[: max(3, size.fuzz // 4)]):
            try:
                non_finite_values(s, k)
            except FloatingPointError:
                raised += 1
    case = f"{size.fuzz} random scenes"
    return [
        Result("fuzz", case, "non-finite pixel values", fixed, 0, naive),
        Result("fuzz", case, "jax_debug_nans errors", raised, 0),
    ]


def checkify_nans(scene: Scene, seed: int = 0, bounces: int = 4) -> str | None:
    """``checkify``'s NaN check on every operation of ``trace.bounce``, for one camera ray per
    pixel of the scene followed for ``bounces`` segments: the first error's message, or None."""
    camera, world = prepare(scene)
    n = camera.image_width * camera.image_height
    keys = jax.random.split(jax.random.key(seed), n + bounces).reshape(-1)
    pixel = jnp.arange(n)
    rays = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, keys[:n], pixel % camera.image_width, pixel // camera.image_width
    )
    paths = jax.vmap(camera_path, in_axes=(0, None))(rays, bounces)
    error, _ = _checked_bounces(world, paths, keys[n:])
    return error.get()


@jax.jit
def _checked_bounces(world, paths, keys):
    from jax.experimental import checkify

    def step(paths, key):
        lane_keys = jax.random.split(key, paths.depth.shape[0])
        paths, radiance, _ = jax.vmap(bounce, in_axes=(None, 0, 0))(world, lane_keys, paths)
        return paths, radiance

    def run(paths):
        return jax.lax.scan(step, paths, keys)

    return checkify.checkify(run, errors=checkify.nan_checks)(paths)


def checkify_bounces(size: Size, seed: int = 1) -> list[Result]:
    """``checkify_nans`` on random scenes."""
    rng = np.random.default_rng(seed)
    scenes = [fuzzed_scene(rng.random(FUZZ_NUMBERS)) for _ in range(max(3, size.fuzz // 2))]
    errors = sum(checkify_nans(s, k) is not None for k, s in enumerate(scenes))
    case = f"checkify on bounce, {len(scenes)} scenes"
    return [Result("fuzz", case, "scenes with a NaN", errors, 0)]


HARD_RAYS = (  # origin, direction, the sphere it leaves; against a unit ball at (0, 0, -5)
    ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), -1),  # the ball is behind
    ((0.0, 5.0, 0.0), (0.0, 0.0, -1.0), -1),  # a clear miss
    ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0), -1),  # exactly tangent
    ((0.0, 1.0, 0.0), (0.0, 1e-7, -1.0), -1),  # only just missing
    ((0.0, 0.0, -4.0), (0.0, 0.0, 1.0), 0),  # leaving it outward
    ((0.0, 0.0, -4.0), (0.0, 0.0, -1.0), 0),  # going back into the ball it left
    ((0.0, 0.0, -4.0), (1.0, 0.0, 0.0), 0),  # tangent, from its surface
    ((0.0, 0.0, -5.0), (1.0, 0.5, 0.0), -1),  # from inside
    ((0.3, 0.2, 0.0), (0.0, 0.0, -1.0), -1),  # a plain hit
)


def gradients(size: Size) -> list[Result]:
    """Gradients of a hit (its ``t`` and normal) with respect to the ray's origin and direction
    and the ball's centre and radius, for ``HARD_RAYS``; and forward-mode derivatives of the
    radiance through the whole ``ray_color`` loop with respect to the sphere centres."""

    def hit(origin, direction, center, radius, left):
        rec = hit_spheres(Spheres(center[None], radius[None]), Ray(origin, direction), left)
        return jnp.where(rec.hit, rec.t, 0.0) + jnp.sum(rec.normal)

    grad = jax.jit(jax.grad(hit, argnums=(0, 1, 2, 3)))
    center, radius = jnp.float32([0.0, 0.0, -5.0]), jnp.float32(1.0)
    bad = 0
    for origin, direction, left in HARD_RAYS:
        g = grad(jnp.float32(origin), jnp.float32(direction), center, radius, jnp.int32(left))
        bad += sum(int(np.sum(~np.isfinite(np.asarray(x)))) for x in g)

    camera, world = prepare(builtin_scene("lesson_camera").with_camera(image_width=8))
    n = camera.image_width * camera.image_height
    keys = jax.random.split(jax.random.key(0), 2 * n)
    pixel = jnp.arange(n)
    rays = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, keys[:n], pixel % camera.image_width, pixel // camera.image_width
    )

    def radiance(centers):
        balls = dataclasses.replace(world.shapes[0], center=centers)
        w = dataclasses.replace(world, shapes=(balls, *world.shapes[1:]))
        return jax.vmap(lambda k, r: ray_color(w, k, r, 10))(keys[n:], rays)

    centers = world.shapes[0].center
    _, tangent = jax.jit(lambda c: jax.jvp(radiance, (c,), (jnp.ones_like(c),)))(centers)
    bad_forward = int(np.sum(~np.isfinite(np.asarray(tangent))))
    return [
        Result(
            "gradients", f"{len(HARD_RAYS)} hard rays", "non-finite d(t, normal)/d(inputs)", bad, 0
        ),
        Result(
            "gradients",
            "ray_color, forward mode",
            "non-finite d(radiance)/d(centres)",
            bad_forward,
            0,
        ),
    ]


# --- the whole suite --------------------------------------------------------------------------

FAR_DISTANCES = (10.0, 1e3, 1e4, 1e5)
MOVE_DISTANCES = (1e3, 1e4, 1e5, 1e6)
BOOK_SCENES = ("lesson_camera", "lesson_wide", "white_furnace", "final_cover")

Case = Callable[[Size], list[Result]]


def cases(quick: bool = False) -> list[tuple[str, Case]]:
    """Every case as ``(name, function of a Size)``; ``quick`` leaves out the large image."""
    out: list[tuple[str, Case]] = []
    for d in FAR_DISTANCES:
        out.append((f"far sphere {d:g}", functools.partial(far_small_sphere, d)))
        out.append((f"far sphere re-entry {d:g}", functools.partial(far_sphere_reentry, d)))
    out += [(f"moved {d:g}", functools.partial(moved_scene, d)) for d in MOVE_DISTANCES]
    out += [
        ("ground", ground),
        ("ground t_min sweep", ground_t_min_sweep),
        ("tangent hits", tangent_hits),
        ("tangent rays", tangent_rays),
        ("inside glass", inside_glass),
        ("nested bubble", nested_bubble),
        ("zero-fuzz metal", zero_fuzz_metal),
        ("tiny radius", functools.partial(tiny_and_huge, 1e-4)),
        ("huge radius", functools.partial(tiny_and_huge, 1e4)),
        ("overlapping", overlapping),
        ("coincident twins", coincident_twins),
        ("overlapping f32 vs f64", overlapping_f32_f64),
        ("vfov 1e-3", narrow_vfov),
        ("vfov 179.9", wide_vfov),
        ("vup near the view", vup_near_view),
        ("1x1 image", one_pixel),
        ("1 spp", one_sample),
    ]
    if not quick:
        out.append(("large image", large_image))
    out += [(f"f32 vs f64 {n}", functools.partial(book_scene_f32_f64, n)) for n in BOOK_SCENES]
    out += [("fuzzed scenes", fuzzed_scenes), ("checkify", checkify_bounces)]
    out.append(("gradients", gradients))
    return out


def run_cases(
    quick: bool = False, progress: Callable[[str, float], None] | None = None
) -> list[Result]:
    """Run every case (``quick``: smaller images, fewer samples, no large image); ``progress``
    is told each case's name and seconds as it ends."""
    size = Size.of(quick)
    results = []
    for name, case in cases(quick):
        t0 = time.perf_counter()
        results += case(size)
        if progress is not None:
            progress(name, time.perf_counter() - t0)
    return results


def _number(x) -> str:
    if x is None:
        return "-"
    x = float(x)
    if math.isfinite(x) and x == int(x) and abs(x) < 1e7:
        return str(int(x))
    return f"{x:.3g}"


def format_table(results: Sequence[Result]) -> str:
    """The report: a row per measured error (float32, its tolerance, the naive mode's value),
    then how many passed."""
    header = ("group", "case", "measure", "float32", "tol", "naive", "")
    rows = [header] + [
        (
            r.group,
            r.case,
            r.measure,
            _number(r.error),
            _number(r.tolerance),
            _number(r.naive),
            "ok" if r.passed else "FAIL",
        )
        for r in results
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]

    def line(row):
        cells = [
            c.rjust(w) if i in (3, 4, 5) else c.ljust(w)
            for i, (c, w) in enumerate(zip(row, widths))
        ]
        return "  ".join(cells).rstrip()

    failed = sum(not r.passed for r in results)
    summary = f"{len(results) - failed} of {len(results)} passed"
    if failed:
        summary += f"; {failed} FAILED"
    lines = [line(rows[0]), "  ".join("-" * w for w in widths)]
    return "\n".join(lines + [line(r) for r in rows[1:]] + [summary])


__all__ = [
    "BOOK_SCENES",
    "FAR_DISTANCES",
    "FUZZ_NUMBERS",
    "MOVE_DISTANCES",
    "Result",
    "Size",
    "ball_masks",
    "ball_reentries",
    "cases",
    "checkify_nans",
    "cone_masks",
    "disk_radius_px",
    "f32_f64_agreement",
    "fill_vfov",
    "format_table",
    "furnace_ball",
    "furnace_errors",
    "fuzzed_scene",
    "ground_scene",
    "non_finite_values",
    "peak_mib",
    "run_cases",
    "stray_pixels",
    "translated",
]
