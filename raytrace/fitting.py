"""Fitting a scene to a picture by gradient descent, and the two fits the lessons pose.

``fit`` runs Adam on named floats of :class:`~raytrace.differentiable.SceneParams` until
``render_differentiable``'s image matches a target. Two problems are set once here, so the lesson
("The gradient of a picture") and exercise 07 ("Fit the camera") pose and check the same fit:

* ``albedo_problem``: three matte balls on a grey floor; recover their albedos from a target
  image, starting from grey 0.5, to within ``ALBEDO_TOLERANCE`` (1%, relative, every channel).
* ``camera_problem``: the same balls; recover the camera's ``vfov`` and ``lookat`` from a start
  6 degrees too wide and looking off to the side, to within ``VFOV_TOLERANCE`` degrees and
  ``LOOKAT_TOLERANCE`` scene units. Its renders are ``render_differentiable(...,
  camera_edges=True)``: with the per-sample gradient, which misses the edges, this fit walks
  away. ``lookat`` is only defined up to sliding along the line of sight (any point on it gives
  the same picture), so its depth is held at the target's and the fit moves it in the other two
  directions.

Both targets are rendered with the key the fit uses (common random numbers): the loss is then a
fixed, deterministic function of the parameters, zero exactly at the answer.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .differentiable import SceneParams, render_differentiable, scene_params
from .material import Lambertian
from .scene import CameraSettings, GradientSky, Scene
from .sphere import Sphere
from .validate import whole_at_least


class Adam(NamedTuple):
    """Adam's state (Kingma and Ba): first and second moment estimates, and the step count."""

    m: object  # a pytree like the parameters
    v: object
    count: jax.Array


def adam_step(grads, state: Adam | None, params, learning_rate, b1=0.9, b2=0.999, eps=1e-8):
    """One Adam update of ``params`` by ``grads`` (pytrees alike; ``state`` None to start):
    ``(new_params, new_state)``. ``learning_rate`` is the largest step per parameter."""
    if state is None:
        zeros = jax.tree.map(jnp.zeros_like, params)
        state = Adam(zeros, zeros, jnp.int32(0))
    count = state.count + 1
    m = jax.tree.map(lambda m, g: b1 * m + (1 - b1) * g, state.m, grads)
    v = jax.tree.map(lambda v, g: b2 * v + (1 - b2) * g * g, state.v, grads)
    c1, c2 = 1 - b1**count, 1 - b2**count
    new = jax.tree.map(
        lambda p, m, v, lr: p - lr * (m / c1) / (jnp.sqrt(v / c2) + eps),
        params,
        m,
        v,
        learning_rate,
    )
    return new, Adam(m, v, count)


class Fit(NamedTuple):
    """What ``fit`` found: the fitted ``params``, and the loss before each step ``[steps]``."""

    params: SceneParams
    losses: np.ndarray


def mse(image: jax.Array, target: jax.Array) -> jax.Array:
    """The mean squared difference of two linear images."""
    return jnp.mean((image - target) ** 2)


def fit(
    params: SceneParams,
    target: jax.Array,
    key: jax.Array,
    *,
    learning_rate: dict[str, float],
    steps: int,
    samples_per_pixel: int = 4,
    max_depth: int = 4,
    loss: Callable[[jax.Array, jax.Array], jax.Array] = mse,
    project: Callable[[dict], dict] | None = None,
    camera_edges: bool = False,
    final_rate: float = 0.05,
) -> Fit:
    """Gradient descent (Adam) on the parameters ``learning_rate`` names (dotted names, each
    with its largest step per iteration, in its own units) until ``render_differentiable``'s
    image matches ``target`` under ``loss`` (default ``mse``); every other float stays fixed.

    Every step renders with the same ``key`` (common random numbers: the loss is then a fixed
    function of the parameters, zero where they equal those that rendered ``target`` with that
    key). ``project`` maps ``{name: array}`` back into the valid range after each step (e.g.
    albedos into [0, 1]). ``camera_edges``: render with ``render_differentiable(...,
    camera_edges=True)``, whose camera gradient sees edges. The rates decay geometrically to ``final_rate`` times their
    start by the last step, so the fit settles instead of circling the answer. One step
    compiles once; the rest reuse it.
    """
    names = tuple(learning_rate)
    if not names:
        raise ValueError("learning_rate: name at least one parameter to fit")
    for name in names:
        params.get(name)  # a clear error for a bad name
        rate = learning_rate[name]
        if not (isinstance(rate, (int, float)) and np.isfinite(rate) and rate > 0):
            raise ValueError(f"learning_rate[{name!r}]: must be a number > 0, got {rate!r}")
    whole_at_least("steps", steps)
    step = _fit_step(samples_per_pixel, max_depth, loss, project, camera_edges)
    free = {name: params.get(name) for name in names}
    zeros = jax.tree.map(jnp.zeros_like, free)
    state = Adam(zeros, zeros, jnp.int32(0))
    losses = []
    for n in range(int(steps)):
        scale = final_rate ** (n / max(int(steps) - 1, 1))
        rates = {name: jnp.float32(learning_rate[name] * scale) for name in names}
        value, free, state = step(free, state, params, target, key, rates)
        losses.append(float(value))
    return Fit(params.replace(**free), np.asarray(losses))


@functools.lru_cache(maxsize=16)
def _fit_step(spp, depth, loss, project, camera_edges):
    def objective(free, params, target, key):
        image = render_differentiable(
            params.replace(**free), key, spp, depth, camera_edges=camera_edges
        )
        return loss(image, target)

    @jax.jit
    def step(free, state, params, target, key, rates):
        value, grads = jax.value_and_grad(objective)(free, params, target, key)
        free, state = adam_step(grads, state, free, rates)
        return value, (free if project is None else project(free)), state

    return step


# --- the lessons' two problems ----------------------------------------------------------------

ALBEDO_TOLERANCE = 0.01
"""The albedo fit's bound: the largest relative error over every ball and channel."""
VFOV_TOLERANCE = 0.1
"""The camera fit's bound on ``|vfov - true vfov|``, degrees."""
LOOKAT_TOLERANCE = 0.01
"""The camera fit's bound on ``|lookat - true lookat|``, scene units (the balls are 1 across,
about 4 away: 0.01 is 0.15 degrees of view direction)."""

TRUE_ALBEDOS = ((0.8, 0.3, 0.2), (0.2, 0.7, 0.3), (0.25, 0.35, 0.9))
TRUE_VFOV, TRUE_LOOKAT = 30.0, (0.0, 0.0, -1.0)
START_ALBEDO = 0.5
START_VFOV, START_LOOKAT = 36.0, (0.3, 0.15, -1.0)


class Problem(NamedTuple):
    """A fit to make: ``start`` parameters, the ``target`` image ``[H, W, 3]``, the ``key`` both
    are rendered with, the ``truth`` (``{name: array}``, what the fit should find), and how to
    render (``samples_per_pixel``, ``max_depth``)."""

    start: SceneParams
    target: jax.Array
    key: jax.Array
    truth: dict
    samples_per_pixel: int
    max_depth: int


def balls_scene(image_width: int = 64, albedos=TRUE_ALBEDOS) -> Scene:
    """Three matte balls in a row on a grey floor, under the book's sky, seen from (0, 1, 3)."""
    camera = CameraSettings(
        image_width=image_width, vfov=TRUE_VFOV, lookfrom=(0.0, 1.0, 3.0), lookat=TRUE_LOOKAT
    )
    floor = Sphere((0.0, -100.5, -1.0), 100.0, Lambertian((0.5, 0.5, 0.5)))
    balls = tuple(
        Sphere((x, 0.0, -1.0), 0.5, Lambertian(tuple(a)))
        for x, a in zip((-1.1, 0.0, 1.1), albedos, strict=True)
    )
    return Scene(camera, (floor,) + balls, GradientSky())


def _problem(scene, changes, truth_names, spp, depth, seed, camera_edges) -> Problem:
    whole_at_least("samples_per_pixel", spp)
    whole_at_least("max_depth", depth)
    truth_params = scene_params(scene)
    key = jax.random.key(seed)
    target = jitted_render(camera_edges=camera_edges)(truth_params, key, spp, depth)
    truth = {name: truth_params.get(name) for name in truth_names}
    return Problem(truth_params.replace(**changes), target, key, truth, spp, depth)


@functools.cache
def jitted_render(*, camera_edges: bool = False) -> Callable:
    """``render_differentiable(params, key, spp, max_depth, camera_edges=...)`` jitted, with
    ``spp`` and ``max_depth`` static: compiled once per image size and counts."""
    return jax.jit(
        functools.partial(render_differentiable, camera_edges=camera_edges), static_argnums=(2, 3)
    )


def albedo_problem(
    image_width: int = 64, samples_per_pixel: int = 4, max_depth: int = 4, seed: int = 0
) -> Problem:
    """Recover the three balls' albedos (``"materials.albedo"``, rows 1-3; row 0 is the floor,
    known) from a target image, starting from grey ``START_ALBEDO``."""
    scene = balls_scene(image_width)
    start = np.asarray(scene_params(scene).get("materials.albedo")).copy()
    start[1:] = START_ALBEDO
    return _problem(
        scene, {"materials.albedo": start}, ("materials.albedo",), samples_per_pixel, max_depth,
        seed, False,
    )  # fmt: skip


def camera_problem(
    image_width: int = 64,
    samples_per_pixel: int = 4,
    max_depth: int = 4,
    seed: int = 0,
    *,
    camera_edges: bool = True,
) -> Problem:
    """Recover the camera's ``vfov`` and ``lookat`` from a target image, starting from
    ``START_VFOV`` and ``START_LOOKAT`` (the balls' albedos are known). ``camera_edges``: see
    ``render_differentiable``."""
    changes = {"camera.vfov": START_VFOV, "camera.lookat": START_LOOKAT}
    return _problem(
        balls_scene(image_width), changes, ("camera.vfov", "camera.lookat"), samples_per_pixel,
        max_depth, seed, camera_edges,
    )  # fmt: skip


def fit_albedos(problem: Problem, steps: int = 100, learning_rate: float = 0.03) -> Fit:
    """``fit`` of the balls' albedos (clipped to [0, 1]; the floor's row stays known)."""
    known_floor = problem.start.get("materials.albedo")[0]

    def project(free):
        albedo = jnp.clip(free["materials.albedo"], 0.0, 1.0)
        return {"materials.albedo": albedo.at[0].set(known_floor)}

    return fit(
        problem.start, problem.target, problem.key,
        learning_rate={"materials.albedo": learning_rate}, steps=steps,
        samples_per_pixel=problem.samples_per_pixel, max_depth=problem.max_depth,
        project=_Project(project, "albedo", float(known_floor[0])),
    )  # fmt: skip


class _Project:
    """A hashable projection (``fit`` caches its compiled step by it)."""

    def __init__(self, fn, *key):
        self.fn, self.key = fn, key

    def __call__(self, free):
        return self.fn(free)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Project) and self.key == other.key


def fit_camera(
    problem: Problem,
    steps: int = 100,
    vfov_rate: float = 0.5,
    lookat_rate: float = 0.02,
    *,
    camera_edges: bool = True,
) -> Fit:
    """``fit`` of ``vfov`` (degrees) and ``lookat``, whose depth along z is held at the start's
    (sliding ``lookat`` along the line of sight changes nothing, so it is not asked)."""
    depth = float(problem.start.get("camera.lookat")[2])

    def project(free):
        lookat = free["camera.lookat"].at[2].set(depth)
        return {**free, "camera.lookat": lookat}

    return fit(
        problem.start, problem.target, problem.key,
        learning_rate={"camera.vfov": vfov_rate, "camera.lookat": lookat_rate}, steps=steps,
        samples_per_pixel=problem.samples_per_pixel, max_depth=problem.max_depth,
        project=_Project(project, "camera", depth),
        camera_edges=camera_edges,
    )  # fmt: skip


def albedo_error(params: SceneParams, problem: Problem) -> float:
    """The largest relative error of the balls' fitted albedos (rows 1-3) against the truth."""
    fitted = np.asarray(params.get("materials.albedo"))[1:]
    truth = np.asarray(problem.truth["materials.albedo"])[1:]
    return float(np.max(np.abs(fitted - truth) / truth))


def camera_error(params: SceneParams, problem: Problem) -> tuple[float, float]:
    """``(|vfov error| in degrees, |lookat error| in scene units)``."""
    vfov = abs(float(params.get("camera.vfov")) - float(problem.truth["camera.vfov"]))
    lookat = np.asarray(params.get("camera.lookat")) - np.asarray(problem.truth["camera.lookat"])
    return vfov, float(np.linalg.norm(lookat))


__all__ = [
    "ALBEDO_TOLERANCE",
    "LOOKAT_TOLERANCE",
    "VFOV_TOLERANCE",
    "Adam",
    "Fit",
    "Problem",
    "adam_step",
    "albedo_error",
    "albedo_problem",
    "balls_scene",
    "camera_error",
    "camera_problem",
    "fit",
    "fit_albedos",
    "fit_camera",
    "jitted_render",
    "mse",
]
