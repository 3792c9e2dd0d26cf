"""The student's picture beside the reference's, under each exercise.

Each ``show_*`` builds a camera (or the camera rays) from the student's functions, renders the
lesson's scene through it, and shows it next to the same scene through the library's camera. Where
a mistake cannot be seen in a render (a jitter half a pixel off, one key for every pixel, lens
points tied to the jitter) a second row draws what the function did: its sample points inside the
pixel squares, its rays' origins on the lens, with the measured ranges written under them. The
practice pictures are the task's own 400 x 225, with the checks' targets drawn over them. A
function that raises, or returns something unusable, gets a panel that says so instead of a
picture. Each picture takes a second or two on a laptop (the first one in a notebook also
compiles the renderer). Inside the batch grader (``RAYTRACE_GRADING=1``) nothing is drawn.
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
from ..trace import ray_color, sample_image, sample_keys
from ..world import prepare
from . import grading
from .core import short
from .ex05_practice_camera import BALLS, IMAGE_HEIGHT, IMAGE_WIDTH, REFERENCE
from .probe import num
from .rayprobe import ray_parts

WIDTH, HEIGHT = 160, 90  # small: a render in under a second on a laptop
SAMPLES, DEPTH = 8, 8
PRACTICE_SAMPLES = 4  # the practice pictures are the task's 400 x 225: fewer samples each
# The jitter panels: a small camera whose pixels are drawn as squares, many samples in each.
GRID_WIDTH, GRID_HEIGHT, GRID_SAMPLES = 5, 3, 48
LENS_SAMPLES = 200  # rays per pixel of the lens panel (its dots show a density)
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
    origin, direction = origin.reshape(-1, spp, 3), direction.reshape(-1, spp, 3)

    def one(pixel, s):  # the library's one per-pixel loop, on the given rays
        _, k_path = sample_keys(key, pixel, s)
        return ray_color(world, k_path, Ray(origin[pixel, s], direction[pixel, s]), depth)

    return (sample_image(one, height * width, spp) / spp).reshape(height, width, 3)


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
    return _library_rays(camera, jax.random.key(seed), spp)


@functools.partial(jax.jit, static_argnames=("spp",))
def _library_rays(camera, key, spp: int):
    h, w = camera.image_height, camera.image_width

    def one(n, s):
        k_camera, _ = sample_keys(key, n, s)
        return rtcamera.get_ray(camera, k_camera, n % w, n // w)

    ray = jax.vmap(jax.vmap(one, (None, 0)), (0, None))(jnp.arange(h * w), jnp.arange(spp))
    return Ray(ray.origin.reshape(h, w, spp, 3), ray.direction.reshape(h, w, spp, 3))


def compiled(fn, *args):
    """``fn(*args)`` compiled as one program (a student's function vmapped op by op compiles
    every primitive on its own, seconds each on a busy laptop); as it is when it cannot be."""
    try:
        return jax.jit(fn)(*args)
    except NotImplementedError:
        raise
    except Exception:  # noqa: BLE001 - a function jit cannot trace: run it as written
        return fn(*args)


@dataclasses.dataclass(frozen=True)
class Panel:
    """What one panel shows: an image (linear RGB) and/or a drawing ``draw(ax)`` made over it,
    and a measured line written under it."""

    image: np.ndarray | None = None
    draw: object = None
    note: str = ""


def _show_panel(ax, make, label: str) -> None:
    ax.set_axis_off()
    try:
        got = make()
        panel = got if isinstance(got, Panel) else Panel(image=got)
        if panel.image is not None:
            from ..image import to_uint8

            image = np.asarray(panel.image, np.float64)
            if image.ndim != 3 or not np.all(np.isfinite(image)):
                raise ValueError("the picture has NaN or infinite pixels")
            ax.imshow(to_uint8(image), interpolation="nearest")
        if panel.draw is not None:
            panel.draw(ax)
        ax.set_title(label, fontsize=10)
        if panel.note:
            ax.text(0.5, -0.03, panel.note, ha="center", va="top", fontsize=7.5,
                    transform=ax.transAxes)  # fmt: skip
    except NotImplementedError:
        ax.set_axis_off()
        ax.text(0.5, 0.5, "not written yet", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(label, fontsize=10)
    except Exception as err:  # noqa: BLE001 - show the student's error, never crash the cell
        ax.set_axis_off()
        ax.text(0.5, 0.5, short(f"{type(err).__name__}: {err}", 120), ha="center",
                va="center", wrap=True, fontsize=8, transform=ax.transAxes)  # fmt: skip
        ax.set_title(f"{label}: no picture", fontsize=10)


def beside(make_student, make_reference, title: str = "", *, rows=(), row_height: float = 2.9):
    """Show the student's picture (left) and the reference (right); ``rows`` adds more pairs
    ``(make_student, make_reference)`` below. Each ``make`` returns a linear image or a
    :class:`Panel`; a failing one gives a panel with its error. The figure is shown
    (``plt.show``), not returned, so it appears once."""
    if grading():
        return
    import matplotlib.pyplot as plt

    pairs = [(make_student, make_reference), *rows]
    fig, axes = plt.subplots(len(pairs), 2, figsize=(9, row_height * len(pairs)), squeeze=False,
                             layout="constrained")  # fmt: skip
    for (student, reference), (left, right) in zip(pairs, axes):
        _show_panel(left, student, "yours")
        _show_panel(right, reference, "reference")
    if title:
        fig.suptitle(title)
    plt.show()
    plt.close(fig)


# --- what a camera function did: sample points in pixel squares, ray origins on the lens -------


def grid_camera(**settings):
    """The small camera of the jitter panels: ``GRID_WIDTH x GRID_HEIGHT`` pixels."""
    return reference_camera(GRID_WIDTH, GRID_HEIGHT, **settings)


def on_viewport(camera, origin, direction) -> np.ndarray:
    """Where rays cross the camera's focus plane, in pixels from the viewport's upper-left corner:
    ``[..., 2]`` of ``(column, row)``, so pixel ``(i, j)`` is the square ``[i, i+1) x [j, j+1)``.
    NaN for a ray that never reaches the plane."""
    center, p00, du, dv, w = (
        _np(x) for x in (camera.center, camera.pixel00_loc, camera.pixel_delta_u,
                         camera.pixel_delta_v, camera.w)
    )  # fmt: skip
    origin = np.broadcast_to(_np(origin), np.shape(direction))
    direction = _np(direction)
    focus = (p00 - center) @ -w
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (focus - (origin - center) @ -w) / (direction @ -w)
        t = np.where(t > 0, t, np.nan)
    point = origin + t[..., None] * direction - (p00 - 0.5 * (du + dv))
    return np.stack([point @ du / (du @ du), point @ dv / (dv @ dv)], axis=-1)


def include(ax, points, xlim, ylim, pad: float = 0.1, flip_y: bool = False) -> None:
    """Axes limits of at least ``xlim`` and ``ylim``, widened to include every finite point of
    ``points`` ``[n, 2]`` (a point off the axes is a point the student cannot see)."""
    points = np.asarray(points, np.float64).reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]
    (x0, x1), (y0, y1) = xlim, ylim
    if points.size:
        x0, x1 = min(x0, points[:, 0].min() - pad), max(x1, points[:, 0].max() + pad)
        y0, y1 = min(y0, points[:, 1].min() - pad), max(y1, points[:, 1].max() + pad)
    ax.set_xlim(x0, x1)
    ax.set_ylim((y1, y0) if flip_y else (y0, y1))


def _range(name: str, values) -> str:
    values = np.asarray(values)[np.isfinite(values)]
    if values.size == 0:
        return f"{name}: none"
    return f"{name} {values.min():+.2f} to {values.max():+.2f}"


def samples_panel(camera, origin, direction) -> Panel:
    """Rays ``[rows, columns, samples, 3]`` of ``camera``: where each lands on the pixel grid,
    coloured by the pixel it was made for, with the offsets from that pixel's centre measured."""
    direction = _np(direction)
    if direction.ndim != 4 or direction.shape[:2] != (camera.image_height, camera.image_width):
        raise ValueError(
            f"expected rays of shape ({camera.image_height}, {camera.image_width}, samples, 3), "
            f"got {direction.shape}"
        )
    xy = on_viewport(camera, origin, direction)
    rows, columns = np.meshgrid(np.arange(direction.shape[0]), np.arange(direction.shape[1]),
                                indexing="ij")  # fmt: skip
    offset = xy - np.stack([columns, rows], -1)[:, :, None, :] - 0.5
    flat = xy.reshape(-1, 2)
    owner = np.broadcast_to((rows * direction.shape[1] + columns)[..., None], xy.shape[:3]).ravel()
    samples = direction.shape[2]
    keys_shared = _shared_offsets(offset) if samples > 1 else ""
    shared = _sharing_pixels(offset) if samples > 1 else set()

    def draw(ax):
        width, height = camera.image_width, camera.image_height
        palette = _palette(width * height)
        for j in range(height):  # each pixel's square tinted with its samples' colour
            for i in range(width):
                ax.fill([i, i + 1, i + 1, i], [j, j, j + 1, j + 1], lw=0,
                        color=palette[j * width + i], alpha=0.12)  # fmt: skip
                if (j, i) in shared:  # the same offsets as another pixel: the same keys
                    ax.fill([i, i + 1, i + 1, i], [j, j, j + 1, j + 1], fill=False, lw=0,
                            hatch="////", edgecolor="red")  # fmt: skip
        for i in range(width + 1):
            ax.plot([i, i], [0, height], color="0.6", lw=0.8)
        for j in range(height + 1):
            ax.plot([0, width], [j, j], color="0.6", lw=0.8)
        cx, cy = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
        ax.plot(cx.ravel(), cy.ravel(), "k+", ms=4, mew=0.8)
        ax.scatter(flat[:, 0], flat[:, 1], s=3 if samples > 1 else 30, c=palette[owner],
                   linewidths=0)  # fmt: skip
        # Row 0 at the top, as in the picture; widened to every ray that landed elsewhere.
        include(ax, flat, (-0.6, width + 0.6), (-0.6, height + 0.6), flip_y=True)
        ax.set_aspect("equal")

    note = (
        f"offsets from each pixel's centre (+), in pixels:\n{_range('x', offset[..., 0])}, "
        f"{_range('y', offset[..., 1])}" + (f"\n{keys_shared}" if keys_shared else "")
    )
    return Panel(draw=draw, note=note)


def _palette(count: int) -> np.ndarray:
    """``count`` strong colours, neighbours far apart in hue (steps of the golden ratio)."""
    from matplotlib.colors import hsv_to_rgb

    hue = (np.arange(count) * 0.618034) % 1.0
    return hsv_to_rgb(np.stack([hue, np.full(count, 0.9), np.full(count, 0.8)], -1))


def _sharing_pixels(offset) -> set[tuple[int, int]]:
    """The pixels ``(row, column)`` whose offsets are exactly another pixel's (shared keys)."""
    rows, columns = offset.shape[:2]
    patterns: dict[bytes, list[tuple[int, int]]] = {}
    for j in range(rows):
        for i in range(columns):
            patterns.setdefault(np.round(offset[j, i], 3).tobytes(), []).append((j, i))
    return {p for group in patterns.values() if len(group) > 1 for p in group}


def _shared_offsets(offset) -> str:
    """A note when two pixels got exactly the same offsets (the same keys)."""
    per_pixel = np.round(offset.reshape(-1, *offset.shape[2:]), 3)  # float32 noise is ~1e-5
    unique = {per_pixel[n].tobytes() for n in range(per_pixel.shape[0])}
    if len(unique) < per_pixel.shape[0]:
        return (
            f"only {len(unique)} different patterns of offsets for {per_pixel.shape[0]} pixels: "
            "keys shared between pixels"
        )
    return ""


def lens_panel(camera, origin, direction) -> Panel:
    """Where rays start on the defocus disk, face on, in units of its radius, each coloured by its
    pixel jitter along ``u``: independent draws give a speckle of colours, a lens point that
    depends on the jitter gives bands."""
    origin, direction = _np(origin).reshape(-1, 3), _np(direction).reshape(-1, 3)
    center, u, v, w = (_np(x) for x in (camera.center, camera.u, camera.v, camera.w))
    radius = np.linalg.norm(_np(camera.defocus_disk_u))
    d = origin - center
    lens = np.stack([d @ u, d @ v], -1) / radius
    off_plane = np.abs(d @ w).max()
    jitter = on_viewport(camera, origin, direction)[:, 0]
    jitter = jitter - np.floor(jitter) - 0.5  # the offset within whichever pixel it is in

    def draw(ax):
        circle = np.linspace(0, 2 * np.pi, 200)
        ax.plot(np.cos(circle), np.sin(circle), color="0.3", lw=1)
        ax.scatter(lens[:, 0], lens[:, 1], s=1.5, c=jitter, cmap="viridis", vmin=-0.5,
                   vmax=0.5, linewidths=0)  # fmt: skip
        include(ax, lens, (-1.4, 1.4), (-1.4, 1.4))  # a lens far too large still shows
        ax.set_aspect("equal")

    r = np.linalg.norm(lens, axis=-1)
    note = (
        f"ray origins, in disk radii: |p| up to {np.nanmax(r):.2f}, mean |p|² {np.nanmean(r * r):.2f}"
        f" (uniform: 0.50)\noff the lens plane by up to {off_plane:.2g}; colour: the pixel "
        "jitter along u"
    )
    return Panel(draw=draw, note=note)


def key_grid(shape, seed: int = 1):
    return jax.random.split(jax.random.key(seed), shape)


def _pixel_rays(get_ray, camera, samples: int | None = None, seed: int = 1):
    """``get_ray(camera, key, i, j)`` for every pixel of ``camera`` and ``samples`` keys each
    (``GRID_SAMPLES``): ``(origin, direction)`` of shape ``[rows, columns, samples, 3]``."""
    samples = GRID_SAMPLES if samples is None else samples
    h, w = camera.image_height, camera.image_width
    keys = key_grid((h, w, samples), seed)
    per_key = jax.vmap(get_ray, in_axes=(None, 0, None, None))
    try:
        per_pixel = jax.vmap(jax.vmap(per_key, (None, 0, 0, None)), (None, 0, None, 0))
        origin, direction = ray_parts(compiled(per_pixel, camera, keys, jnp.arange(w),
                                               jnp.arange(h)))  # fmt: skip
    except NotImplementedError:
        raise
    except Exception:  # noqa: BLE001 - pixel by pixel, for a function that only vmaps over keys
        parts = [[ray_parts(per_key(camera, keys[j, i], i, j)) for i in range(w)] for j in range(h)]
        origin = np.array([[np.broadcast_to(o, d.shape) for o, d in row] for row in parts])
        direction = np.array([[d for _, d in row] for row in parts])
    return np.broadcast_to(origin, direction.shape), direction


def _first(rays, samples: int):
    """The first ``samples`` rays of each pixel of ``(origin, direction)`` ``[H, W, S, 3]``."""
    return tuple(np.asarray(r)[:, :, :samples] for r in rays)


def _once(make):
    """``make()`` computed on the first call only: two panels drawn from the same rays."""
    return functools.cache(make)


# --- one per exercise ----------------------------------------------------------------------------


def show_camera_basis(camera_basis):
    beside(
        lambda: render_camera(camera_from_parts(WIDE, basis=camera_basis)),
        lambda: render_camera(reference_camera()),
        "lookfrom (-2, 2, 1), lookat (0, 0, -1), vfov 50 with your camera_basis",
    )


# Small images whose rows do not fit exactly: ``(image_width, aspect_ratio)``.
HEIGHT_CASES = ((7, 2.0), (11, 2.4), (12, 15.0))


def image_grid_panel(image_height_for) -> Panel:
    """The images ``image_height_for`` makes for :data:`HEIGHT_CASES`, drawn as grids of square
    pixels side by side (a part row drawn as a part square, no row as nothing)."""
    heights = [float(np.asarray(image_height_for(w, a))) for w, a in HEIGHT_CASES]

    def draw(ax):
        x = 0.0
        for (width, _aspect), height in zip(HEIGHT_CASES, heights):
            rows = max(0.0, height) if np.isfinite(height) else 0.0
            for i in range(width + 1):
                ax.plot([x + i, x + i], [0, rows], color="0.35", lw=0.8)
            for j in range(int(np.floor(rows)) + 1):
                ax.plot([x, x + width], [j, j], color="0.35", lw=0.8)
            if rows != np.floor(rows):
                ax.plot([x, x + width], [rows, rows], color="red", lw=1.5)
            ax.fill([x, x + width, x + width, x], [0, 0, rows, rows], color="tab:blue",
                    alpha=0.25, lw=0)  # fmt: skip
            x += width + 2
        ax.set_xlim(-1, x - 1)
        top = max([6.0] + [h for h in heights if np.isfinite(h)])
        ax.set_ylim(top + 0.5, -0.5)
        ax.set_aspect("equal")

    sizes = ", ".join(f"{w} at {a:.3g}: {num(h)} rows" for (w, a), h in zip(HEIGHT_CASES, heights))
    return Panel(draw=draw, note=f"{sizes}\n(a red line: a part of a row)")


def show_image_height(image_height_for):
    """The small images ``image_height_for`` makes, as grids of pixels, beside the book's."""
    from .ex02_field_of_view import reference_height

    beside(
        lambda: image_grid_panel(image_height_for),
        lambda: image_grid_panel(reference_height),
        "images of a few widths and aspect ratios, one square per pixel",
        row_height=2.4,
    )


VIEWPORT_CASE = (7, 2.0)  # 7 pixels wide at 2:1 asked for: 3 rows, a real ratio of 7 / 3


def viewport_grid_panel(viewport_size, vfov: float) -> Panel:
    """The viewport ``viewport_size`` gives a small image (:data:`VIEWPORT_CASE`), at focus_dist
    1, in scene units, divided into its pixels: square pixels when the width follows the image's
    real ratio."""
    from .ex02_field_of_view import reference_height

    width, aspect = VIEWPORT_CASE
    rows = reference_height(width, aspect)
    vw, vh = (float(x) for x in viewport_size(vfov, 1.0, width, aspect))
    shape = (vw / width) / (vh / rows) if vh else math.inf

    def draw(ax):
        for i in range(width + 1):
            ax.plot([i * vw / width - vw / 2] * 2, [-vh / 2, vh / 2], color="0.35", lw=0.8)
        for j in range(rows + 1):
            ax.plot([-vw / 2, vw / 2], [j * vh / rows - vh / 2] * 2, color="0.35", lw=0.8)
        ax.fill([-vw / 2, vw / 2, vw / 2, -vw / 2], [-vh / 2, -vh / 2, vh / 2, vh / 2],
                color="tab:blue", alpha=0.2, lw=0)  # fmt: skip
        reach = 2 * math.tan(math.radians(vfov) / 2) * 1.6  # the true viewport's scale, widened
        corners = [(-vw / 2, -vh / 2), (vw / 2, vh / 2)]
        include(ax, corners, (-reach, reach), (-reach * 0.6, reach * 0.6))
        ax.set_aspect("equal")

    return Panel(draw=draw, note=(
        f"the viewport of a {width} x {rows} image (asked for {width} wide at {aspect:g}:1), "
        f"vfov {vfov:g},\nfocus_dist 1: {num(vw)} by {num(vh)}; each pixel {num(shape)} times "
        "as wide as it is high"
    ))  # fmt: skip


def show_viewport_size(viewport_size, vfov: float = 40.0):
    from .ex02_field_of_view import reference_viewport

    settings = dict(WIDE, vfov=vfov)
    beside(
        lambda: render_camera(camera_from_parts(settings, viewport=viewport_size)),
        lambda: render_camera(reference_camera(**settings)),
        f"vfov {vfov:g} with your viewport_size;\nbelow, the viewport of a small image whose "
        "rows do not fit its aspect ratio exactly",
        rows=[
            (
                lambda: viewport_grid_panel(viewport_size, vfov),
                lambda: viewport_grid_panel(reference_viewport, vfov),
            )
        ],
    )


def show_viewport(viewport_vectors, pixel_grid):
    def centres(camera):  # rays through the pixel centres only: the grid itself, no jitter
        h, w = camera.image_height, camera.image_width
        j, i = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
        target = (_np(camera.pixel00_loc) + i[..., None] * _np(camera.pixel_delta_u)
                  + j[..., None] * _np(camera.pixel_delta_v))  # fmt: skip
        return _np(camera.center), (target - _np(camera.center))[:, :, None, :]

    def grid(camera):
        # Drawn over the library's pixel squares, so a misplaced grid shows as dots off centre.
        return samples_panel(grid_camera(), *centres(camera))

    beside(
        lambda: render_camera(camera_from_parts(WIDE, vectors=viewport_vectors, grid=pixel_grid)),
        lambda: render_camera(reference_camera()),
        "your viewport_vectors and pixel_grid;\nbelow, your pixel centres over the true pixels",
        rows=[
            (
                lambda: grid(
                    camera_from_parts(
                        WIDE, GRID_WIDTH, GRID_HEIGHT, vectors=viewport_vectors, grid=pixel_grid
                    )
                ),
                lambda: grid(grid_camera()),
            )
        ],
    )


def show_sample_square(sample_square, count: int = 400):
    """The offsets ``sample_square`` draws, inside the pixel's square ``[-0.5, 0.5)²``."""

    def panel(fn):
        keys = jax.random.split(jax.random.key(3), count)
        try:
            offsets = np.asarray(compiled(jax.vmap(fn), keys), np.float64)
        except NotImplementedError:
            raise
        except Exception:  # noqa: BLE001 - not vmappable: one key at a time is fine for a picture
            offsets = np.array([np.asarray(fn(k), np.float64) for k in keys[:100]])
        if offsets.ndim != 2 or offsets.shape[1] != 2:
            raise ValueError(f"expected two numbers per key, got shape {offsets.shape[1:]}")

        def draw(ax):
            for edge in (-1.5, -0.5, 0.5, 1.5):
                ax.plot([edge, edge], [-1.5, 1.5], color="0.6", lw=0.8)
                ax.plot([-1.5, 1.5], [edge, edge], color="0.6", lw=0.8)
            ax.fill([-0.5, 0.5, 0.5, -0.5], [-0.5, -0.5, 0.5, 0.5], color="0.9", zorder=0)
            ax.scatter(offsets[:, 0], offsets[:, 1], s=4, color="tab:blue", linewidths=0)
            ax.plot([0], [0], "k+", ms=8)
            include(ax, offsets, (-1.6, 1.6), (-1.6, 1.6), flip_y=True)
            ax.set_aspect("equal")

        note = f"{_range('dx', offsets[:, 0])}, {_range('dy', offsets[:, 1])}\n(the pixel: -0.50 to +0.50)"
        return Panel(draw=draw, note=note)

    beside(
        lambda: panel(sample_square),
        lambda: panel(lambda key: jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)),
        f"{count} offsets from sample_square; the grey square is the pixel, + its centre",
        row_height=3.4,
    )


def show_get_ray(get_ray):
    """Where ``get_ray``'s rays cross the viewport, for every pixel of a small image."""
    camera = grid_camera()
    beside(
        lambda: samples_panel(camera, *_pixel_rays(get_ray, camera)),
        lambda: samples_panel(camera, *_pixel_rays(rtcamera.get_ray, camera)),
        f"{GRID_SAMPLES} rays of get_ray per pixel of a {GRID_WIDTH} x {GRID_HEIGHT} image:\n"
        "each colour should fill its own square",
        row_height=2.6,
    )


def show_camera_rays(camera_rays):
    camera = reference_camera()
    small = grid_camera()

    def grid(make):
        rays = make(small, jax.random.key(2), GRID_SAMPLES)
        return samples_panel(small, *ray_parts(rays, "the rays"))

    beside(
        lambda: render_rays(camera_rays(camera, jax.random.key(1), SAMPLES)),
        lambda: render_rays(library_rays(camera)),
        f"your camera_rays, {SAMPLES} samples per pixel;\nbelow, where the rays of a "
        f"{GRID_WIDTH} x {GRID_HEIGHT} image cross the viewport",
        rows=[
            (
                lambda: grid(camera_rays),
                lambda: grid(lambda cam, key, spp: library_rays(cam, 2, spp)),
            )
        ],
    )


def project(camera, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points through a pinhole ``camera``: ``(x, y, depth)``, x and y in pixels from the
    image's upper-left corner (the image spans ``[0, W] x [0, H]``), depth along the view."""
    center, w = _np(camera.center), _np(camera.w)
    d = np.asarray(points, np.float64) - center
    depth = d @ -w
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = on_viewport(camera, center, d)
    return xy[..., 0], xy[..., 1], depth


def ball_outline(camera, name: str, count: int = 4000):
    """The picture of a ball of the lesson's scene: its projected surface points (None where part
    of it is behind the camera)."""
    center, radius = BALLS[name]
    k = np.arange(count) + 0.5
    z = 1 - 2 * k / count
    phi = math.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z * z)
    points = np.asarray(center) + radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)
    x, y, depth = project(camera, points)
    return None if np.any(depth <= 0) else (x, y)


def practice_overlay(task: str, camera) -> tuple[object, str]:
    """``(draw, note)``: the target of a practice task drawn over its picture, and how far off."""
    width, height = camera.image_width, camera.image_height
    if task == "centre_the_glass_ball":
        x, y, depth = project(camera, [BALLS["glass"][0]])
        off = math.hypot(x[0] - width / 2, y[0] - height / 2) if depth[0] > 0 else math.inf

        def draw(ax):
            ax.axvline(width / 2, color="white", lw=0.8, ls="--")
            ax.axhline(height / 2, color="white", lw=0.8, ls="--")
            if depth[0] > 0:
                ax.plot(x, y, "x", color="red", ms=8, mew=2)

        return (
            draw,
            f"the glass ball's centre (x) is {off:.1f} pixels\nfrom the image centre (goal: 1)",
        )
    if task == "frame_all_three_balls":
        boxes = {name: ball_outline(camera, name) for name in BALLS}
        out = [n for n, b in boxes.items() if b is None or b[0].min() < 0 or b[1].min() < 0
               or b[0].max() > width or b[1].max() > height]  # fmt: skip

        def draw(ax):
            for box in boxes.values():
                if box is not None:
                    x0, x1, y0, y1 = box[0].min(), box[0].max(), box[1].min(), box[1].max()
                    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], lw=1, color="white")
            ax.set_xlim(-0.5, width - 0.5)
            ax.set_ylim(height - 0.5, -0.5)

        return draw, (
            ("cut off by an edge: " + ", ".join(out)) if out else "no ball is cut off"
        ) + "\n(white: each ball's outline box)"
    if task == "metal_ball_fills_80_percent":
        outline = ball_outline(camera, "metal")
        if outline is None:
            return None, "the metal ball is (partly) behind the camera"
        top, bottom = outline[1].min(), outline[1].max()

        def draw(ax):
            for edge in (top, bottom):
                ax.axhline(edge, color="white", lw=1)
            middle = (top + bottom) / 2
            for sign in (-1, 1):  # where the edges may be: 77% to 83% of the height apart
                ax.axhspan(middle + sign * 0.385 * height, middle + sign * 0.415 * height,
                           color="red", alpha=0.35, lw=0)  # fmt: skip
            ax.set_ylim(height - 0.5, -0.5)

        return draw, (
            f"the metal ball's edges (white) are {(bottom - top) / height:.1%} of the height "
            "apart;\nthe goal, 77% to 83%, puts them in the red bands"
        )
    if task == "upside_down":
        center, radius = BALLS["blue"]
        x, y, depth = project(camera, [center, np.asarray(center) + (0.0, radius, 0.0)])

        def draw(ax):
            if np.all(depth > 0):
                ax.annotate("", xy=(x[1], y[1]), xytext=(x[0], y[0]),
                            arrowprops={"arrowstyle": "-|>", "color": "red", "lw": 2})  # fmt: skip

        return draw, "red arrow: the world's up,\nfrom the blue ball's centre to its top"
    return None, ""


def show_practice(task):
    """The student's camera settings for a practice task, at the task's own 400 x 225, with what
    the check measures drawn over the picture."""
    reference = REFERENCE.get(task.__name__)

    def picture(settings):
        camera = reference_camera(IMAGE_WIDTH, IMAGE_HEIGHT, **dict(settings))
        draw, note = practice_overlay(task.__name__, camera)
        image = render_rays(library_rays(camera, spp=PRACTICE_SAMPLES))
        return Panel(image=image, draw=draw, note=note)

    def theirs():
        if reference is None:
            raise ValueError(f"no reference for {task.__name__}")
        return picture(reference)

    beside(lambda: picture(task()), theirs, f"{task.__name__}, {IMAGE_WIDTH} x {IMAGE_HEIGHT}",
           row_height=3.4)  # fmt: skip


def show_defocus(defocus_disk, defocus_ray):
    def student_camera(width=WIDTH, height=HEIGHT):
        camera = camera_from_parts(LENS, width, height, disk=defocus_disk)
        return dataclasses.replace(camera, defocus=True)

    def mine():
        camera = student_camera()
        rays = jax.vmap(
            jax.vmap(jax.vmap(defocus_ray, (None, 0, None, None)), (None, 0, 0, None)),
            (None, 0, None, 0),
        )
        h, w = camera.image_height, camera.image_width
        keys = jax.random.split(jax.random.key(1), (h, w, SAMPLES))
        return render_rays(compiled(rays, camera, keys, jnp.arange(w), jnp.arange(h)))

    small = dataclasses.replace(grid_camera(**LENS), defocus=True)
    # The lens gets more rays than the pixel squares: how they spread over the disk (crowding,
    # corners, bands of colour) shows in a few thousand dots.
    yours = _once(lambda: _pixel_rays(defocus_ray, student_camera(GRID_WIDTH, GRID_HEIGHT),
                                      LENS_SAMPLES))  # fmt: skip
    reference = _once(lambda: _pixel_rays(rtcamera.get_ray, small, LENS_SAMPLES))
    beside(
        mine,
        lambda: render_rays(library_rays(reference_camera(**LENS))),
        "defocus_angle 10, focus_dist 3.4 with your defocus_disk and defocus_ray;\nbelow, where "
        f"the rays of a {GRID_WIDTH} x {GRID_HEIGHT} image start on the lens and cross the focus plane",
        rows=[
            (lambda: lens_panel(small, *yours()), lambda: lens_panel(small, *reference())),
            (lambda: samples_panel(small, *_first(yours(), GRID_SAMPLES)),
             lambda: samples_panel(small, *_first(reference(), GRID_SAMPLES))),
        ],
        row_height=3.1,
    )


# --- exercise 7: the fit, step by step ------------------------------------------------------------

FIT_STEPS = tuple(range(0, 101, 10))


def fit_panel(fit_vfov, what: str, image_loss=None) -> Panel:
    """``fit_vfov`` from lesson 08's start, after 0, 10, ..., 100 steps: ``what`` is ``"vfov"``
    (with the target's as a dashed line) or ``"loss"``: ``image_loss`` of the balls' sizes
    against the target at each (the mean squared error when it is None)."""
    from .ex07_fit_the_camera import LEARNING_RATE, START_VFOV, TRUE_VFOV, ball_sizes

    target = np.asarray(ball_sizes(TRUE_VFOV), np.float32)
    vfovs = np.array([float(np.asarray(fit_vfov(jnp.asarray(target), START_VFOV, n,
                                                LEARNING_RATE))) for n in FIT_STEPS])  # fmt: skip

    def loss(v):
        sizes = np.asarray(ball_sizes(v), np.float32)
        if image_loss is None:
            return float(np.mean((np.float64(sizes) - target) ** 2))
        return float(np.asarray(image_loss(jnp.asarray(sizes), jnp.asarray(target))))

    losses = np.array([loss(v) if np.isfinite(v) else np.nan for v in vfovs])

    def draw(ax):
        ax.set_axis_on()
        if what == "vfov":
            ax.plot(FIT_STEPS, vfovs, "o-", ms=3)
            ax.axhline(TRUE_VFOV, color="0.4", ls="--", lw=1)
            ax.set_ylabel("vfov (degrees)", fontsize=8)
        else:
            ax.semilogy(FIT_STEPS, np.maximum(losses, 1e-16), "o-", ms=3, color="tab:red")
            ax.set_ylabel("image_loss", fontsize=8)
        ax.set_xlabel("steps", fontsize=8)
        ax.tick_params(labelsize=7)

    if what == "vfov":
        note = f"vfov after 100 steps: {num(vfovs[-1])} (the target's: {num(TRUE_VFOV)})"
    else:
        note = f"image_loss at the start: {losses[0]:.3g}; after 100 steps: {losses[-1]:.2g}"
    return Panel(draw=draw, note=note)


def show_fit(fit_vfov, image_loss=None):
    """Your fit from lesson 08's start beside the reference's: vfov every 10 steps and, below,
    your ``image_loss`` of the balls' sizes there (the reference's loss on the right)."""
    from .ex07_fit_the_camera import START_VFOV, reference_fit, reference_loss

    beside(
        lambda: fit_panel(fit_vfov, "vfov"),
        lambda: fit_panel(reference_fit, "vfov"),
        f"your fit_vfov from {START_VFOV:g} degrees, after 0 to 100 steps;\nbelow, your "
        "image_loss of the balls' sizes against the target at each",
        rows=[
            (
                lambda: fit_panel(fit_vfov, "loss", image_loss),
                lambda: fit_panel(reference_fit, "loss", reference_loss),
            )
        ],
    )
