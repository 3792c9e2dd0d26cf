"""The radius-1000 ground: acne at grazing angles, and the t_min sweep."""

from __future__ import annotations

from ..measure import EXACT, Result, Size, also_naive, render_image
from ..oracles import (
    ground_errors,
)
from ..scenes import (
    ground_scene,
)
from ..shapes import ball_reentries


def ground(size: Size) -> list[Result]:
    """No self-hits (acne) anywhere on the ground, no darkening toward the horizon."""
    scene = ground_scene(size.width * 2)
    fixed, naive = also_naive(
        size, lambda naive: ground_errors(scene, render_image(scene, 2, size.spp, 50, naive))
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

        fixed, naive = also_naive(size, count)
        results.append(Result("ground", f"t_min = {t_min:g}", what, fixed, 0, naive))
    return results
