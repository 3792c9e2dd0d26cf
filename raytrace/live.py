"""A camera you can drag: ``rt.interactive(scene)`` in Jupyter or Colab.

Sliders for the orbit angle and elevation about ``lookat``, the distance from it, ``vfov``,
``defocus_angle`` and ``focus_dist``. Moving one renders a 1-sample preview at once; while the
sliders rest, more 1-sample passes are added into the picture until ``max_spp``. The label under
the picture gives the preview's frames per second and the samples so far. Refining waits while a
notebook cell runs, so the viewer never slows the student's own code (a check cell, a render).

It never recompiles when a slider moves: every slider is a traced float (the camera a
``Camera`` of arrays, the scene moved into its frame by ``world.prepare`` on the host), and the
camera is always built with its lens disk on (a pinhole's disk is just zero), so even moving
``defocus_angle`` off 0 changes no static structure. One pass is the readable per-ray renderer
(``rendering.per_ray_image``, the one per-pixel loop) at 1 sample per pixel, jitted once per
image size. The orbit is ``batch.Orbit``'s, the one ``raytrace batch --orbit`` turns: orbit 0,
the scene's elevation and distance give the scene's own camera.

Needs the ``notebook`` extra (``pip install 'raytrace[notebook]'``: ipywidgets). In Colab, run
``from google.colab import output; output.enable_custom_widget_manager()`` first.

``python -m raytrace.live --bench`` prints the preview's frames per second at 200 and 400
pixels wide, without widgets.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from .batch import Orbit
from .camera import Camera, initialize
from .image import png_bytes
from .rendering import per_ray_image
from .scene import Scene
from .validate import whole_at_least
from .world import prepare

SLIDERS = ("orbit", "elevation", "distance", "vfov", "defocus_angle", "focus_dist")


@dataclasses.dataclass(frozen=True)
class View:
    """The slider values: ``orbit`` and ``elevation`` in degrees, ``distance`` from ``lookat``,
    ``vfov``, ``defocus_angle`` (degrees) and ``focus_dist``."""

    orbit: float
    elevation: float
    distance: float
    vfov: float
    defocus_angle: float
    focus_dist: float


_initialize = jax.jit(initialize, static_argnames=("image_width", "image_height", "defocus"))


class Viewer:
    """What ``interactive`` shows, without the widgets: ``set`` a view and ``preview`` it (one
    sample per pixel, the accumulation restarted), ``refine`` to add a sample. ``image`` is the
    mean of the passes so far (linear ``[H, W, 3]``), ``spp`` how many, ``fps`` the last
    preview's frames per second."""

    def __init__(self, scene: Scene, *, width: int = 200, max_depth: int = 8, seed: int = 0):
        self.scene = scene.with_camera(image_width=whole_at_least("width", width))
        c = self.scene.camera
        self.orbit = Orbit(c)
        self.start = View(
            orbit=0.0, elevation=self.orbit.elevation, distance=self.orbit.distance,
            vfov=float(c.vfov), defocus_angle=float(c.defocus_angle),
            focus_dist=float(c.focus_dist),
        )  # fmt: skip
        self.view = self.start
        self.max_depth = whole_at_least("max_depth", max_depth)
        self.key = jax.random.key(seed)
        self.lock = threading.Lock()
        self.spp, self.total, self.fps = 0, None, float("nan")
        self._prepared = None

    def set(self, **changes) -> None:
        """Change slider values (see :class:`View`); the next ``preview`` shows them."""
        for name, value in changes.items():
            if name not in SLIDERS:
                raise ValueError(f"{name!r}: not a slider; they are {', '.join(SLIDERS)}")
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name}: expected a finite number, got {value!r}")
        self.view = dataclasses.replace(self.view, **{k: float(v) for k, v in changes.items()})
        self._prepared = None

    def camera(self) -> Camera:
        """The view's camera (float64, lens disk always on: no recompile at defocus 0)."""
        v, c = self.view, self.scene.camera
        with jax.enable_x64(True):  # jitted: op by op, initialize costs more than a frame
            camera = _initialize(
                image_width=c.image_width, image_height=c.image_height, vfov=np.float64(v.vfov),
                lookfrom=self.orbit.lookfrom(v.orbit, v.elevation, v.distance),
                lookat=self.orbit.lookat, vup=self.orbit.vup,
                defocus_angle=np.float64(v.defocus_angle), focus_dist=np.float64(v.focus_dist),
                defocus=True,
            )  # fmt: skip
            return jax.tree.map(lambda x: np.asarray(x, np.float64), camera)

    def _pass(self) -> jax.Array:
        if self._prepared is None:
            self._prepared = prepare(self.scene, self.camera())
        camera, world = self._prepared
        image, _ = per_ray_image(
            camera, world, self.key, jnp.int32(self.spp), jnp.int32(self.max_depth),
            samples_per_pixel=1,
        )
        return image

    def preview(self) -> np.ndarray:
        """Render one sample per pixel of the current view, restarting the accumulation."""
        with self.lock:
            t0 = time.perf_counter()
            self.spp = 0
            self.total = np.asarray(self._pass())
            self.spp = 1
            self.fps = 1.0 / max(time.perf_counter() - t0, 1e-9)
            return self.image

    def refine(self) -> np.ndarray:
        """Add one more sample per pixel (the next sample numbers, so no key is reused)."""
        with self.lock:
            if self.total is None:
                self.total, self.spp = np.asarray(self._pass()), 1
            else:
                self.total = self.total + np.asarray(self._pass())
                self.spp += 1
            return self.image

    @property
    def image(self) -> np.ndarray:
        return self.total / max(self.spp, 1)

    def status(self) -> str:
        return f"preview {self.fps:.1f} fps at {self.scene.camera.image_width} px; {self.spp} spp"


def _shell():
    """The IPython shell this runs in, or None (a script, a test)."""
    try:
        from IPython import get_ipython
    except ImportError:
        return None
    return get_ipython()


class Interactive:
    """The widget ``interactive`` returns: ``sliders`` (by name), ``picture``, ``label``, the
    ``viewer`` behind them, and ``widget`` (what a notebook displays)."""

    def __init__(self, viewer: Viewer, *, max_spp: int, background: bool):
        import ipywidgets as widgets

        self.viewer, self.max_spp = viewer, int(max_spp)
        v, start = viewer.view, viewer.start
        self.sliders = {
            "orbit": widgets.FloatSlider(value=0.0, min=-180.0, max=180.0, step=1.0,
                                         description="orbit"),
            "elevation": widgets.FloatSlider(value=v.elevation, min=-89.0, max=89.0, step=1.0,
                                             description="elevation"),
            "distance": widgets.FloatSlider(value=v.distance, min=0.1 * start.distance,
                                            max=4.0 * start.distance, step=0.01 * start.distance,
                                            description="distance"),
            "vfov": widgets.FloatSlider(value=v.vfov, min=1.0, max=150.0, step=0.5,
                                        description="vfov"),
            "defocus_angle": widgets.FloatSlider(value=v.defocus_angle, min=0.0, max=20.0,
                                                 step=0.1, description="defocus"),
            "focus_dist": widgets.FloatSlider(value=v.focus_dist, min=0.05 * start.focus_dist,
                                              max=4.0 * start.focus_dist,
                                              step=0.01 * start.focus_dist,
                                              description="focus_dist"),
        }  # fmt: skip
        self.picture = widgets.Image(format="png")
        self.label = widgets.Label()
        self.widget = widgets.VBox([self.picture, self.label, *self.sliders.values()])
        self._moved = threading.Event()
        self._cells_idle = threading.Event()  # set while no notebook cell is running
        self._cells_idle.set()
        shell = _shell()
        if shell is not None:  # IPython tells us when a cell starts and ends
            shell.events.register("pre_run_cell", self._cell_starts)
            shell.events.register("post_run_cell", self._cell_ends)
        for name, slider in self.sliders.items():
            slider.observe(functools.partial(self._on_change, name), names="value")
        self.background, self._lock, self._refining = background, threading.Lock(), None
        self.show(viewer.preview())
        self._start_refining()

    def _on_change(self, name, change) -> None:
        self.viewer.set(**{name: change["new"]})
        self._moved.set()
        self.show(self.viewer.preview())
        self._start_refining()

    def show(self, image) -> None:
        self.picture.value = png_bytes(image)
        self.label.value = self.viewer.status()

    def refine(self) -> None:
        """One refining pass, if the picture has fewer than ``max_spp`` samples."""
        if self.viewer.spp < self.max_spp:
            self.show(self.viewer.refine())

    def _cell_starts(self, *_) -> None:
        self._cells_idle.clear()

    def _cell_ends(self, *_) -> None:
        self._cells_idle.set()

    def _refine_while_resting(self) -> None:
        while True:
            with self._lock:
                if self.viewer.spp >= self.max_spp:  # done: the next slider move starts anew
                    self._refining = None
                    return
            self._cells_idle.wait()  # a cell is running: it has the CPU, not the viewer
            if self._moved.wait(0.15):  # a slider moved: let it rest a moment first
                self._moved.clear()
                continue
            if self._cells_idle.is_set():
                self.refine()

    def _start_refining(self) -> None:
        with self._lock:
            if self.background and self._refining is None:
                self._refining = threading.Thread(target=self._refine_while_resting, daemon=True)
                self._refining.start()

    def _repr_mimebundle_(self, **kwargs):
        return self.widget._repr_mimebundle_(**kwargs)


def interactive(
    scene: Scene,
    *,
    width: int = 200,
    max_depth: int = 8,
    max_spp: int = 64,
    seed: int = 0,
    background: bool = True,
) -> Interactive:
    """Sliders that move ``scene``'s camera, and its picture (see the module docstring).
    ``background=False`` refines only when ``refine()`` is called (for tests and scripts)."""
    try:
        import ipywidgets  # noqa: F401
    except ImportError as err:  # pragma: no cover - the notebook extra is in the test extra
        raise ImportError(
            "rt.interactive needs ipywidgets: pip install 'raytrace[notebook]'"
        ) from err
    return Interactive(
        Viewer(scene, width=width, max_depth=max_depth, seed=seed),
        max_spp=max_spp,
        background=background,
    )


def bench(widths=(200, 400), frames: int = 10, scene: Scene | None = None) -> dict[int, float]:
    """Preview frames per second at each width, each frame at a new orbit angle (compiling is
    done first and not counted): ``{width: fps}``."""
    from .scene import builtin_scene

    scene = builtin_scene("lesson_camera") if scene is None else scene
    out = {}
    for width in widths:
        viewer = Viewer(scene, width=width)
        viewer.preview()  # compiles
        t0 = time.perf_counter()
        for k in range(frames):
            viewer.set(orbit=360.0 * (k + 1) / frames)
            viewer.preview()
        out[width] = frames / (time.perf_counter() - t0)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m raytrace.live")
    parser.add_argument("--bench", action="store_true", help="print preview frames per second")
    parser.add_argument("--frames", type=int, default=10)
    args = parser.parse_args(argv)
    if not args.bench:
        parser.print_help()
        return 0
    for width, fps in bench(frames=args.frames).items():
        print(f"lesson_camera, {width} px wide, 1 spp, depth 8: {fps:.1f} frames per second")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["SLIDERS", "Interactive", "View", "Viewer", "bench", "interactive"]
