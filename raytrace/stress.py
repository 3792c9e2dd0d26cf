"""The numerical stress suite: float32 is the default everywhere, and it must not lie.

Each case renders (or traces) something whose right answer is known without a renderer, measures
how far raytrace's float32 result is from it, and says what error it tolerates. Most answers are
exact, thanks to the *white furnace*: under a constant white sky a convex Lambertian (or zero-fuzz
metal) ball of albedo 0.5 gives exactly 0.5 for every sample that sees it (one bounce, then the
sky) and the sky exactly 1, so a pixel wholly on the ball is exactly 0.5, one wholly off it exactly
1, and the summed darkening is ``0.5 ×`` the ball's projected area. A glass ball under a white sky
is exactly 1 wherever its light escapes. Any other value is a float32 lie: a self-hit, a ray
trapped inside the ball, a false hit or miss.

Every case is also measured in the deliberately naive mode (``render(..., naive=True)``: the
book's textbook quadratic in float32, world coordinates, no knowledge of the sphere a ray left),
to show what each of raytrace's defences is for. ``run_cases`` runs them all and ``format_table``
prints the report that ``raytrace stress`` shows.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import subprocess
import sys
import time
from collections.abc import Callable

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
from .world import camera_from_settings, prepare

GREY = Lambertian((0.5, 0.5, 0.5))
EXACT = 1e-6
"""Pixels that must be exact are compared with this slack (an average of 0.5s is exact)."""


@dataclasses.dataclass(frozen=True)
class Result:
    """One measured error. ``error``: raytrace in float32; ``naive``: the same measure in the
    naive mode (None where it does not apply); the case passes when ``error <= tolerance``."""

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
    """How hard to push: image width, samples per pixel, rays for the ray-level cases, runs."""

    width: int
    spp: int
    rays: int
    runs: int
    fuzz: int

    @classmethod
    def of(cls, quick: bool) -> Size:
        return cls(32, 16, 1 << 20, 6, 12) if quick else cls(64, 64, 1 << 21, 8, 60)


def _render(scene: Scene, seed: int, spp: int, depth: int, naive=False, precision="float32"):
    image = render(None, scene, jax.random.key(seed), spp, depth, naive=naive, precision=precision)
    return np.asarray(image, np.float64)


# --- what a pixel sees, in float64 ------------------------------------------------------------


def pixel_rays(settings: CameraSettings, grid: int) -> tuple[np.ndarray, np.ndarray]:
    """The camera centre ``[3]`` and the directions ``[H, W, grid + 1, grid + 1, 3]`` to a
    ``(grid + 1)²`` lattice spanning each pixel's jitter square (edges included), in float64."""
    cam = camera_from_settings(settings)
    offsets = np.linspace(-0.5, 0.5, grid + 1)
    height, width = settings.image_height, settings.image_width
    jj, ii = np.mgrid[0:height, 0:width].astype(np.float64)
    dy, dx = np.meshgrid(offsets, offsets, indexing="ij")
    x = ii[..., None, None] + dx
    y = jj[..., None, None] + dy
    points = cam.pixel00_loc + x[..., None] * cam.pixel_delta_u + y[..., None] * cam.pixel_delta_v
    return cam.center, points - cam.center


def _angles(directions: np.ndarray, axis: np.ndarray) -> np.ndarray:
    cos = directions @ axis / (np.linalg.norm(directions, axis=-1) * np.linalg.norm(axis))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def cone_masks(
    settings: CameraSettings, axis: np.ndarray, half_angle: float, grid: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """``(inside, outside)``, ``[H, W]``: pixels whose whole jitter square lies within (beyond)
    ``half_angle`` of the direction ``axis`` from the camera, decided in float64.

    The square is sampled on a lattice; a point between lattice points is within ``delta`` (the
    largest angle between neighbouring lattice points) of one, so the margin makes it rigorous.
    """
    _, d = pixel_rays(settings, grid)
    theta = _angles(d, np.asarray(axis, np.float64))
    unit = d / np.linalg.norm(d, axis=-1, keepdims=True)
    step = np.maximum(
        np.arccos(np.clip(np.sum(unit[..., 1:, :, :] * unit[..., :-1, :, :], -1), -1, 1)).max(
            axis=(-2, -1)
        ),
        np.arccos(np.clip(np.sum(unit[..., :, 1:, :] * unit[..., :, :-1, :], -1), -1, 1)).max(
            axis=(-2, -1)
        ),
    )
    delta = step  # half a lattice diagonal is at most one lattice step
    inside = theta.max(axis=(-2, -1)) < half_angle - delta
    outside = theta.min(axis=(-2, -1)) > half_angle + delta
    return inside, outside


def ball_masks(settings: CameraSettings, center, radius: float, grid: int = 8):
    """``cone_masks`` for a ball seen from outside: the rays that hit it form the cone of
    half-angle ``asin(r / D)`` about the direction to its centre."""
    axis = np.asarray(center, np.float64) - np.asarray(settings.lookfrom, np.float64)
    return cone_masks(settings, axis, math.asin(radius / np.linalg.norm(axis)), grid)


def disk_radius_px(settings: CameraSettings, distance: float, radius: float) -> float:
    """The image radius in pixels of an on-axis ball: ``tan(asin(r / D)) / (2 tan(vfov/2) / H)``."""
    pixel = 2 * math.tan(math.radians(settings.vfov) / 2) / settings.image_height
    return math.tan(math.asin(radius / distance)) / pixel


def stray_pixels(image, inside, outside, inside_value, outside_value) -> int:
    """Pixels wholly inside (outside) that are not exactly ``inside_value`` (``outside_value``)."""
    luminance = image[..., :3]
    bad_in = np.any(np.abs(luminance - inside_value) > EXACT, axis=-1) & inside
    bad_out = np.any(np.abs(luminance - outside_value) > EXACT, axis=-1) & outside
    return int(np.sum(bad_in) + np.sum(bad_out))


# --- the white furnace: far, tiny and huge balls, narrow fields of view -----------------------


def fill_vfov(distance: float, radius: float = 1.0, fill: float = 0.6) -> float:
    """The ``vfov`` (degrees) at which an on-axis ball fills ``fill`` of the frame's height."""
    return math.degrees(2 * math.atan(math.tan(math.asin(radius / distance)) / fill))


def furnace_ball(distance, radius=1.0, *, width=32, vfov=None, material=GREY, focus_dist=None):
    """A ball of ``radius`` at the origin, seen on-axis from ``(0, 0, distance)`` under a white
    sky, square image; ``vfov`` defaults to one where the ball fills 60% of the frame."""
    scene = white_furnace_scene(
        0.5,
        image_width=width,
        lookfrom=(0.0, 0.0, float(distance)),
        vfov=fill_vfov(distance, radius) if vfov is None else vfov,
        focus_dist=10.0 * radius if focus_dist is None else focus_dist,
    )
    return dataclasses.replace(scene, spheres=(Sphere((0.0, 0.0, 0.0), radius, material),))


def furnace_errors(scene: Scene, image: np.ndarray, spp: int) -> tuple[int, float, float]:
    """``(stray pixels, |relative darkening error|, its 5-sigma noise tolerance)`` for an
    on-axis albedo-0.5 ball in a white furnace (``furnace_ball``)."""
    settings, ball = scene.camera, scene.spheres[0]
    distance = float(np.linalg.norm(np.subtract(settings.lookfrom, ball.center)))
    inside, outside = ball_masks(settings, ball.center, ball.radius)
    strays = stray_pixels(image, inside, outside, 0.5, 1.0)
    radius_px = disk_radius_px(settings, distance, ball.radius)
    expected = 0.5 * math.pi * radius_px**2
    darkening = float(np.sum(1.0 - image[..., 0]))
    # Only the edge pixels are noisy: each sample there is 0.5 or 1, a variance <= 1/16.
    edge = np.sum(~inside & ~outside)
    sigma = math.sqrt(edge / 16 / spp)
    return strays, abs(darkening - expected) / expected, 5 * sigma / expected


def _furnace_results(group, case, scene, size, spp=None, depth=50, naive=True) -> list[Result]:
    spp = size.spp if spp is None else spp
    strays, rel, tol = furnace_errors(scene, _render(scene, 1, spp, depth), spp)
    if naive:
        n_strays, n_rel, _ = furnace_errors(scene, _render(scene, 1, spp, depth, naive=True), spp)
    else:
        n_strays = n_rel = None
    return [
        Result(group, case, "stray pixels", strays, 0, n_strays),
        Result(group, case, "|darkening / closed form - 1|", rel, tol, n_rel),
    ]


def far_small_sphere(distance: float, size: Size) -> list[Result]:
    """Radius 1 at ``distance``, a narrow ``vfov`` so it fills the frame."""
    scene = furnace_ball(distance, width=size.width)
    return _furnace_results("far sphere", f"r=1 at D={distance:g}", scene, size)


def ball_reentries(scene: Scene, rays: int, *, naive=False, t_min=T_MIN, seed=0) -> int:
    """Of ``rays`` camera rays' Lambertian bounces off the scene's sphere 0 (convex), how many
    meet sphere 0 again: each is a path trapped inside the ball or a self-hit (acne).

    The same kernel arrays as ``render`` (``world.prepare``), the renderer's own hit test and
    scatter; the second test uses ``t_min``.
    """
    camera, world = prepare(scene, naive=naive)
    textbook = world.textbook
    k_pixel, k_camera, k_scatter = jax.random.split(jax.random.key(seed), 3)
    n_pixels = camera.image_width * camera.image_height
    pixel = jax.random.randint(k_pixel, (rays,), 0, n_pixels)
    keys = jax.random.split(k_camera, rays)

    @jax.jit
    def count(camera, spheres, pixel, keys, k_scatter, t_min):
        ray = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
            camera, keys, pixel % camera.image_width, pixel // camera.image_width
        )
        rec = jax.vmap(lambda r: hit_spheres(spheres, r, jnp.int32(-1), textbook=textbook))(ray)
        sample = random_unit_vector(k_scatter, (rays,), camera.center.dtype)
        albedo = jnp.full(3, 0.5, camera.center.dtype)
        out = jax.vmap(scatter_lambertian, in_axes=(0, 0, None))(sample, rec, albedo)
        again = jax.vmap(
            lambda o, d, i: sphere_t(spheres, Ray(o, d), i, t_min, textbook=textbook)
        )(rec.p, out.direction, rec.index)
        on_ball = rec.hit & (rec.index == 0)
        return jnp.sum(on_ball & jnp.isfinite(again[:, 0]))

    return int(count(camera, world.spheres, pixel, keys, k_scatter, t_min))


def far_sphere_reentry(distance: float, size: Size) -> list[Result]:
    """Ray-level, a million bounces: a bounce off the convex ball must never meet it again."""
    scene = furnace_ball(distance, width=size.width)
    return [
        Result(
            "far sphere",
            f"r=1 at D={distance:g}",
            f"bounces re-entering the ball (of {size.rays:,})",
            ball_reentries(scene, size.rays),
            0,
            ball_reentries(scene, size.rays, naive=True),
        )
    ]


def tiny_and_huge(radius: float, size: Size) -> list[Result]:
    """A ball of ``radius`` at distance ``4 radius`` (``vfov`` 40, ``focus_dist`` 10 radius):
    the furnace must not care about scale."""
    scene = furnace_ball(4.0 * radius, radius, width=size.width, vfov=40.0)
    return _furnace_results("radius", f"r={radius:g} at 4r", scene, size)


def zero_fuzz_metal(size: Size) -> list[Result]:
    """A perfect mirror of albedo 0.5 under the white sky: one reflection, then the sky."""
    scene = furnace_ball(4.0, width=size.width, vfov=40.0, material=Metal((0.5,) * 3, 0.0))
    return _furnace_results("materials", "zero-fuzz metal ball", scene, size)


# --- moving the whole world -------------------------------------------------------------------

OFFSET_DIRECTION = (0.7431, -0.3113, 0.5919)
"""An offset with digits float64 cannot hold exactly at 1e6, so the move is not trivially exact."""


def translated(scene: Scene, offset) -> Scene:
    """``scene`` with every sphere and the camera (``lookfrom``, ``lookat``) moved by ``offset``."""
    offset = np.asarray(offset, np.float64)

    def move(p):
        return tuple(float(x) for x in np.asarray(p, np.float64) + offset)

    spheres = tuple(dataclasses.replace(s, center=move(s.center)) for s in scene.spheres)
    c = scene.camera
    moved = dataclasses.replace(scene, spheres=spheres)
    return moved.with_camera(lookfrom=move(c.lookfrom), lookat=move(c.lookat))


def _lesson(width: int) -> Scene:
    return builtin_scene("lesson_camera").with_camera(image_width=width)


@functools.lru_cache(maxsize=4)
def _lesson_renders(width: int, spp: int, depth: int) -> tuple[np.ndarray, np.ndarray]:
    scene = _lesson(width)
    return _render(scene, 5, spp, depth), _render(scene, 5, spp, depth, naive=True)


def moved_scene(distance: float, size: Size) -> list[Result]:
    """The lesson scene and its camera moved ``distance`` from the origin, same key: the same
    image (the kernel works in the camera's frame, set up in float64)."""
    moved = translated(_lesson(size.width), distance * np.asarray(OFFSET_DIRECTION))
    spp, depth = max(2, size.spp // 4), 10
    base, base_naive = _lesson_renders(size.width, spp, depth)
    diff = np.abs(_render(moved, 5, spp, depth) - base)
    diff_naive = np.abs(_render(moved, 5, spp, depth, naive=True) - base_naive)
    case = f"lesson scene moved {distance:g}"
    few = max(1, diff.shape[0] * diff.shape[1] // 200)
    return [
        Result("moved", case, "mean |difference|", float(diff.mean()), 1e-4, diff_naive.mean()),
        Result(
            "moved",
            case,
            "pixels differing by > 0.01",
            int(np.sum(diff.max(-1) > 0.01)),
            few,
            int(np.sum(diff_naive.max(-1) > 0.01)),
        ),
    ]


# --- the radius-1000 ground -------------------------------------------------------------------


def ground_scene(width: int, vfov: float = 30.0, lookfrom=(0.0, 2.0, 0.0), lookat=None) -> Scene:
    """The book's radius-1000 ground, Lambertian 0.5, alone under a white sky, seen from 2 units
    above it looking a little down: near ground, far ground, the horizon and the sky."""
    lookat = (0.0, 0.5, -10.0) if lookat is None else lookat
    settings = CameraSettings(
        image_width=width, vfov=vfov, lookfrom=lookfrom, lookat=lookat, max_depth=50
    )
    ground = Sphere((0.0, -1000.0, 0.0), 1000.0, GREY)
    return Scene(settings, (ground,), ConstantSky())


def _ground_errors(scene: Scene, image: np.ndarray) -> tuple[int, float]:
    ball = scene.spheres[0]
    inside, outside = ball_masks(scene.camera, ball.center, ball.radius)
    strays = stray_pixels(image, inside, outside, 0.5, 1.0)
    # Darkening toward the horizon: the row means of pixels wholly on the ground.
    rows = [0.5 - image[j, inside[j], 0].mean() for j in range(image.shape[0]) if inside[j].any()]
    return strays, float(np.max(np.abs(rows))) if rows else float("nan")


def ground(size: Size) -> list[Result]:
    """No self-hits (acne) anywhere on the ground, no darkening toward the horizon."""
    scene = ground_scene(size.width * 2)
    spp = size.spp
    strays, rows = _ground_errors(scene, _render(scene, 2, spp, 50))
    n_strays, n_rows = _ground_errors(scene, _render(scene, 2, spp, 50, naive=True))
    case = "radius-1000 ground"
    return [
        Result("ground", case, "stray pixels", strays, 0, n_strays),
        Result("ground", case, "max |row mean - 0.5| toward the horizon", rows, EXACT, n_rows),
    ]


T_MIN_SWEEP = (0.0, 1e-5, 1e-4, 1e-3, 1e-2)


def ground_t_min_sweep(size: Size) -> list[Result]:
    """Bounces off the ground that meet it again, for each ``t_min``: the naive test needs
    ``t_min`` to hide acne (and no value hides all of it); raytrace needs none."""
    scene = ground_scene(size.width * 2)
    return [
        Result(
            "ground",
            f"t_min = {t_min:g}",
            f"bounces re-hitting the ground (of {size.rays:,})",
            ball_reentries(scene, size.rays, t_min=t_min, seed=3),
            0,
            ball_reentries(scene, size.rays, naive=True, t_min=t_min, seed=3),
        )
        for t_min in T_MIN_SWEEP
    ]


# --- grazing and tangent rays, glass, overlaps ------------------------------------------------


def tangent_rays(size: Size) -> list[Result]:
    """Rays passing a unit ball at ``1 + e`` from its centre, 10 and 1e4 units away: a hit
    exactly when ``e < 0``, for every ``|e|`` above what float32 data can hold at that distance
    (``20 eps D``, the closest approach's own error); and an exactly tangent ray: a hit at 5."""
    rng = np.random.default_rng(0)
    n = size.rays // 64
    results = []
    for distance in (10.0, 1e4):
        floor = 20 * 2.0**-24 * distance
        eps = np.concatenate([s * np.geomspace(floor, 1e-1, n // 2) for s in (-1.0, 1.0)])
        direction = _unit(rng.normal(size=(len(eps), 3)))
        side = _unit(np.cross(direction, rng.normal(size=(len(eps), 3))))
        origin = rng.uniform(-1, 1, (len(eps), 3))
        center = origin + distance * direction + (1.0 + eps)[:, None] * side
        # The truth for the float32 inputs the kernel sees, in float64.
        origin, direction, center = (np.float32(x).astype(np.float64) for x in (origin, direction, center))
        oc = center - origin
        along = np.sum(oc * direction, -1) / np.sum(direction * direction, -1)
        closest = np.linalg.norm(oc - along[:, None] * direction, axis=-1)
        hits = closest < 1.0
        decidable = np.abs(closest - 1.0) > floor
        t = _sphere_t_f32(center, origin, direction)
        t_naive = _sphere_t_f32(center, origin, direction, textbook=True)
        results.append(
            Result(
                "grazing",
                f"passing at 1 +- e, D={distance:g}, |e| > {floor:.1g}",
                f"wrong hit/miss (of {int(decidable.sum()):,})",
                int(np.sum((np.isfinite(t) != hits) & decidable)),
                0,
                int(np.sum((np.isfinite(t_naive) != hits) & decidable)),
            )
        )
    # Exactly tangent in float32: origin (0, 1, 0), direction -z, unit ball at (0, 0, -5).
    center = np.array([[0.0, 0.0, -5.0]])
    origin, direction = np.array([[0.0, 1.0, 0.0]]), np.array([[0.0, 0.0, -1.0]])
    t = _sphere_t_f32(center, origin, direction)[0]
    t_naive = _sphere_t_f32(center, origin, direction, textbook=True)[0]
    results.append(
        Result("grazing", "exactly tangent ray", "|t - 5|", abs(t - 5.0), 1e-5, abs(t_naive - 5.0))
    )
    return results


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@jax.jit
def _sphere_t_pairs(center, origin, direction):
    spheres = Spheres(center[:, None, :], jnp.ones((center.shape[0], 1), center.dtype))
    return jax.vmap(lambda s, o, d: sphere_t(s, Ray(o, d), jnp.int32(-1))[0])(
        spheres, origin, direction
    )


@jax.jit
def _sphere_t_pairs_textbook(center, origin, direction):
    spheres = Spheres(center[:, None, :], jnp.ones((center.shape[0], 1), center.dtype))
    return jax.vmap(lambda s, o, d: sphere_t(s, Ray(o, d), jnp.int32(-1), textbook=True)[0])(
        spheres, origin, direction
    )


def _sphere_t_f32(center, origin, direction, textbook=False):
    fn = _sphere_t_pairs_textbook if textbook else _sphere_t_pairs
    args = (jnp.asarray(x, jnp.float32) for x in (center, origin, direction))
    return np.asarray(fn(*args), np.float64)


def inside_glass(size: Size) -> list[Result]:
    """The camera inside a glass ball (index 1.5, radius 1), 0.9 from its centre, looking through
    it. A ray's angle of incidence is the same at every inner hit (a sphere's symmetry), so a ray
    whose line passes the centre closer than ``1/1.5`` escapes (exactly 1: glass attenuates
    nothing), and one farther is trapped by total internal reflection for ever (exactly 0)."""
    b, n = 0.9, 1.5
    settings = CameraSettings(
        image_width=size.width, aspect_ratio=1.0, vfov=130.0, lookfrom=(0.0, 0.0, b),
        lookat=(0.0, 0.0, -1.0), max_depth=20,
    )  # fmt: skip
    scene = Scene(settings, (Sphere((0.0, 0.0, 0.0), 1.0, Dielectric(n)),), ConstantSky())
    # The line at angle phi from the axis through the centre passes it at b sin(phi).
    inside, outside = cone_masks(settings, np.array([0.0, 0.0, -1.0]), math.asin(1 / (n * b)))
    spp = size.spp
    strays = stray_pixels(_render(scene, 3, spp, 20), inside, outside, 1.0, 0.0)
    n_strays = stray_pixels(_render(scene, 3, spp, 20, naive=True), inside, outside, 1.0, 0.0)
    return [Result("glass", "inside glass: the TIR cone", "stray pixels", strays, 0, n_strays)]


def glass_furnace(spheres, case: str, size: Size, vfov=40.0) -> list[Result]:
    """Glass under a white sky is exactly 1 everywhere: every path that escapes carries 1."""
    settings = CameraSettings(
        image_width=size.width, aspect_ratio=1.0, vfov=vfov, lookfrom=(0.0, 0.0, 2.0),
        lookat=(0.0, 0.0, 0.0), max_depth=50,
    )  # fmt: skip
    scene = Scene(settings, tuple(spheres), ConstantSky())
    every = np.ones((settings.image_height, settings.image_width), bool)
    none = np.zeros_like(every)
    spp = size.spp
    strays = stray_pixels(_render(scene, 4, spp, 50), every, none, 1.0, 1.0)
    n_strays = stray_pixels(_render(scene, 4, spp, 50, naive=True), every, none, 1.0, 1.0)
    return [Result("glass", case, "pixels not exactly 1", strays, 0, n_strays)]


def nested_bubble(size: Size) -> list[Result]:
    """The book's hollow glass ball: radius 0.5, index 1.5, with an air bubble (radius 0.4,
    index 1/1.5) inside."""
    spheres = (
        Sphere((0.0, 0.0, 0.0), 0.5, Dielectric(1.5)),
        Sphere((0.0, 0.0, 0.0), 0.4, Dielectric(1.0 / 1.5)),
    )
    return glass_furnace(spheres, "nested bubble", size)


def total_internal_reflection(size: Size) -> list[Result]:
    """Two overlapping glass balls, seen up close: rays bounce inside by total internal
    reflection and along the seam, and every escaping path is still exactly 1."""
    spheres = (
        Sphere((-0.3, 0.0, 0.0), 0.5, Dielectric(1.5)),
        Sphere((0.3, 0.0, 0.0), 0.5, Dielectric(1.5)),
    )
    return glass_furnace(spheres, "overlapping glass (TIR, seams)", size, vfov=50.0)


def overlapping(size: Size) -> list[Result]:
    """Overlapping Lambertian balls: a coincident duplicate and a ball hidden inside another
    must render as the single ball (exactly)."""
    results = []
    base = furnace_ball(4.0, width=size.width, vfov=40.0)
    ball = base.spheres[0]
    variants = {
        "coincident duplicate ball": (ball, ball),
        "ball hidden inside a ball": (ball, Sphere((0.2, -0.1, 0.1), 0.6, GREY)),
    }
    for case, spheres in variants.items():
        scene = dataclasses.replace(base, spheres=spheres)
        results += _furnace_results("overlap", case, scene, size)
    return results


def overlapping_f32_f64(size: Size) -> list[Result]:
    """Two intersecting Lambertian balls (light bounces in the crease): float32 against float64."""
    scene = dataclasses.replace(
        furnace_ball(4.0, width=size.width, vfov=50.0),
        spheres=(
            Sphere((-0.5, 0.0, 0.0), 0.8, GREY),
            Sphere((0.5, 0.1, 0.0), 0.8, Lambertian((0.7, 0.3, 0.2))),
        ),
        sky=GradientSky(),
    )
    z2, _ = f32_f64_agreement(scene, size, spp=max(4, size.spp // 4), depth=20)
    return [Result("overlap", "intersecting pair", "f32 vs f64: mean z^2", z2, 2.0)]


# --- camera extremes --------------------------------------------------------------------------


def narrow_vfov(size: Size) -> list[Result]:
    """``vfov`` 1e-3 degrees: a radius-1 ball placed where it fills the frame (D about 1.9e5)."""
    vfov = 1e-3
    distance = 1.0 / math.sin(math.atan(0.6 * math.tan(math.radians(vfov) / 2)))
    scene = furnace_ball(distance, width=size.width, vfov=vfov)
    return _furnace_results("camera", "vfov 1e-3", scene, size)


def wide_vfov(size: Size) -> list[Result]:
    """``vfov`` 179.9 degrees over the radius-1000 ground (the frame's edges are almost at
    right angles to the view)."""
    scene = ground_scene(size.width * 2, vfov=179.9, lookat=(0.0, 2.0, -10.0))
    strays, _ = _ground_errors(scene, _render(scene, 6, size.spp, 50))
    n_strays, _ = _ground_errors(scene, _render(scene, 6, size.spp, 50, naive=True))
    return [Result("camera", "vfov 179.9 over the ground", "stray pixels", strays, 0, n_strays)]


def vup_near_view(size: Size, angle: float = 1e-6) -> list[Result]:
    """``vup`` ``angle`` radians from the view direction: the same image as with ``vup`` at right
    angles to it in the same plane (the basis is resolved in float64)."""
    scene = _lesson(size.width)
    c = scene.camera
    view = _unit(np.subtract(c.lookat, c.lookfrom))
    up = np.asarray(c.vup, np.float64)
    perpendicular = _unit(up - (up @ view) * view)
    tilted = math.cos(angle) * view + math.sin(angle) * perpendicular
    spp = max(2, size.spp // 4)
    ref = _render(scene.with_camera(vup=tuple(perpendicular)), 7, spp, 10)
    got = _render(scene.with_camera(vup=tuple(tilted)), 7, spp, 10)
    ref_naive = _render(scene.with_camera(vup=tuple(perpendicular)), 7, spp, 10, naive=True)
    got_naive = _render(scene.with_camera(vup=tuple(tilted)), 7, spp, 10, naive=True)
    return [
        Result(
            "camera",
            f"vup {angle:g} rad from the view",
            "mean |difference|",
            float(np.abs(got - ref).mean()),
            1e-4,
            float(np.abs(got_naive - ref_naive).mean()),
        )
    ]


def one_pixel(size: Size) -> list[Result]:
    """A 1x1 image of the furnace ball: the pixel's mean is ``1 - 0.5 x`` covered fraction."""
    scene = furnace_ball(4.0, width=1, vfov=40.0)
    spp = size.spp * 256
    radius_px = disk_radius_px(scene.camera, 4.0, 1.0)
    covered = math.pi * radius_px**2  # the disk lies wholly in the pixel
    value = float(_render(scene, 8, spp, 50)[0, 0, 0])
    sigma = 0.5 * math.sqrt(covered * (1 - covered) / spp)
    return [
        Result("camera", "1x1 image", "|value - exact| / sigma", abs(value - (1 - 0.5 * covered))
               / sigma, 5.0)
    ]  # fmt: skip


def one_sample(size: Size) -> list[Result]:
    """1 sample per pixel: no noise where the answer is exact."""
    scene = furnace_ball(10.0, width=size.width)
    inside, outside = ball_masks(scene.camera, (0.0, 0.0, 0.0), 1.0)
    strays = stray_pixels(_render(scene, 9, 1, 50), inside, outside, 0.5, 1.0)
    return [Result("camera", "1 spp", "stray pixels", strays, 0)]


_PEAK = """
import resource, sys, jax, raytrace as rt
w, h, spp = (int(x) for x in sys.argv[1:4])
scene = rt.scene.white_furnace_scene(0.5, image_width=w, image_height=h)
image = rt.render(None, scene, jax.random.key(0), spp, 2)
assert image.shape == (h, w, 3)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _peak_mib(width, height, spp) -> float:
    args = [sys.executable, "-c", _PEAK, str(width), str(height), str(spp)]
    out = subprocess.run(args, capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1]) / 1024  # Linux: KiB


def large_image(size: Size) -> list[Result]:
    """A very large image in a fresh process: the peak memory above a 1x1 render stays within
    64 bytes per pixel (the image is 12, plus one accumulator per device) whatever the spp."""
    width, height = (1920, 1080) if size.width <= 32 else (3840, 2160)
    base = _peak_mib(1, 1, 1)
    one, two = _peak_mib(width, height, 1), _peak_mib(width, height, 2)
    budget = 64 * width * height / 2**20
    case = f"{width}x{height} image"
    return [
        Result("camera", case, "peak MiB above a 1x1 render, 1 spp", one - base, budget),
        Result("camera", case, "peak MiB growth from 1 to 2 spp", two - one, budget / 8),
    ]


# --- float32 against float64 ------------------------------------------------------------------


def _block_means(x: np.ndarray, block: int) -> np.ndarray:
    h, w = (s - s % block for s in x.shape[1:3])
    x = x[:, :h, :w].reshape(x.shape[0], h // block, block, w // block, block, 3)
    return x.mean(axis=(2, 4))


def f32_f64_agreement(scene: Scene, size: Size, spp: int, depth: int, block: int = 4):
    """``(mean z², max |z|)`` of 4x4-block means: ``size.runs`` independent float32 renders
    against as many float64 ones (other seeds); both near 1 when they agree within noise."""
    runs = size.runs
    a = np.stack([_render(scene, 100 + s, spp, depth) for s in range(runs)])
    b = np.stack([_render(scene, 200 + s, spp, depth, precision="float64") for s in range(runs)])
    ba, bb = _block_means(a, block), _block_means(b, block)
    var = ba.var(axis=0, ddof=1) / runs + bb.var(axis=0, ddof=1) / runs
    keep = var > 1e-12  # blocks with no noise at all (sky) agree exactly or not at all
    exact_mismatch = np.sum(~keep & (np.abs(ba.mean(0) - bb.mean(0)) > 1e-5))
    z = (ba.mean(0) - bb.mean(0))[keep] / np.sqrt(var[keep])
    mean_z2 = float(np.mean(z**2)) + float(exact_mismatch) * 1e6
    return mean_z2, float(np.max(np.abs(z))) if z.size else 0.0


def book_scene_f32_f64(name: str, size: Size) -> list[Result]:
    """A book scene's converged means agree, float32 against float64 (other seeds)."""
    width = {"final_cover": size.width * 3 // 4}.get(name, size.width)
    scene = builtin_scene(name).with_camera(image_width=width)
    spp = max(2, size.spp // 4)
    z2, zmax = f32_f64_agreement(scene, size, spp, depth=20)
    # mean z^2 of t-like statistics with 2 (runs - 1) degrees of freedom is (nu / (nu - 2)).
    nu = 2 * (size.runs - 1)
    return [
        Result("f32 vs f64", name, "mean z^2 of 4x4 blocks", z2, 1.6 * nu / (nu - 2)),
        Result("f32 vs f64", name, "max |z| of 4x4 blocks", zmax, 6.0),
    ]


# --- never a NaN: fuzzed scenes, debug_nans, checkify, gradients ------------------------------


def random_scene(rng: np.random.Generator, width: int = 8) -> Scene:
    """A random scene at a random scale and place, with a random camera: 4 balls (all three
    materials, so every scene traces the same kernel), radii 1e-3..1e4, up to 1e6 from the
    origin, ``vfov`` 1e-3..179.9, ``vup`` up to 1e-6 rad from the view, or defocus."""
    scale = 10.0 ** rng.uniform(-2, 3)
    origin = rng.choice([0.0, 1.0]) * 10.0 ** rng.uniform(0, 6) * _unit(rng.normal(size=3))
    spheres = []
    for k in range(4):
        radius = scale * 10.0 ** rng.uniform(-1, 1)
        center = origin + scale * rng.normal(size=3) * 2
        material = [
            Lambertian(tuple(rng.uniform(0, 1, 3))),
            Metal(tuple(rng.uniform(0, 1, 3)), float(rng.choice([0.0, rng.uniform(0, 2)]))),
            Dielectric(float(rng.choice([1.5, 1 / 1.5, rng.uniform(0.3, 3)]))),
            Dielectric(1.5) if rng.random() < 0.5 else Lambertian((0.5, 0.5, 0.5)),
        ][k]
        spheres.append(Sphere(tuple(float(x) for x in center), float(radius), material))
    lookat = origin + scale * rng.normal(size=3)
    lookfrom = lookat + scale * 10.0 ** rng.uniform(-1, 2) * _unit(rng.normal(size=3))
    view = _unit(lookat - lookfrom)
    if rng.random() < 0.3:  # vup almost along the view
        side = _unit(np.cross(view, rng.normal(size=3)))
        tilt = 10.0 ** rng.uniform(-6, -2)
        vup = math.cos(tilt) * view * rng.choice([-1, 1]) + math.sin(tilt) * side
    else:
        vup = _unit(rng.normal(size=3))
    vfov = float(np.clip(10.0 ** rng.uniform(-3, math.log10(179.9)), 1e-3, 179.9))
    defocus = float(rng.uniform(0.1, 10.0)) if rng.random() < 0.3 else 0.0
    settings = CameraSettings(
        image_width=width, aspect_ratio=1.0, vfov=vfov,
        lookfrom=tuple(float(x) for x in lookfrom), lookat=tuple(float(x) for x in lookat),
        vup=tuple(float(x) for x in vup), defocus_angle=defocus,
        focus_dist=float(np.linalg.norm(lookat - lookfrom)), samples_per_pixel=2, max_depth=8,
    )  # fmt: skip
    sky = GradientSky() if rng.random() < 0.7 else ConstantSky(tuple(rng.uniform(0, 2, 3)))
    return Scene(settings, tuple(spheres), sky).with_camera()


def non_finite_pixels(scene: Scene, seed: int = 0, naive: bool = False) -> int:
    """How many values of the scene's render (its own spp and depth) are NaN or infinite."""
    image = render(None, scene, jax.random.key(seed), naive=naive)
    return int(np.sum(~np.isfinite(np.asarray(image))))


def fuzzed_scenes(size: Size, seed: int = 0) -> list[Result]:
    """Random scenes and cameras: never a NaN or Inf, also with ``jax_debug_nans`` on (which
    raises on a NaN in any kernel's output, the wavefront state included)."""
    rng = np.random.default_rng(seed)
    scenes = [random_scene(rng) for _ in range(size.fuzz)]
    bad = sum(non_finite_pixels(s, k) for k, s in enumerate(scenes))
    bad_naive = sum(non_finite_pixels(s, k, naive=True) for k, s in enumerate(scenes))
    raised = 0
    with jax.debug_nans(True):
        for k, s in enumerate(scenes[: max(3, size.fuzz // 4)]):
            try:
                non_finite_pixels(s, k)
            except FloatingPointError:
                raised += 1
    case = f"{size.fuzz} random scenes"
    return [
        Result("fuzz", case, "non-finite pixel values", bad, 0, bad_naive),
        Result("fuzz", case, "jax_debug_nans errors", raised, 0),
    ]


def checkify_bounces(size: Size, seed: int = 1) -> list[Result]:
    """``checkify`` with NaN checks on every operation of ``trace.bounce``: random scenes, each
    camera ray of the image followed for 4 bounces."""
    from jax.experimental import checkify

    rng = np.random.default_rng(seed)
    errors = 0

    @jax.jit
    def checked(world, paths, key):
        def step(paths, k):
            keys = jax.random.split(k, paths.depth.shape[0])
            nxt, radiance, done = jax.vmap(bounce, in_axes=(None, 0, 0))(world, keys, paths)
            return nxt, radiance

        return checkify.checkify(
            lambda p: jax.lax.scan(step, p, jax.random.split(key, 4)), errors=checkify.nan_checks
        )(paths)

    for k in range(max(3, size.fuzz // 2)):
        scene = random_scene(rng)
        camera, world = prepare(scene)
        n = camera.image_width * camera.image_height
        keys = jax.random.split(jax.random.key(k), n)
        pixel = jnp.arange(n)
        rays = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
            camera, keys, pixel % camera.image_width, pixel // camera.image_width
        )
        paths = jax.vmap(camera_path, in_axes=(0, None))(rays, 8)
        err, _ = checked(world, paths, jax.random.key(1000 + k))
        errors += err.get() is not None
    return [Result("fuzz", "checkify nan_checks on bounce", "scenes with a NaN", errors, 0)]


def gradients(size: Size) -> list[Result]:
    """Gradients of the hit (``t`` and normal) with respect to origin, direction, centre and
    radius, for hard rays: misses, exact tangents, rays leaving and entering the sphere they
    start on, rays from inside; and forward-mode derivatives through ``ray_color``."""
    center, radius = jnp.float32([0.0, 0.0, -5.0]), jnp.float32(1.0)
    cases = [  # origin, direction, left
        ((0, 0, 0), (0, 0, 1), -1),  # sphere behind
        ((0, 5, 0), (0, 0, -1), -1),  # far miss
        ((0, 1, 0), (0, 0, -1), -1),  # exactly tangent
        ((0, 1, 0), (0, 1e-7, -1), -1),  # just missing
        ((0, 0, -4), (0, 0, 1), 0),  # leaving outward
        ((0, 0, -4), (0, 0, -1), 0),  # entering the sphere it left
        ((0, 0, -4), (1, 0, 0), 0),  # tangent from the surface
        ((0, 0, -5), (1, 0.5, 0), -1),  # from inside
        ((0.3, 0.2, 0), (0, 0, -1), -1),  # a plain hit
    ]

    def hit(origin, direction, c, r, left):
        rec = hit_spheres(Spheres(c[None], r[None]), Ray(origin, direction), left)
        t = jnp.where(rec.hit, rec.t, 0.0)
        return t + jnp.sum(rec.normal)

    grad = jax.jit(jax.grad(hit, argnums=(0, 1, 2, 3)))
    nan = 0
    for origin, direction, left in cases:
        g = grad(jnp.float32(origin), jnp.float32(direction), center, radius, jnp.int32(left))
        nan += sum(int(np.sum(~np.isfinite(np.asarray(x)))) for x in g)

    # Forward mode through the whole path loop: d(radiance)/d(sphere centres).
    scene = builtin_scene("lesson_camera").with_camera(image_width=8)
    camera, world = prepare(scene)
    n = camera.image_width * camera.image_height
    keys = jax.random.split(jax.random.key(0), n)
    pixel = jnp.arange(n)
    rays = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, keys, pixel % camera.image_width, pixel // camera.image_width
    )

    def radiance(centers):
        w = dataclasses.replace(world, spheres=world.spheres._replace(center=centers))
        k_paths = jax.random.split(jax.random.key(1), n)
        return jax.vmap(lambda k, r: ray_color(w, k, r, 10))(k_paths, rays)

    tangent = jnp.ones_like(world.spheres.center)
    _, dr = jax.jit(lambda c, t: jax.jvp(radiance, (c,), (t,)))(world.spheres.center, tangent)
    nan_fwd = int(np.sum(~np.isfinite(np.asarray(dr))))
    return [
        Result("gradients", f"{len(cases)} hard rays", "non-finite d(t, normal)/d(inputs)", nan, 0),
        Result("gradients", "ray_color, jvp", "non-finite d(radiance)/d(centres)", nan_fwd, 0),
    ]


# --- the whole suite --------------------------------------------------------------------------

FAR_DISTANCES = (10.0, 1e3, 1e4, 1e5)
MOVE_DISTANCES = (1e3, 1e4, 1e5, 1e6)


def cases(quick: bool = False) -> list[tuple[str, Callable[[Size], list[Result]]]]:
    """Every case as ``(name, function of a Size)``; ``quick`` skips the slowest few."""
    out: list[tuple[str, Callable[[Size], list[Result]]]] = []
    for d in FAR_DISTANCES:
        out.append((f"far sphere {d:g}", lambda s, d=d: far_small_sphere(d, s)))
        out.append((f"far sphere re-entry {d:g}", lambda s, d=d: far_sphere_reentry(d, s)))
    for d in MOVE_DISTANCES:
        out.append((f"moved {d:g}", lambda s, d=d: moved_scene(d, s)))
    out += [
        ("ground", ground),
        ("ground t_min sweep", ground_t_min_sweep),
        ("tangent rays", tangent_rays),
        ("inside glass", inside_glass),
        ("total internal reflection", total_internal_reflection),
        ("nested bubble", nested_bubble),
        ("zero-fuzz metal", zero_fuzz_metal),
    ]
    for r in (1e-4, 1e4):
        out.append((f"radius {r:g}", lambda s, r=r: tiny_and_huge(r, s)))
    out += [
        ("overlapping", overlapping),
        ("overlapping f32 vs f64", overlapping_f32_f64),
        ("vfov 1e-3", narrow_vfov),
        ("vfov 179.9", wide_vfov),
        ("vup near the view", vup_near_view),
        ("1x1 image", one_pixel),
        ("1 spp", one_sample),
    ]
    if not quick:
        out.append(("large image", large_image))
    names = ("lesson_camera", "lesson_wide", "white_furnace", "final_cover")
    for name in names:
        out.append((f"f32 vs f64 {name}", lambda s, n=name: book_scene_f32_f64(n, s)))
    out += [
        ("fuzzed scenes", fuzzed_scenes),
        ("checkify", checkify_bounces),
        ("gradients", gradients),
    ]
    return out


def run_cases(
    quick: bool = False, progress: Callable[[str, float], None] | None = None
) -> list[Result]:
    """Run every case (``quick``: smaller images, fewer samples, no 4K image)."""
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
    if not math.isfinite(x):
        return str(x)
    if x == int(x) and abs(x) < 1e7:
        return str(int(x))
    return f"{x:.3g}"


def format_table(results: list[Result]) -> str:
    """The report: one row per measured error, then a summary line."""
    header = ("group", "case", "measure", "float32", "tol", "naive", "")
    rows = [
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
    widths = [max(len(str(row[i])) for row in [header, *rows]) for i in range(len(header))]
    right = {3, 4, 5}

    def line(row):
        cells = [
            str(c).rjust(w) if i in right else str(c).ljust(w)
            for i, (c, w) in enumerate(zip(row, widths))
        ]
        return "  ".join(cells).rstrip()

    lines = [line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in rows]
    failed = sum(not r.passed for r in results)
    lines.append(f"{len(results) - failed} of {len(results)} passed" + (
        f"; {failed} FAILED" if failed else ""))  # fmt: skip
    return "\n".join(lines)


__all__ = [
    "Result",
    "Size",
    "ball_masks",
    "ball_reentries",
    "cases",
    "cone_masks",
    "disk_radius_px",
    "f32_f64_agreement",
    "fill_vfov",
    "format_table",
    "furnace_ball",
    "furnace_errors",
    "ground_scene",
    "non_finite_pixels",
    "random_scene",
    "run_cases",
    "stray_pixels",
    "translated",
]
