"""Draw the figures of ``05-positionable-camera.md`` into ``lessons/figures/``.

Two kinds. The renders are ``rt.render`` of the lesson's scene (``lesson_camera_scene``: a yellow
ground, a blue matte ball in the middle, a hollow glass ball on the left, a fuzzy metal ball on
the right) through a camera made by ``rt.initialize``; they are small (200x112, 64 samples per
pixel, depth 10). The diagrams (the vfov triangle, the camera frame, the viewport's pixel grid)
are matplotlib drawings whose every point is read off ``rt.camera_basis`` and ``rt.initialize``,
so they show what the code computes. The whole script takes 10-30 seconds on two cores; run it
from anywhere: ``.venv/bin/python lessons/make_camera_figures.py`` (``--diagrams``: the diagrams
only, a few seconds).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np
from matplotlib.figure import Figure

import raytrace as rt
from raytrace.scene import lesson_camera_scene

FIGURES = Path(__file__).resolve().parent / "figures"
WIDTH = 200  # image_height_for(200, 16 / 9) = 112
SPP, DEPTH = 64, 10
LOOKAT = (0.0, 0.0, -1.0)
SCENE = lesson_camera_scene()


def camera(lookfrom=(3.0, 3.0, 2.0), vfov=20.0, vup=(0.0, 1.0, 0.0)) -> rt.Camera:
    return rt.initialize(image_width=WIDTH, vfov=vfov, lookfrom=lookfrom, lookat=LOOKAT, vup=vup)


def render(cam: rt.Camera, spp: int = SPP, seed: int = 0) -> np.ndarray:
    """The linear image ``[H, W, 3]``; the same seed gives the same image."""
    return np.asarray(rt.render(cam, SCENE, jax.random.key(seed), spp, DEPTH))


def vec(x) -> str:
    return "(" + ", ".join(f"{c:g}" for c in x) + ")"


def save(fig: Figure, name: str, folder: Path = FIGURES) -> Path:
    """Write the figure through a temporary file in the same folder, so no half-written PNG is
    ever left under the real name."""
    path = Path(folder) / name
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".png")
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png")
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a figure is for everyone to read
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    print(f"wrote {path}")
    return path


def panels(images, titles, columns: int, width: float = 2.3) -> Figure:
    """A labelled grid of linear images, gamma-corrected by ``rt.show``; ``width`` inches each."""
    rows = -(-len(images) // columns)
    height = width * images[0].shape[0] / images[0].shape[1] + 0.25  # and the title
    fig = Figure(figsize=(width * columns, height * rows), dpi=110, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, columns)).ravel()
    for ax, image, title in zip(axes, images, titles):
        rt.show(image, title, ax=ax)
        ax.title.set_fontsize(7.5)
    for ax in axes[len(images) :]:
        ax.set_axis_off()
    return fig


def field_of_view() -> None:
    lookfrom = (-2.0, 2.0, 1.0)
    images = [render(camera(lookfrom, vfov)) for vfov in (90.0, 20.0)]
    titles = [f"lookfrom {vec(lookfrom)}, vfov {vfov:g}" for vfov in (90, 20)]
    save(panels(images, titles, 2), "camera-vfov.png")


def positions() -> None:
    """One field of view, six places to stand; every camera looks at the blue ball's centre."""
    views = [
        ((-2.0, 2.0, 1.0), (0.0, 1.0, 0.0)),
        ((3.0, 3.0, 2.0), (0.0, 1.0, 0.0)),
        ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
        ((4.0, 1.0, -1.0), (0.0, 1.0, 0.0)),
        ((0.0, 0.5, -5.0), (0.0, 1.0, 0.0)),
        # Straight above the lookat point vup (0, 1, 0) is parallel to the view: a top view needs
        # another "up", here the world's -z (away from where the other cameras stand).
        ((0.0, 4.0, -1.0), (0.0, 0.0, -1.0)),
    ]
    images = [render(camera(lookfrom, 50.0, vup)) for lookfrom, vup in views]
    titles = [
        f"lookfrom {vec(lookfrom)}" + (f", vup {vec(vup)}" if vup != (0.0, 1.0, 0.0) else "")
        for lookfrom, vup in views
    ]
    fig = panels(images, titles, 3)
    fig.suptitle(f"lookat {vec(LOOKAT)}, vfov 50", fontsize=8)
    save(fig, "camera-positions.png")


def mirrored(cam: rt.Camera) -> rt.Camera:
    """The camera whose frame is ``(-u, v, w)``: what ``u = cross(w, vup), v = cross(u, w)``
    gives. Column 0 starts at the right edge and runs left; rows are unchanged."""
    width = cam.image_width
    return dataclasses.replace(
        cam,
        pixel00_loc=cam.pixel00_loc + (width - 1) * cam.pixel_delta_u,
        pixel_delta_u=-cam.pixel_delta_u,
    )


def up_and_handedness() -> None:
    """A view with sky in it, so that "up" shows: normal, upside down, mirrored."""
    lookfrom = (-2.0, 2.0, 1.0)
    normal = camera(lookfrom, 50.0)
    flipped = camera(lookfrom, 50.0, vup=(0.0, -1.0, 0.0))
    images = [render(normal), render(flipped), render(mirrored(normal))]
    titles = [
        "vup (0, 1, 0)",
        "vup (0, -1, 0): a half turn",
        "cross(w, vup) and cross(u, w): mirrored",
    ]
    save(panels(images, titles, 3), "camera-vup.png")


def samples_per_pixel() -> None:
    counts = (1, 4, 16, 64)
    images = [render(camera(), spp=spp) for spp in counts]
    titles = [f"samples_per_pixel {spp}" for spp in counts]
    save(panels(images, titles, 4), "camera-spp.png")


# --- diagrams: the geometry of section 2-4, drawn from the library's own numbers ---------------
#
# Each diagram builds its camera with ``rt.initialize`` / ``rt.camera_basis`` and reads every
# point it draws off that camera, so a picture that disagreed with the code could not be drawn.
# They need no rendering: all three take about a second.

INK, SOFT, ACCENT, WARM = "#222222", "#9a9a9a", "#1f5fbf", "#c0392b"


def in_frame(cam: rt.Camera, point) -> np.ndarray:
    """``point`` in the camera's own coordinates ``(along u, along v, along -w)`` from its centre."""
    d = np.asarray(point, np.float64) - np.asarray(cam.center, np.float64)
    u, v, w = (np.asarray(x, np.float64) for x in (cam.u, cam.v, cam.w))
    return np.array([d @ u, d @ v, -(d @ w)])


def viewport_corners(cam: rt.Camera) -> dict[str, np.ndarray]:
    """The viewport's upper-left corner and its two edges, recovered from the pixel grid."""
    p00, du, dv = (np.asarray(x, np.float64) for x in (cam.pixel00_loc, cam.pixel_delta_u,
                                                       cam.pixel_delta_v))  # fmt: skip
    upper_left = p00 - 0.5 * (du + dv)
    return {
        "upper_left": upper_left,
        "viewport_u": cam.image_width * du,
        "viewport_v": cam.image_height * dv,
        "middle": upper_left + 0.5 * (cam.image_width * du + cam.image_height * dv),
    }


def arrow(ax, start, end, color=INK, label=None, offset=(0, 0), **kw) -> None:
    ax.annotate("", xy=end, xytext=start,
                arrowprops={"arrowstyle": "-|>", "color": color, "lw": kw.pop("lw", 1.6),
                                "shrinkA": 0, "shrinkB": 0, "mutation_scale": kw.pop("scale", 12)})  # fmt: skip
    if label:
        mid = (np.asarray(start) + np.asarray(end)) / 2 + np.asarray(offset)
        ax.text(*mid, label, color=color, ha="center", va="center", **kw)


def vfov_diagram(folder: Path = FIGURES) -> Path:
    """The side view of section 3: the fan of rays, ``h = tan(theta / 2)`` at distance 1 and the
    viewport at ``focus_dist``."""
    vfov, focus_dist = 50.0, 2.6
    cam = rt.initialize(image_width=16, image_height=9, vfov=vfov, focus_dist=focus_dist)
    corners = viewport_corners(cam)
    top = in_frame(cam, corners["upper_left"] + corners["viewport_u"] / 2)  # top edge's middle
    bottom = in_frame(cam, corners["upper_left"] + corners["viewport_u"] / 2
                      + corners["viewport_v"])  # fmt: skip
    mid = in_frame(cam, corners["middle"])
    h = top[1] / top[2]  # the half-height at distance 1
    np.testing.assert_allclose(h, np.tan(np.radians(vfov) / 2), rtol=1e-5)

    fig = Figure(figsize=(6.4, 3.4), dpi=110, layout="constrained")
    ax = fig.subplots()
    ax.set_aspect("equal")
    ax.set_axis_off()
    # (depth along -w, height along v): the camera looks to the right.
    reach = 1.15
    ax.plot([0, top[2] * reach], [0, top[1] * reach], color=ACCENT, lw=1.3)
    ax.plot([0, bottom[2] * reach], [0, bottom[1] * reach], color=ACCENT, lw=1.3)
    ax.plot([0, mid[2] * reach], [0, 0], color=SOFT, lw=1, ls="--")
    ax.text(mid[2] * reach + 0.05, 0, "−w\n(toward lookat)", color=SOFT, ha="left",
            va="center", fontsize=8)  # fmt: skip
    ax.plot([top[2], bottom[2]], [top[1], bottom[1]], color=INK, lw=3, solid_capstyle="butt")
    ax.text(top[2] - 0.06, bottom[1] * 0.8, "the viewport", ha="right", va="center", fontsize=8)
    # The right triangle at distance 1: adjacent side 1, opposite side h.
    ax.plot([1, 1], [0, h], color=WARM, lw=2)
    corner = 0.07
    ax.plot([1 - corner, 1 - corner, 1], [0, corner, corner], color=WARM, lw=0.8)
    ax.text(1.05, h / 2, "h = tan(θ/2)", color=WARM, ha="left", va="center")
    arrow(ax, (0, -0.2), (1, -0.2), WARM, "1", (0, -0.1), fontsize=8, lw=1, scale=8)
    # The same triangle scaled by focus_dist reaches the viewport's top edge.
    x = top[2] + 0.12
    ax.plot([x, x + 0.05, x + 0.05, x], [0, 0, top[1], top[1]], color=INK, lw=0.8)
    ax.text(x + 0.12, top[1] / 2, "h · focus_dist\n= viewport_height / 2", ha="left",
            va="center")  # fmt: skip
    theta = np.radians(np.linspace(0, vfov / 2, 30))
    ax.plot(0.55 * np.cos(theta), 0.55 * np.sin(theta), color=INK, lw=1)
    ax.text(0.62 * np.cos(np.radians(vfov / 4)), 0.62 * np.sin(np.radians(vfov / 4)),
            "θ/2", ha="left", va="center")  # fmt: skip
    ax.plot([0], [0], "o", color=INK, ms=6)
    ax.text(-0.08, 0, "lookfrom", ha="right", va="center")
    arrow(ax, (0, bottom[1] - 0.45), (focus_dist, bottom[1] - 0.45), INK, "focus_dist",
          (0, -0.13))  # fmt: skip
    ax.set_title(f"vfov = {vfov:g}°, seen from the side: v up, −w to the right", fontsize=8.5)
    ax.set_xlim(-0.9, top[2] * 1.75)
    ax.set_ylim(bottom[1] - 0.75, top[1] * reach + 0.05)
    return save(fig, "camera-vfov-diagram.png", folder)


def frame_diagram(folder: Path = FIGURES) -> Path:
    """Section 2 in 3D: ``w`` back from ``lookat``, ``u = unit(cross(vup, w))``, ``v = cross(w, u)``,
    and ``vup``'s part perpendicular to ``w`` (along ``v``), in a parallel projection seen from
    behind the camera, up and to its right."""
    lookfrom, lookat = np.array([3.0, 3.0, 2.0]), np.array([0.0, 0.0, -1.0])
    vup = np.array([0.0, 1.0, 0.0])
    u, v, w = (np.asarray(x, np.float64) for x in rt.camera_basis(lookfrom, lookat, vup))
    projected = vup - (vup @ w) * w  # what cross(vup, w) keeps of vup
    np.testing.assert_allclose(projected / np.linalg.norm(projected), v, atol=1e-6)

    # Seen from behind the camera, to its right and a little above, with the camera's v upright.
    eye = 0.75 * u + 0.35 * v + 1.0 * w
    eye /= np.linalg.norm(eye)
    right = np.cross(v, eye)
    right /= np.linalg.norm(right)
    screen_up = np.cross(eye, right)

    def xy(point):
        d = np.asarray(point, np.float64) - lookfrom
        return np.array([d @ right, d @ screen_up])

    fig = Figure(figsize=(5.6, 4.4), dpi=110, layout="constrained")
    ax = fig.subplots()
    ax.set_aspect("equal")
    ax.set_axis_off()
    s = 0.85  # the camera's u-v plane, a square around lookfrom, perpendicular to w
    corners = ((-s, -s), (s, -s), (s, s), (-s, s))
    square = np.array([xy(lookfrom + a * u + b * v) for a, b in corners])
    ax.fill(*square.T, color=ACCENT, alpha=0.08, lw=0.8, ec=SOFT)
    ax.text(*(xy(lookfrom - s * u - s * v) + (0.05, -0.05)), "the plane of u and v",
            color=SOFT, fontsize=7.5, ha="left", va="top")  # fmt: skip
    toward = lookfrom - 2.2 * w
    ax.plot(*np.stack([xy(lookfrom), xy(toward)]).T, color=SOFT, ls="--", lw=1)
    ax.text(*(xy(toward) + (0, -0.08)), "toward lookat (−w)", color=SOFT, fontsize=8,
            ha="center", va="top")  # fmt: skip

    def vector(direction, color, label, offset, lw=2.0):
        arrow(ax, xy(lookfrom), xy(lookfrom + direction), color, lw=lw)
        ax.text(*(xy(lookfrom + direction) + offset), label, color=color, ha="center",
                va="center", fontsize=9)  # fmt: skip

    vector(vup, WARM, "vup", (-0.1, 0.08), lw=1.4)
    ax.plot(*np.stack([xy(lookfrom + vup), xy(lookfrom + projected)]).T, color=WARM, ls=":",
            lw=1.2)  # fmt: skip
    arrow(ax, xy(lookfrom), xy(lookfrom + projected), WARM, lw=1.2)
    ax.text(*(xy(lookfrom + 0.5 * vup) + (-0.1, 0.0)),
            "vup − (vup·w) w, along v:\nthe part of vup that\ncross(vup, w) keeps", color=WARM,
            fontsize=7.5, ha="right", va="center")  # fmt: skip
    vector(u, ACCENT, "u = unit(cross(vup, w))\n(right)", (0.1, -0.2))
    vector(v, ACCENT, "v = cross(w, u)\n(up)", (0.0, 0.16))
    vector(w, ACCENT, "w = unit(lookfrom − lookat)\n(backward)", (-0.1, -0.2))
    ax.plot(*xy(lookfrom), "o", color=INK, ms=5)
    ax.text(*(xy(lookfrom) + (0.06, 0.06)), "lookfrom", fontsize=8, ha="left", va="bottom")
    # The world's axes, for orientation.
    base = xy(lookfrom) + (1.55, -1.1)
    for axis, name in zip(np.eye(3), "xyz"):
        tip = base + 0.35 * np.array([axis @ right, axis @ screen_up])
        arrow(ax, base, tip, SOFT, lw=1, scale=8)
        ax.text(*(base + 1.35 * (tip - base)), name, color=SOFT, fontsize=8, ha="center",
                va="center")  # fmt: skip
    ax.set_xlim(-2.0, 2.3)
    ax.set_ylim(-1.5, 1.45)
    ax.set_title(f"lookfrom {vec(lookfrom)}, lookat {vec(lookat)}, vup {vec(vup)}", fontsize=8.5)
    return save(fig, "camera-frame-diagram.png", folder)


def viewport_diagram(folder: Path = FIGURES) -> Path:
    """Section 4 face on: the viewport's edges, the pixel grid, ``pixel00_loc`` and the steps,
    for a 6 x 4 image, as the camera sees it (u to the right, v up)."""
    width, height = 6, 4
    cam = rt.initialize(image_width=width, image_height=height, vfov=40.0, lookfrom=(3, 3, 2),
                        lookat=LOOKAT, focus_dist=3.0)  # fmt: skip
    corners = viewport_corners(cam)
    middle = corners["middle"]
    np.testing.assert_allclose(middle, cam.center - 3.0 * cam.w, atol=1e-5)

    def xy(point):  # on the viewport, in pixel steps from its middle: (along u, along v)
        return (in_frame(cam, point)[:2] - in_frame(cam, middle)[:2]) / step

    p00, du, dv = (np.asarray(x, np.float64) for x in (cam.pixel00_loc, cam.pixel_delta_u,
                                                       cam.pixel_delta_v))  # fmt: skip
    step = np.linalg.norm(du)
    ul, vu, vv = corners["upper_left"], corners["viewport_u"], corners["viewport_v"]
    fig = Figure(figsize=(8.0, 5.0), dpi=110, layout="constrained")
    ax = fig.subplots()
    ax.set_aspect("equal")
    ax.set_axis_off()
    for i in range(width + 1):
        ax.plot(*np.stack([xy(ul + i * du), xy(ul + i * du + vv)]).T, color=SOFT, lw=0.7)
    for j in range(height + 1):
        ax.plot(*np.stack([xy(ul + j * dv), xy(ul + j * dv + vu)]).T, color=SOFT, lw=0.7)
    centres = np.array([xy(p00 + i * du + j * dv) for j in range(height) for i in range(width)])
    ax.plot(*centres.T, "o", color=SOFT, ms=3)
    # The viewport's two edges, drawn just outside it.
    arrow(ax, xy(ul) + (0, 0.3), xy(ul + vu) + (0, 0.3), INK)
    ax.text(*(xy(ul + vu / 2) + (0, 0.42)), "viewport_u = viewport_width · u", ha="center",
            va="bottom")  # fmt: skip
    arrow(ax, xy(ul) - (0.3, 0), xy(ul + vv) - (0.3, 0), INK)
    ax.text(*(xy(ul + vv / 2) - (0.42, 0)), "viewport_v =\nviewport_height · (−v)", ha="right",
            va="center")  # fmt: skip
    ax.plot(*xy(ul), "s", color=INK, ms=5)
    ax.text(*(xy(ul) + (-0.12, 0.12)), "viewport_upper_left", ha="right", va="bottom",
            fontsize=8)  # fmt: skip
    # The first pixel's centre and the two steps from it.
    arrow(ax, xy(p00), xy(p00 + du), WARM, scale=10)
    ax.text(*(xy(p00) + (0.5, 0.1)), "pixel_delta_u", color=WARM, ha="center", va="bottom",
            fontsize=8)  # fmt: skip
    arrow(ax, xy(p00), xy(p00 + dv), WARM, scale=10)
    ax.text(*(xy(p00) + (-0.1, -0.5)), "pixel_delta_v", color=WARM, ha="right", va="center",
            fontsize=8, rotation=90)  # fmt: skip
    ax.plot(*xy(p00), "o", color=WARM, ms=6)
    ax.annotate("pixel00_loc = viewport_upper_left\n+ (pixel_delta_u + pixel_delta_v) / 2",
                xy=xy(p00), xytext=xy(p00) + (0.6, -1.05), color=WARM, fontsize=8,
                va="top", bbox={"fc": "white", "ec": "none", "pad": 1},
                arrowprops={"arrowstyle": "-", "color": WARM, "lw": 0.7, "shrinkB": 4})  # fmt: skip
    i, j = 4, 2
    ax.plot(*xy(p00 + i * du + j * dv), "o", color=ACCENT, ms=6)
    ax.text(*(xy(p00 + i * du + j * dv) + (0, -0.15)),
            f"pixel ({i}, {j}) = pixel00_loc\n+ {i} pixel_delta_u + {j} pixel_delta_v",
            color=ACCENT, ha="center", va="top", fontsize=7.5,
            bbox={"fc": "white", "ec": "none", "pad": 1})  # fmt: skip
    ax.plot([0], [0], "+", color=INK, ms=10)
    ax.text(0.1, -0.1, "center − focus_dist · w", fontsize=7.5, va="top")
    ax.set_xlim(-width / 2 - 2.6, width / 2 + 0.2)
    ax.set_ylim(-height / 2 - 0.2, height / 2 + 0.9)
    ax.set_title(f"the viewport of a {width} x {height} image, as the camera sees it "
                 "(u to the right, v up)", fontsize=8.5)  # fmt: skip
    return save(fig, "camera-viewport-diagram.png", folder)


DIAGRAMS = (vfov_diagram, frame_diagram, viewport_diagram)


RENDERS = (field_of_view, positions, up_and_handedness, samples_per_pixel)


def main(argv: list[str] | None = None, diagrams=DIAGRAMS, renders=RENDERS, script=__file__) -> int:
    """Every figure; ``--diagrams`` draws only the diagrams (a few seconds, no rendering). The
    sibling script passes its own ``diagrams`` and ``renders``."""
    argv = sys.argv[1:] if argv is None else argv
    if set(argv) - {"--diagrams"}:
        print(f"usage: {Path(script).name} [--diagrams]", file=sys.stderr)
        return 2
    FIGURES.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    for make in diagrams if argv else diagrams + renders:
        make()
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
