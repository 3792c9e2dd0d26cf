"""Moving the whole world: the same image a million units from the origin."""

from __future__ import annotations

import functools

import numpy as np

from ...scene import lesson_camera_scene
from ..measure import Result, Size, also_naive, render_image
from ..scenes import (
    OFFSET_DIRECTION,
    translated,
)


@functools.lru_cache(maxsize=8)
def _lesson_render(width: int, spp: int, depth: int, naive: bool) -> np.ndarray:
    return render_image(lesson_camera_scene(image_width=width), 5, spp, depth, naive)


def moved_scene(distance: float, size: Size) -> list[Result]:
    """The lesson scene and its camera moved ``distance`` from the origin, same key: the same
    image (the kernel works in the camera's frame, set up in float64 on the host)."""
    offset = distance * np.asarray(OFFSET_DIRECTION)
    moved = translated(lesson_camera_scene(image_width=size.width), offset)
    spp, depth = max(2, size.spp // 4), 10

    def difference(naive):
        return np.abs(
            render_image(moved, 5, spp, depth, naive) - _lesson_render(size.width, spp, depth, naive)
        )

    diff, diff_naive = also_naive(size, difference)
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
