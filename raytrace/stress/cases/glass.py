"""Glass and overlaps: rays inside glass, nested bubbles, overlapping and coincident balls."""

from __future__ import annotations

import dataclasses
import math

from ...scene import (
    CameraSettings,
    ConstantSky,
    Dielectric,
    GradientSky,
    Lambertian,
    Scene,
    Sphere,
)
from ..measure import Result, Size, also_naive, f32_f64_agreement, render_image, z_results
from ..oracles import (
    ball_masks,
    cone_masks,
    stray_pixels,
)
from ..scenes import (
    GREY,
    furnace_ball,
)
from ..shapes import ball_reentries, furnace_results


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
    fixed, naive = also_naive(
        size,
        lambda naive: stray_pixels(render_image(scene, 3, size.spp, 20, naive), inside, outside, 1, 0),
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
    fixed, naive = also_naive(
        size,
        lambda naive: stray_pixels(
            render_image(scene, 4, size.spp, depth, naive), inside, outside, 1, 1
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
        results += furnace_results("overlap", case, scene, size)
    return results


def coincident_twins(size: Size) -> list[Result]:
    """Ray-level: no bounce off a ball meets its coincident duplicate (a second copy, which the
    ray did not leave and so tests in full)."""
    base = furnace_ball(4.0, width=size.width, vfov=40.0)
    twins = dataclasses.replace(base, spheres=base.spheres * 2)

    def count(naive):
        return ball_reentries(twins, size.rays, naive=naive, targets=(0, 1))[0]

    fixed, naive = also_naive(size, count)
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
    return z_results("overlap", "intersecting matte and glass", z2, zmax, size)
