"""Scenes that grow: the book's final scene drawn on a wider grid, for measuring how the cost of a
ray grows with the number of spheres (40 to about 100,000).

The rules are the book's own (``scene.final_cover_scene``: a ground, small random balls at
``a + 0.9 rand, 0.2, b + 0.9 rand`` with 80% diffuse, 15% metal, 5% glass, and three big balls),
with the grid ``range(-grid, grid)`` in each direction instead of ``range(-11, 11)``. The camera is
the book's, so the extra balls lie farther out and behind, as a crowd of objects that a ray must
skip past does in any large scene.
"""

from __future__ import annotations

from .scene import Scene, final_cover_scene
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


__all__ = ["SCALING_GRIDS", "scaling_scenes", "wide_cover_scene"]
