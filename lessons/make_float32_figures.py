"""Render the figures of ``numbers-that-lie.md`` into ``lessons/figures/``.

Each failure is shown as a pair, the library's deliberately naive mode on the left
(``render(..., naive=True)``: the book's textbook quadratic in float32, world coordinates, no
knowledge of the sphere a ray left) and raytrace as it renders by default on the right, both in
float32 with the same key. Run it from anywhere: ``.venv/bin/python lessons/make_float32_figures.py``
(under a minute on two cores).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

import jax
import matplotlib.image
import numpy as np
from matplotlib.figure import Figure

import raytrace as rt
from raytrace import stress
from raytrace.scene import GradientSky, Lambertian, Sphere
from raytrace.sphere import T_MIN
from raytrace.stress.measure import unit64

FIGURES = Path(__file__).resolve().parent / "figures"
WIDTH, HEIGHT = 200, 112
RED = np.array([1.0, 0.0, 0.0])


def render(scene, spp=16, depth=10, naive=False, seed=0) -> np.ndarray:
    image = rt.render(None, scene, jax.random.key(seed), spp, depth, naive=naive)
    return np.asarray(image, np.float64)


def side_by_side(*images: np.ndarray) -> np.ndarray:
    """Panels left to right with a 4-pixel white gutter (linear images)."""
    gap = np.ones((images[0].shape[0], 4, 3))
    out = [images[0]]
    for image in images[1:]:
        out += [gap, image]
    return np.concatenate(out, axis=1)


def stacked(*rows: np.ndarray) -> np.ndarray:
    gap = np.ones((4, rows[0].shape[1], 3))
    out = [rows[0]]
    for row in rows[1:]:
        out += [gap, row]
    return np.concatenate(out, axis=0)


def save(name: str, linear: np.ndarray) -> None:
    matplotlib.image.imsave(FIGURES / name, rt.to_uint8(linear))
    print(f"wrote {FIGURES / name} ({linear.shape[1]}x{linear.shape[0]})")


def naive_and_fixed(scene, **kwargs) -> np.ndarray:
    return side_by_side(render(scene, naive=True, **kwargs), render(scene, **kwargs))


def mark_strays(image, inside, outside, inside_value, outside_value) -> np.ndarray:
    """``image`` with every pixel that should be exact and is not painted red."""
    bad_in = np.any(np.abs(image - inside_value) > stress.EXACT, axis=-1) & inside
    bad_out = np.any(np.abs(image - outside_value) > stress.EXACT, axis=-1) & outside
    out = image.copy()
    out[bad_in | bad_out] = RED
    return out


def coloured_far_ball(distance: float, vfov: float | None = None):
    """A terracotta ball of radius 1 at ``distance``, filling 60% of the frame, under the
    book's sky."""
    scene = stress.furnace_ball(distance, width=WIDTH, vfov=vfov).with_camera(image_height=HEIGHT)
    ball = Sphere((0.0, 0.0, 0.0), 1.0, Lambertian((0.7, 0.3, 0.2)))
    return dataclasses.replace(scene, spheres=(ball,), sky=GradientSky())


def far_sphere():
    rows = [naive_and_fixed(coloured_far_ball(d)) for d in (1e3, 1e4)]
    save("far-sphere.png", stacked(*rows))


def moved():
    lesson = rt.builtin_scene("lesson_camera").with_camera(image_width=WIDTH)
    far = stress.translated(lesson, 1e5 * np.asarray(stress.OFFSET_DIRECTION))
    save("moved.png", naive_and_fixed(far))


def acne():
    scene = stress.ground_scene(WIDTH)
    inside, outside = stress.ball_masks(scene.camera, (0.0, -1000.0, 0.0), 1000.0)
    panels = [
        mark_strays(render(scene, spp=32, depth=50, naive=naive), inside, outside, 0.5, 1.0)
        for naive in (True, False)
    ]
    save("acne.png", side_by_side(*panels))


def t_min_sweep():
    scene = stress.ground_scene(WIDTH)
    t_mins = np.array([1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1])
    rays = 1 << 20
    naive = [stress.ball_reentries(scene, rays, naive=True, t_min=t, seed=3)[0] for t in t_mins]
    fixed = [stress.ball_reentries(scene, rays, t_min=t, seed=3)[0] for t in t_mins]
    fig = Figure(figsize=(4.0, 2.4), dpi=100)
    ax = fig.subplots()
    ax.loglog(t_mins, np.maximum(naive, 0.5), "o-", color="tab:red", label="naive (textbook)")
    ax.loglog(
        t_mins, np.maximum(fixed, 0.5), "s-", color="tab:blue", label="raytrace (0, drawn at 0.5)"
    )
    ax.axvline(T_MIN, color="grey", lw=0.8, ls=":")  # the book's t_min
    ax.set_xlabel("t_min")
    ax.set_ylabel("re-hits per 2^20 bounces")
    ax.set_ylim(0.3, 2 * rays)
    ax.set_title("bounces off the ground that hit it again", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(FIGURES / "t-min-sweep.png")
    print(f"wrote {FIGURES / 't-min-sweep.png'} (naive {naive}, raytrace {fixed})")


def camera_extremes():
    vfov = 1e-3
    distance = 1.0 / math.sin(math.atan(0.6 * math.tan(math.radians(vfov) / 2)))
    save("narrow-vfov.png", naive_and_fixed(coloured_far_ball(distance, vfov)))
    lesson = rt.builtin_scene("lesson_camera").with_camera(
        image_width=WIDTH, lookfrom=(2.7, 3.1, 1.3)
    )
    c = lesson.camera
    view = unit64(np.subtract(c.lookat, c.lookfrom))
    up = np.asarray(c.vup, np.float64)
    across = unit64(up - (up @ view) * view)
    angle = 1e-7
    tilted = math.cos(angle) * view + math.sin(angle) * across
    save("vup.png", naive_and_fixed(lesson.with_camera(vup=tuple(tilted))))


def trapped():
    """The far ball at 1e5 with 64 spp: naive (left) and raytrace (right); red marks every pixel
    that should be exactly 0.5 or 1 and is not."""
    scene = stress.furnace_ball(1e5, width=WIDTH).with_camera(image_height=HEIGHT)
    inside, outside = stress.ball_masks(scene.camera, (0.0, 0.0, 0.0), 1.0)
    panels = [
        mark_strays(render(scene, spp=64, depth=50, naive=naive), inside, outside, 0.5, 1.0)
        for naive in (True, False)
    ]
    save("trapped.png", side_by_side(*panels))


def main() -> int:
    FIGURES.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    for make in (far_sphere, moved, acne, t_min_sweep, camera_extremes, trapped):
        make()
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
