"""Camera extremes: narrow and wide fields of view, vup near the view, tiny and large images."""

from __future__ import annotations

import math

import numpy as np

from ...scene import lesson_camera_scene
from .. import peak
from ..measure import Result, Size, also_naive, render_image, unit64
from ..oracles import (
    ball_masks,
    disk_radius_px,
    ground_errors,
    stray_pixels,
)
from ..scenes import (
    furnace_ball,
    ground_scene,
)
from ..shapes import furnace_results


def narrow_vfov(size: Size) -> list[Result]:
    """``vfov`` 1e-3 degrees: a radius-1 ball placed where it fills the frame (D about 1.9e5)."""
    vfov = 1e-3
    distance = 1.0 / math.sin(math.atan(0.6 * math.tan(math.radians(vfov) / 2)))
    scene = furnace_ball(distance, width=size.width, vfov=vfov)
    return furnace_results("camera", "vfov 1e-3", scene, size)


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
    fixed, naive = also_naive(
        size, lambda naive: ground_errors(scene, render_image(scene, 6, size.spp, 50, naive))[0]
    )
    return [Result("camera", "vfov 179.9 over the ground", "stray pixels", fixed, 0, naive)]


def vup_near_view(size: Size, angle: float = 1e-6) -> list[Result]:
    """``vup`` ``angle`` radians from the view direction: the same image as with ``vup`` at right
    angles to the view in the same plane (the camera's basis is computed in float64)."""
    # No symmetry to help:
    scene = lesson_camera_scene(image_width=size.width, lookfrom=(2.7, 3.1, 1.3))
    c = scene.camera
    view = unit64(np.subtract(c.lookat, c.lookfrom))
    up = np.asarray(c.vup, np.float64)
    perpendicular = unit64(up - (up @ view) * view)
    tilted = math.cos(angle) * view + math.sin(angle) * perpendicular
    spp = max(2, size.spp // 4)

    def difference(naive):
        ref = render_image(scene.with_camera(vup=tuple(perpendicular)), 7, spp, 10, naive)
        got = render_image(scene.with_camera(vup=tuple(tilted)), 7, spp, 10, naive)
        return float(np.abs(got - ref).mean())

    fixed, naive = also_naive(size, difference)
    case = f"vup {angle:g} rad from the view"
    return [Result("camera", case, "mean |difference|", fixed, 1e-4, naive)]


def one_pixel(size: Size) -> list[Result]:
    """A 1x1 image of the furnace ball: the pixel's mean is ``1 - 0.5 x`` the covered fraction."""
    scene = furnace_ball(4.0, width=1, vfov=40.0)
    spp = size.spp * 256
    covered = math.pi * disk_radius_px(scene.camera, 4.0, 1.0) ** 2  # the disk is in the pixel
    value = float(render_image(scene, 8, spp, 50)[0, 0, 0])
    sigma = 0.5 * math.sqrt(covered * (1 - covered) / spp)
    z = abs(value - (1 - 0.5 * covered)) / sigma
    return [Result("camera", "1x1 image", "|value - exact| / sigma", z, 5.0)]


def one_sample(size: Size) -> list[Result]:
    """1 sample per pixel: still exact where the answer is exact."""
    scene = furnace_ball(10.0, width=size.width)
    inside, outside = ball_masks(scene.camera, (0.0, 0.0, 0.0), 1.0)
    strays = stray_pixels(render_image(scene, 9, 1, 50), inside, outside, 0.5, 1.0)
    return [Result("camera", "1 spp", "stray pixels", strays, 0)]


def large_image(size: Size) -> list[Result]:
    """A very large image, in a fresh process: the peak memory above a 1x1 render stays within
    160 bytes per pixel (the float32 image is 12; the renderer keeps one per device, the result
    and a few temporaries) and does not grow with the sample count."""
    width, height = (1920, 1080) if size.width <= 32 else (3840, 2160)
    base = peak.peak_mib(1, 1, 1)
    one, two = peak.peak_mib(width, height, 1), peak.peak_mib(width, height, 2)
    case = f"{width}x{height} image"
    per_pixel = (one - base) * 2**20 / (width * height)
    return [
        Result("camera", case, "peak bytes per pixel above a 1x1 render", per_pixel, 160),
        Result("camera", case, "peak MiB growth from 1 to 2 spp", two - one, 16),
    ]
