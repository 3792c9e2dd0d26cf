"""Render the figures of ``05-positionable-camera.md`` into ``lessons/figures/``.

Every picture is ``rt.render`` of the lesson's scene (``lesson_camera_scene``: a yellow ground,
a blue matte ball in the middle, a hollow glass ball on the left, a fuzzy metal ball on the right)
through a camera made by ``rt.initialize``. Renders are small (200x112, 64 samples per pixel,
depth 10), so the whole script runs in 10-20 seconds on two cores. Run it from anywhere:
``.venv/bin/python lessons/make_camera_figures.py``.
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


def save(fig: Figure, name: str) -> None:
    """Write the figure through a temporary file in the same folder, so no half-written PNG is
    ever left under the real name."""
    path = FIGURES / name
    fd, tmp = tempfile.mkstemp(dir=FIGURES, prefix=f".{path.stem}-", suffix=".png")
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png")
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a figure is for everyone to read
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    print(f"wrote {path}")


def panels(images, titles, columns: int) -> Figure:
    """A labelled grid of linear images, gamma-corrected by ``rt.show``."""
    rows = -(-len(images) // columns)
    fig = Figure(figsize=(2.3 * columns, 1.55 * rows), dpi=110, layout="constrained")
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
    titles = ["vup (0, 1, 0)", "vup (0, -1, 0): a half turn", "cross(w, vup) and cross(u, w): mirrored"]
    save(panels(images, titles, 3), "camera-vup.png")


def samples_per_pixel() -> None:
    counts = (1, 4, 16, 64)
    images = [render(camera(), spp=spp) for spp in counts]
    titles = [f"samples_per_pixel {spp}" for spp in counts]
    save(panels(images, titles, 4), "camera-spp.png")


def main() -> int:
    FIGURES.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    for make in (field_of_view, positions, up_and_handedness, samples_per_pixel):
        make()
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
