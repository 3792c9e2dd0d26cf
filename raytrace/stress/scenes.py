"""The scenes the cases render: furnace balls, the moved lesson scene, the ground, fuzzed scenes."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ..frames import POINT, frame_of
from ..hittable import shape_kind_of
from ..scene import (
    CameraSettings,
    ConstantSky,
    Dielectric,
    GradientSky,
    Lambertian,
    Metal,
    Scene,
    Sphere,
    white_furnace_scene,
)
from .measure import unit64

GREY = Lambertian((0.5, 0.5, 0.5))


def fill_vfov(distance: float, radius: float = 1.0, fill: float = 0.6) -> float:
    """The ``vfov`` (degrees) at which an on-axis ball fills ``fill`` of the frame's height."""
    return math.degrees(2 * math.atan(math.tan(math.asin(radius / distance)) / fill))


def furnace_ball(
    distance, radius=1.0, *, width=32, vfov=None, material=GREY, focus_dist=None, shape="spheres"
):
    """An object of ``radius`` (a ball, or the shape case ``shape`` of that size) at the origin
    seen on-axis from ``(0, 0, distance)`` under a white sky, in a square image; ``vfov`` defaults
    to one where a ball fills 60% of the frame, ``focus_dist`` to ``10 radius`` (so ``t_min``, in
    units of the ray direction, scales too)."""
    from .shapes import SHAPE_CASES

    scene = white_furnace_scene(
        0.5,
        image_width=width,
        lookfrom=(0.0, 0.0, float(distance)),
        vfov=fill_vfov(distance, radius) if vfov is None else vfov,
        focus_dist=10.0 * radius if focus_dist is None else focus_dist,
    )
    return scene.with_objects([SHAPE_CASES[shape].make(radius, material)])


OFFSET_DIRECTION = (0.7431, -0.3113, 0.5919)
"""Moves along this have digits that float64 cannot hold exactly at 1e6: not trivially exact."""


def translated(scene: Scene, offset) -> Scene:
    """``scene`` with every primitive (each point field its shape kind declares, see ``frames``)
    and the camera (``lookfrom``, ``lookat``) moved by ``offset``."""
    offset = np.asarray(offset, np.float64)

    def move(p):
        return tuple(float(x) for x in np.asarray(p, np.float64) + offset)

    def moved(obj):
        arrays = shape_kind_of(obj).arrays
        points = [f.name for f in dataclasses.fields(arrays) if frame_of(arrays, f.name) == POINT]
        return dataclasses.replace(obj, **{name: move(getattr(obj, name)) for name in points})

    out = scene.with_objects([moved(o) for o in scene.objects])
    return out.with_camera(lookfrom=move(scene.camera.lookfrom), lookat=move(scene.camera.lookat))


def ground_scene(width: int, vfov: float = 30.0, lookat=(0.0, 0.5, -10.0)) -> Scene:
    """The book's radius-1000 ground, Lambertian 0.5, alone under a white sky, seen from 2 units
    above it looking a little down: near ground, grazing far ground, the horizon and the sky."""
    settings = CameraSettings(
        image_width=width, vfov=vfov, lookfrom=(0.0, 2.0, 0.0), lookat=lookat, max_depth=50
    )
    return Scene(settings, (Sphere((0.0, -1000.0, 0.0), 1000.0, GREY),), ConstantSky())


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
    view = unit64(lookat - lookfrom)
    # vup at an angle 1e-6 rad .. 90 degrees from the view, toward a direction across it
    helper = np.eye(3)[int(np.argmin(np.abs(view)))]
    across = unit64(np.cross(view, helper))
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
