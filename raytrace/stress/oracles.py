"""Answers decided in float64 without a renderer: which pixels see a ball wholly, or miss it
wholly."""

from __future__ import annotations

import math

import numpy as np

from ..scene import (
    CameraSettings,
    Scene,
)
from ..world import camera_from_settings
from .measure import EXACT, unit64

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
    d = unit64(pixel_rays(settings, grid))
    theta = np.arccos(np.clip(d @ unit64(axis), -1.0, 1.0))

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


def ground_errors(scene: Scene, image: np.ndarray) -> tuple[int, float]:
    """``(stray pixels, max |row mean - 0.5|)`` over the rows of pixels wholly on the ground."""
    ball = scene.spheres[0]
    inside, outside = ball_masks(scene.camera, ball.center, ball.radius)
    strays = stray_pixels(image, inside, outside, 0.5, 1.0)
    rows = [0.5 - image[j, inside[j], 0].mean() for j in range(image.shape[0]) if inside[j].any()]
    return strays, float(np.max(np.abs(rows)))
