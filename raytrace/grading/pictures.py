"""The student's picture beside the reference's, under each exercise.

Each ``show_*`` builds a camera (or the camera rays) from the student's functions, renders the
lesson's scene through it, and shows it next to the same scene through the library's camera. A
function that raises, or returns something unusable, gets a panel that says so instead of a
picture. Inside the batch grader (``RAYTRACE_GRADING=1``) nothing is rendered.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import camera as rtcamera
from ..cache import enable_compilation_cache
from ..ray import Ray
from ..scene import lesson_camera_scene
from ..trace import ray_color, sample_keys
from ..world import prepare
from . import grading
from .core import short
from .ex05_practice_camera import IMAGE_HEIGHT, IMAGE_WIDTH, REFERENCE
from .rayprobe import ray_parts

WIDTH, HEIGHT = 160, 90  # small: a picture in a few seconds on a laptop
SAMPLES, DEPTH = 8, 8
WIDE = {
    "lookfrom": (-2.0, 2.0, 1.0),
    "lookat": (0.0, 0.0, -1.0),
    "vup": (0.0, 1.0, 0.0),
    "vfov": 50.0,
}
LENS = dict(WIDE, vfov=20.0, defocus_angle=10.0, focus_dist=3.4)


def reference_camera(width=WIDTH, height=HEIGHT, **settings):
    return rtcamera.initialize(image_width=width, image_height=height, **{**WIDE, **settings})


def _np(x):
    return np.asarray(x, np.float64)


def camera_from_parts(settings: dict, width=WIDTH, height=HEIGHT, *, basis=None, viewport=None,
                      vectors=None, grid=None, disk=None):  # fmt: skip
    """The library's camera with the student's pieces put in: ``basis(lookfrom, lookat, vup)``,
    ``viewport(vfov, focus_dist, width, aspect)``, ``vectors(u, v, w_, h_)``, ``grid(...)``,
    ``disk(u, v, focus_dist, defocus_angle)``; every piece left out is the library's."""
    ref = reference_camera(width, height, **settings)
    s = {"focus_dist": 10.0, "defocus_angle": 0.0, **WIDE, **settings}
    f = functools.partial(jnp.asarray, dtype=jnp.float32)
    if basis is not None:
        u, v, w = (_np(x) for x in basis(f(s["lookfrom"]), f(s["lookat"]), f(s["vup"])))
    else:
        u, v, w = _np(ref.u), _np(ref.v), _np(ref.w)
    if viewport is not None:
        vw, vh = (float(x) for x in viewport(s["vfov"], s["focus_dist"], width, width / height))
    else:
        vh = 2 * math.tan(math.radians(s["vfov"]) / 2) * s["focus_dist"]
        vw = vh * width / height
    if vectors is not None:
        vu, vv = (_np(x) for x in vectors(f(u), f(v), vw, vh))
    else:
        vu, vv = vw * u, -vh * v
    center = _np(s["lookfrom"])
    if grid is not None:
        p00, du, dv = (
            _np(x) for x in grid(f(center), f(w), s["focus_dist"], f(vu), f(vv), width, height)
        )
    else:
        du, dv = vu / width, vv / height
        p00 = center - s["focus_dist"] * w - vu / 2 - vv / 2 + 0.5 * (du + dv)
    if disk is not None:
        disk_u, disk_v = (_np(x) for x in disk(f(u), f(v), s["focus_dist"], s["defocus_angle"]))
    else:
        disk_u, disk_v = _np(ref.defocus_disk_u), _np(ref.defocus_disk_v)
    return dataclasses.replace(
        ref, center=f(center), pixel00_loc=f(p00), pixel_delta_u=f(du), pixel_delta_v=f(dv),
        u=f(u), v=f(v), w=f(w), defocus_disk_u=f(disk_u), defocus_disk_v=f(disk_v),
    )  # fmt: skip


def render_camera(camera, seed: int = 0) -> np.ndarray:
    """The lesson's scene through ``camera``: its rays from ``get_ray``, traced as any rays are,
    so every picture of a notebook shares one compiled kernel."""
    return render_rays(library_rays(camera, seed))


@functools.partial(jax.jit, static_argnames=("depth",))
def _trace(world, origin, direction, key, depth):
    height, width, spp = direction.shape[:3]
    flat = Ray(origin.reshape(-1, 3), direction.reshape(-1, 3))
    index = jnp.arange(flat.origin.shape[0])

    def one(ray_origin, ray_direction, n):
        _, k_path = sample_keys(key, n // spp, n % spp)
        return ray_color(world, k_path, Ray(ray_origin, ray_direction), depth)

    colour = jax.vmap(one)(flat.origin, flat.direction, index)
    return colour.reshape(height, width, spp, 3).mean(axis=2)


def render_rays(rays, seed: int = 0) -> np.ndarray:
    """Trace camera rays ``[H, W, S, 3]`` (world coordinates) through the lesson's scene."""
    origin, direction = ray_parts(rays, "the rays")
    if direction.ndim != 4:
        raise ValueError(
            f"expected rays of shape (rows, columns, samples, 3), got {direction.shape}"
        )
    origin = np.broadcast_to(origin, direction.shape)
    _cache_once()
    # The world in world coordinates: prepared for a camera at the origin looking down -z.
    _, world = prepare(lesson_camera_scene(), rtcamera.initialize(image_width=1, image_height=1))
    image = _trace(world, jnp.asarray(origin, jnp.float32), jnp.asarray(direction, jnp.float32),
                   jax.random.key(seed), DEPTH)  # fmt: skip
    return np.asarray(image)


@functools.cache
def _cache_once() -> None:
    enable_compilation_cache()  # the second notebook opened compiles nothing


def library_rays(camera, seed: int = 1, spp: int = SAMPLES):
    """The library's own camera rays for ``camera`` (``get_ray`` with the renderer's keys)."""
    key = jax.random.key(seed)
    h, w = camera.image_height, camera.image_width

    def one(n, s):
        k_camera, _ = sample_keys(key, n, s)
        return rtcamera.get_ray(camera, k_camera, n % w, n // w)

    ray = jax.vmap(jax.vmap(one, (None, 0)), (0, None))(jnp.arange(h * w), jnp.arange(spp))
    return Ray(ray.origin.reshape(h, w, spp, 3), ray.direction.reshape(h, w, spp, 3))


def beside(make_student, make_reference, title: str = ""):
    """Show the student's picture (left) and the reference (right); a failing student function
    gives a panel with its error. The figure is shown (``plt.show``), not returned, so it
    appears once."""
    if grading():
        return
    import matplotlib.pyplot as plt

    from ..image import to_uint8

    fig, axes = plt.subplots(1, 2, figsize=(9, 2.9))
    for ax, make, label in (
        (axes[0], make_student, "yours"),
        (axes[1], make_reference, "reference"),
    ):
        ax.set_axis_off()
        try:
            image = np.asarray(make(), np.float64)
            if image.ndim != 3 or not np.all(np.isfinite(image)):
                raise ValueError("the picture has NaN or infinite pixels")
            ax.imshow(to_uint8(image), interpolation="nearest")
            ax.set_title(label)
        except NotImplementedError:
            ax.text(0.5, 0.5, "not written yet", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(label)
        except Exception as err:  # noqa: BLE001 - show the student's error, never crash the cell
            ax.text(0.5, 0.5, short(f"{type(err).__name__}: {err}", 120), ha="center",
                    va="center", wrap=True, fontsize=8, transform=ax.transAxes)  # fmt: skip
            ax.set_title(f"{label}: no picture")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    plt.show()
    plt.close(fig)


# --- one per exercise ----------------------------------------------------------------------------


def show_camera_basis(camera_basis):
    beside(
        lambda: render_camera(camera_from_parts(WIDE, basis=camera_basis)),
        lambda: render_camera(reference_camera()),
        "lookfrom (-2, 2, 1), lookat (0, 0, -1), vfov 50 with your camera_basis",
    )


def show_viewport_size(viewport_size, vfov: float = 40.0):
    settings = dict(WIDE, vfov=vfov)
    beside(
        lambda: render_camera(camera_from_parts(settings, viewport=viewport_size)),
        lambda: render_camera(reference_camera(**settings)),
        f"vfov {vfov:g} with your viewport_size",
    )


def show_viewport(viewport_vectors, pixel_grid):
    beside(
        lambda: render_camera(camera_from_parts(WIDE, vectors=viewport_vectors, grid=pixel_grid)),
        lambda: render_camera(reference_camera()),
        "your viewport_vectors and pixel_grid",
    )


def show_camera_rays(camera_rays):
    camera = reference_camera()
    beside(
        lambda: render_rays(camera_rays(camera, jax.random.key(1), SAMPLES)),
        lambda: render_rays(library_rays(camera)),
        f"your camera_rays, {SAMPLES} samples per pixel",
    )


def show_practice(task):
    """The student's camera settings for a practice task, at the lesson scene's 16:9 shape."""
    reference = REFERENCE.get(task.__name__)
    height = round(WIDTH * IMAGE_HEIGHT / IMAGE_WIDTH)

    def mine():
        return render_camera(reference_camera(WIDTH, height, **dict(task())))

    def theirs():
        if reference is None:
            raise ValueError(f"no reference for {task.__name__}")
        return render_camera(reference_camera(WIDTH, height, **reference))

    beside(mine, theirs, task.__name__)


def show_defocus(defocus_disk, defocus_ray):
    def mine():
        camera = camera_from_parts(LENS, disk=defocus_disk)
        camera = dataclasses.replace(camera, defocus=True)
        rays = jax.vmap(
            jax.vmap(jax.vmap(defocus_ray, (None, 0, None, None)), (None, 0, 0, None)),
            (None, 0, None, 0),
        )
        h, w = camera.image_height, camera.image_width
        keys = jax.random.split(jax.random.key(1), (h, w, SAMPLES))
        return render_rays(rays(camera, keys, jnp.arange(w), jnp.arange(h)))

    beside(
        mine,
        lambda: render_rays(library_rays(reference_camera(**LENS))),
        "defocus_angle 10, focus_dist 3.4 with your defocus_disk and defocus_ray",
    )
