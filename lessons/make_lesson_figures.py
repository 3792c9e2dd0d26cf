"""Draw the figures of lessons 01-04 and 06 into ``lessons/figures/``.

Every picture is made with the library's own functions, as the lessons use them: the first two
(the sky, the normals) trace one ray through each pixel centre with ``hit_spheres`` and
``sky_color``, the rest are ``rt.render`` of a small scene, 200x112 with modest sample counts,
except lesson 06's blur, which needs the book's 400x225 to be seen. The defocus diagram draws
lesson 06's camera and ``get_ray``'s own rays with matplotlib. The whole script runs in two to
three minutes on two cores; run it from anywhere: ``.venv/bin/python lessons/make_lesson_figures.py``
(``--diagrams``: the diagram only, a few seconds).
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import make_camera_figures as figs  # the sibling script: its diagram helpers and panels
import matplotlib.image
import numpy as np
from matplotlib.figure import Figure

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
    """Lesson 06's view at the book's full 400 x 225, where a pixel is small enough for the blur
    to show: without a lens, the book's lens, a lens twice as wide, and the book's lens focused
    farther away."""
    scene = rt.scene.lesson_camera_scene(
        image_width=400, lookfrom=(-2.0, 2.0, 1.0), lookat=(0.0, 0.0, -1.0), vfov=20.0
    )
    lenses = (
        ("no lens: defocus_angle 0", {}),
        ("defocus_angle 10, focus_dist 3.4 (the book's)", {"defocus_angle": 10.0, "focus_dist": 3.4}),
        ("defocus_angle 20, focus_dist 3.4", {"defocus_angle": 20.0, "focus_dist": 3.4}),
        ("defocus_angle 10, focus_dist 4.0 (the metal ball)",
         {"defocus_angle": 10.0, "focus_dist": 4.0}),
    )  # fmt: skip
    # 128 samples: less grain, so the blur is what one sees (and the PNG stays small).
    images = [render(scene.with_camera(**lens), 128, 20) for _, lens in lenses]
    dpi = 110  # figs.panels' resolution: each image is shown pixel for pixel
    fig = figs.panels(images, [title for title, _ in lenses], 2, width=400 / dpi)
    figs.save(fig, "defocus.png")


def defocus_diagram(folder: Path = FIGURES) -> Path:
    """Lesson 06 from the side and face on: the defocus disk around ``lookfrom``, rays from it
    that meet on the focus plane, and how far apart they are in front of it and behind it. The
    camera is lesson 06's (``defocus_angle`` 10, ``focus_dist`` 3.4); the rays are ``get_ray``'s
    own."""
    focus_dist, angle = 3.4, 10.0
    # An odd number of rows puts the middle row's centre on the view axis.
    cam = rt.initialize(image_width=160, image_height=91, vfov=20.0, lookfrom=(-2.0, 2.0, 1.0),
                        lookat=(0.0, 0.0, -1.0), defocus_angle=angle, focus_dist=focus_dist)  # fmt: skip
    radius = float(np.linalg.norm(cam.defocus_disk_v))
    np.testing.assert_allclose(radius, focus_dist * np.tan(np.radians(angle) / 2), rtol=1e-5)
    i, j = 80, 45
    keys = jax.random.split(jax.random.key(6), 400)
    rays = jax.vmap(rt.get_ray, in_axes=(None, 0, None, None))(cam, keys, i, j)
    origin = np.array([figs.in_frame(cam, o) for o in np.asarray(rays.origin)])
    through = np.array([figs.in_frame(cam, p) for p in np.asarray(rt.at(rays, 1.0))])
    np.testing.assert_allclose(through[:, 2], focus_dist, rtol=1e-5)  # t = 1: on the focus plane
    far = 1.6

    fig = Figure(figsize=(9.0, 2.6), dpi=110, layout="constrained")
    side, face = fig.subplots(1, 2, gridspec_kw={"width_ratios": (3.2, 1)})
    for ax in (side, face):
        ax.set_aspect("equal")
        ax.set_axis_off()
    # Side view: depth along -w to the right, height along v up.
    for o, p in zip(origin[:60], through[:60]):
        end = o + far * (p - o)
        side.plot([o[2], end[2]], [o[1], end[1]], color=figs.ACCENT, lw=0.5, alpha=0.35)
    apex = through.mean(axis=0)
    for edge in (-radius, radius):
        end = np.array([0, edge, 0]) + far * (apex - np.array([0, edge, 0]))
        side.plot([0, end[2]], [edge, end[1]], color=figs.ACCENT, lw=1.4)
    side.plot([0, far * focus_dist], [0, 0], color=figs.SOFT, lw=0.8, ls="--")
    side.plot([0, 0], [-radius, radius], color=figs.INK, lw=4, solid_capstyle="butt")
    side.text(-0.1, -radius - 0.04, "defocus disk, radius\nfocus_dist · tan(defocus_angle / 2)",
              ha="left", va="top", fontsize=8)  # fmt: skip
    side.text(-0.08, 0, "lookfrom", ha="right", va="center", fontsize=8)
    half = 0.65
    side.plot([focus_dist, focus_dist], [-half, half], color=figs.WARM, lw=1.6)
    side.text(focus_dist, half + 0.04, "focus plane (the viewport)", color=figs.WARM,
              ha="center", va="bottom", fontsize=8)  # fmt: skip
    # The cone's angle, at its apex on the focus plane (the same angle opens behind it).
    opening = np.degrees(np.arctan2(radius, focus_dist))
    arc = np.radians(np.linspace(-opening, opening, 20))
    side.plot(apex[2] + 1.0 * np.cos(arc), apex[1] + 1.0 * np.sin(arc), color=figs.INK, lw=1)
    side.text(apex[2] + 1.05, apex[1] - 0.1, "defocus_angle", ha="left", va="top", fontsize=8)
    figs.arrow(side, (0, -half - 0.1), (focus_dist, -half - 0.1), figs.INK, "focus_dist",
               (0, -0.1), fontsize=8, lw=1, scale=9)  # fmt: skip
    # The bundle's width at depths in front of and behind the focus plane.
    for z in (0.5 * focus_dist, 1.5 * focus_dist):
        spread = radius * abs(1 - z / focus_dist)
        side.plot([z, z], [-spread, spread], color=figs.WARM, lw=2.2, solid_capstyle="butt")
        side.text(z, spread + 0.04, f"depth {z:g}:\nblur radius {spread:.2f}", color=figs.WARM,
                  ha="center", va="bottom", fontsize=7.5)  # fmt: skip
    side.set_xlim(-0.9, far * focus_dist + 0.1)
    side.set_ylim(-half - 0.32, half + 0.15)
    side.set_title(f"from the side: defocus_angle {angle:g}, focus_dist {focus_dist:g}; "
                   f"rays of get_ray for pixel ({i}, {j})", fontsize=8.5)  # fmt: skip
    # Face on: where the rays start, in units of the disk's u and v.
    lens = np.array([figs.in_frame(cam, o) for o in np.asarray(rays.origin)])[:, :2]
    circle = np.linspace(0, 2 * np.pi, 100)
    face.plot(radius * np.cos(circle), radius * np.sin(circle), color=figs.INK, lw=1)
    face.plot(*lens.T, ".", color=figs.ACCENT, ms=2, alpha=0.5)
    figs.arrow(face, (0, 0), (radius, 0), figs.WARM, lw=1.4, scale=9)
    figs.arrow(face, (0, 0), (0, radius), figs.WARM, lw=1.4, scale=9)
    white = {"fc": "white", "ec": "none", "pad": 0.5, "alpha": 0.8}
    face.text(radius / 2, -0.02, "defocus_disk_u", color=figs.WARM, ha="center", va="top",
              fontsize=7.5, bbox=white)  # fmt: skip
    face.text(-0.02, radius / 2, "defocus_disk_v", color=figs.WARM, ha="right", va="center",
              fontsize=7.5, rotation=90, bbox=white)  # fmt: skip
    face.set_xlim(-1.3 * radius, 1.3 * radius)
    face.set_ylim(-1.3 * radius, 1.3 * radius)
    face.set_title(f"face on: {len(lens)} ray origins", fontsize=8.5)
    return figs.save(fig, "defocus-diagram.png", folder)


DIAGRAMS = (defocus_diagram,)
RENDERS = (sky_gradient, normals, antialiasing, three_materials, defocus)


def main(argv: list[str] | None = None) -> int:
    """Every figure; ``--diagrams`` draws only the diagrams (a few seconds, no rendering)."""
    return figs.main(argv, DIAGRAMS, RENDERS, __file__)


if __name__ == "__main__":
    sys.exit(main())
