"""float32 against float64 on the book's scenes."""

from __future__ import annotations

from ...scene import (
    builtin_scene,
)
from ..measure import Result, Size, f32_f64_agreement, z_results


def book_scene_f32_f64(name: str, size: Size) -> list[Result]:
    """A book scene's converged means agree, float32 against float64 (other seeds)."""
    width = {"final_cover": size.width * 3 // 4}.get(name, size.width)
    scene = builtin_scene(name).with_camera(image_width=width)
    z2, zmax = f32_f64_agreement(scene, size, max(2, size.spp // 4), depth=20)
    return z_results("f32 vs f64", name, z2, zmax, size)
