"""Every case, by name, and running them all (``raytrace stress``)."""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

from .cases.camera import large_image, narrow_vfov, one_pixel, one_sample, vup_near_view, wide_vfov
from .cases.finite import checkify_bounces, fuzzed_scenes, gradients
from .cases.furnace import (
    far_small_sphere,
    far_sphere_reentry,
    tangent_hits,
    tangent_rays,
    tiny_and_huge,
    zero_fuzz_metal,
)
from .cases.glass import (
    coincident_twins,
    inside_glass,
    nested_bubble,
    overlapping,
    overlapping_f32_f64,
)
from .cases.ground import ground, ground_t_min_sweep
from .cases.moved import moved_scene
from .cases.precision import book_scene_f32_f64
from .measure import Result, Size
from .shapes import SHAPE_CASES

FAR_DISTANCES = (10.0, 1e3, 1e4, 1e5)
MOVE_DISTANCES = (1e3, 1e4, 1e5, 1e6)
BOOK_SCENES = ("lesson_camera", "lesson_wide", "white_furnace", "final_cover")

Case = Callable[[Size], list[Result]]


def cases(quick: bool = False) -> list[tuple[str, Case]]:
    """Every case as ``(name, function of a Size)``; ``quick`` leaves out the large image."""
    out: list[tuple[str, Case]] = []
    for shape, case in SHAPE_CASES.items():  # every shape kind the suite knows
        for d in FAR_DISTANCES:
            far = functools.partial(far_small_sphere, d, shape=shape)
            out.append((f"far {case.noun} {d:g}", far))
            back = functools.partial(far_sphere_reentry, d, shape=shape)
            out.append((f"far {case.noun} re-entry {d:g}", back))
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
