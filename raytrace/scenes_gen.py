"""Scenes that grow: the book's final scene drawn on a wider grid, for measuring how the cost of a
ray grows with the number of spheres (40 to about 100,000).

The rules are the book's own (``scene.final_cover_scene``: a ground, small random balls at
``a + 0.9 rand, 0.2, b + 0.9 rand`` with 80% diffuse, 15% metal, 5% glass, and three big balls),
with the grid ``range(-grid, grid)`` in each direction instead of ``range(-11, 11)``. The camera is
the book's, so the extra balls lie farther out and behind, as a crowd of objects that a ray must
skip past does in any large scene.
"""

from __future__ import annotations

import numpy as np

from .scene import CameraSettings, Lambertian, Scene, Sphere, final_cover_scene
from .validate import whole_at_least

SCALING_GRIDS = (3, 11, 22, 45, 158)
"""Grid half-widths of the sphere-count axis: 40, 487 (the book's), 1,940, 8,100 and 99,857
spheres."""


def wide_cover_scene(grid: int, seed: int = 0, **camera) -> Scene:
    """The book's final scene with ``(2 grid)²`` small balls (fewer those too near the metal
    ball), drawn from ``seed``; keyword arguments override camera settings."""
    return final_cover_scene(seed, grid=whole_at_least("grid", grid), **camera)


def scaling_scenes(grids=SCALING_GRIDS, seed: int = 0, **camera) -> dict[int, Scene]:
    """``{sphere count: scene}`` for each grid half-width in ``grids``."""
    scenes = [wide_cover_scene(g, seed, **camera) for g in grids]
    return {len(s.spheres): s for s in scenes}


def two_sizes_scene(n: int = 4000, seed: int = 0, **camera) -> Scene:
    """A ground and ``n`` diffuse balls of two sizes, 60% of radius 0.1 and 40% of radius 1,
    strewn at random over a square floor (120 units wide at 4,000 balls; the side grows with
    the square root of ``n``), seen from above the balls: a scene whose median radius is the
    small balls', so that every large one is 10 times it (``accel.MAX_BIG`` is about such
    scenes). Keyword arguments override camera settings."""
    n = whole_at_least("n", n)
    g = np.random.default_rng(seed)
    half = 60.0 * (n / 4000) ** 0.5
    balls = [Sphere((0.0, -1000.0, 0.0), 1000.0, Lambertian((0.5, 0.5, 0.5)))]
    for k in range(n):
        r = 0.1 if k % 5 < 3 else 1.0
        centre = (float(g.uniform(-half, half)), r, float(g.uniform(-half, half)))
        balls.append(Sphere(centre, r, Lambertian(tuple(float(x) for x in g.random(3)))))
    far = half / 2
    settings = CameraSettings(image_width=400, vfov=30.0, lookfrom=(far, max(far / 5, 4.0), far),
                              lookat=(0.0, 0.0, 0.0), max_depth=50)  # fmt: skip
    scene = Scene(settings, tuple(balls))
    return scene.with_camera(**camera) if camera else scene


__all__ = ["SCALING_GRIDS", "scaling_scenes", "two_sizes_scene", "wide_cover_scene"]
