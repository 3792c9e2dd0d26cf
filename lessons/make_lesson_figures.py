"""Render the figures of lessons 01-04 and 06 into ``lessons/figures/``.

Every picture is made with the library's own functions, as the lessons use them: the first two
(the sky, the normals) trace one ray through each pixel centre with ``hit_spheres`` and
``sky_color``, the rest are ``rt.render`` of a small scene. Images are 200x112 with modest sample
counts, so the whole script runs in well under two minutes on two cores. Run it from anywhere:
``.venv/bin/python lessons/make_lesson_figures.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.image
import numpy as np

import raytrace as rt
from raytrace.sky import gradient_sky, sky_color
from raytrace.sphere import Spheres, hit_spheres

FIGURES = Path(__file__).resolve().parent / "figures"
WIDTH = 200  # the book's 16:9 ratio gives 112 rows
KEY = jax.random.key(2026)


def save(name: str, image_8bit: np.ndarray) -> None:
    matplotlib.image.imsave(FIGURES / name, image_8bit)
    print(f"wrote {FIGURES / name} ({image_8bit.shape[1]}x{image_8bit.shape[0]})")


def side_by_side(*images: np.ndarray, gap: int = 4) -> np.ndarray:
    """Panels left to right with a white gutter (8-bit images)."""
    white = np.full((images[0].shape[0], gap, 3), 255, np.uint8)
    out = [images[0]]
    for image in images[1:]:
        out += [white, image]
    return np.concatenate(out, axis=1)


def stacked(*rows: np.ndarray, gap: int = 4) -> np.ndarray:
    white = np.full((gap, rows[0].shape[1], 3), 255, np.uint8)
    out = [rows[0]]
    for row in rows[1:]:
        out += [white, row]
    return np.concatenate(out, axis=0)


def enlarge(image: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour zoom, so each pixel stays a visible square."""
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)


def first_camera() -> rt.Camera:
    """The book's first camera: at the origin, looking down -z, the viewport 2 high, 1 away."""
    return rt.initialize(image_width=WIDTH, vfov=90.0, focus_dist=1.0)


def centre_rays(camera: rt.Camera) -> rt.Ray:
    """One ray through each pixel centre, ``[H, W, 3]`` (lesson 01)."""
    i, j = jnp.meshgrid(jnp.arange(camera.image_width), jnp.arange(camera.image_height))
    targets = (
        camera.pixel00_loc
        + i[..., None] * camera.pixel_delta_u
        + j[..., None] * camera.pixel_delta_v
    )
    return rt.Ray(jnp.broadcast_to(camera.center, targets.shape), targets - camera.center)


def render(scene: rt.Scene, spp: int, depth: int = 10) -> np.ndarray:
    return np.asarray(rt.render(None, scene, jax.random.fold_in(KEY, spp), spp, depth))


def sky_gradient():
    rays = centre_rays(first_camera())
    save("sky-gradient.png", rt.to_uint8(sky_color(gradient_sky(), rays.direction)))


def normals():
    rays = centre_rays(first_camera())
    spheres = Spheres(jnp.array([[0.0, 0.0, -1.0], [0.0, -100.5, -1.0]]), jnp.array([0.5, 100.0]))
    per_pixel = jax.jit(jax.vmap(jax.vmap(lambda ray: hit_spheres(spheres, ray, -1))))
    rec = per_pixel(rays)
    colour = jnp.where(
        rec.hit[..., None], 0.5 * (rec.normal + 1.0), sky_color(gradient_sky(), rays.direction)
    )
    save("normals.png", rt.to_uint8(colour))


def matte_scene() -> rt.Scene:
    matte = rt.Lambertian((0.5, 0.5, 0.5))
    return rt.Scene(
        rt.CameraSettings(image_width=WIDTH, vfov=90.0, focus_dist=1.0),
        (rt.Sphere((0.0, 0.0, -1.0), 0.5, matte), rt.Sphere((0.0, -100.5, -1.0), 100.0, matte)),
    )


def antialiasing():
    scene = matte_scene()
    one, sixteen = (rt.to_uint8(render(scene, spp)) for spp in (1, 16))
    # The ball's upper-left edge, 50 x 24 pixels, four times larger.
    crop = np.s_[21:45, 52:102]
    zoom = side_by_side(enlarge(one[crop], 4), enlarge(sixteen[crop], 4))
    save("antialiasing.png", stacked(side_by_side(one, sixteen), zoom))


def three_materials():
    scene = rt.scene.lesson_camera_scene(
        image_width=WIDTH, lookfrom=(0.0, 0.0, 0.0), lookat=(0.0, 0.0, -1.0), vfov=90.0
    )
    linear = render(scene, 64, 20)
    save("three-materials.png", rt.to_uint8(linear))
    without_gamma = (256 * np.clip(linear, 0.0, 0.999)).astype(np.uint8)
    save("gamma.png", side_by_side(without_gamma, rt.to_uint8(linear)))


def defocus():
    scene = rt.scene.lesson_camera_scene(
        image_width=WIDTH, lookfrom=(-2.0, 2.0, 1.0), lookat=(0.0, 0.0, -1.0), vfov=20.0
    )
    sharp = render(scene, 64, 20)
    blurred = render(scene.with_camera(defocus_angle=10.0, focus_dist=3.4), 64, 20)
    save("defocus.png", side_by_side(rt.to_uint8(sharp), rt.to_uint8(blurred)))


def main() -> int:
    FIGURES.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    for make in (sky_gradient, normals, antialiasing, three_materials, defocus):
        make()
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
