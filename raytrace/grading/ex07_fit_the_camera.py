"""Exercise 7: fit the camera by gradient descent: a loss, a step, and the loop that fits vfov.

Lesson 08 fits ``vfov`` and ``lookat`` by differentiating a whole render; compiling that takes a
minute, too long for a check. The exercise builds the same loop on a cheaper picture of the
same camera: how large the three balls of the lesson's scene look (``ball_sizes``, the
tangent rule of lesson 05), a smooth function of ``vfov`` whose gradient ``jax.grad`` gives.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, run_seed
from .probe import attempt, fmt, number

EXERCISE = "07-fit-the-camera"

# The lesson's scene: three balls of radius 0.5 in a row, seen from (0, 1, 3).
BALLS = ((-1.1, 0.0, -1.0), (0.0, 0.0, -1.0), (1.1, 0.0, -1.0))
RADIUS = 0.5
LOOKFROM = (0.0, 1.0, 3.0)
TRUE_VFOV, START_VFOV = 30.0, 40.0
STEPS, LEARNING_RATE = 100, 1000.0
VFOV_TOLERANCE = 0.1  # degrees


def ball_sizes(vfov):
    """Each ball's radius on screen, as a fraction of half the image's height: ``[3]``.
    (The same function is given in the notebook; the grader uses this copy.)"""
    centres = jnp.asarray(BALLS) - jnp.asarray(LOOKFROM)
    distance = jnp.linalg.norm(centres, axis=-1)
    return jnp.tan(jnp.arcsin(RADIUS / distance)) / jnp.tan(jnp.deg2rad(vfov) / 2)


def reference_loss(image, target):
    image, target = jnp.asarray(image), jnp.asarray(target)
    return jnp.mean((image - target) ** 2)


def reference_step(params, grads, learning_rate):
    return {name: params[name] - learning_rate * grads[name] for name in params}


# --- image_loss ----------------------------------------------------------------------------------


def _images(seed: int, shape=(6, 8, 3)):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 1, shape).astype(np.float32), rng.uniform(0, 1, shape).astype(np.float32)


def _loss(fn, image, target, where: str) -> float:
    got = number(fn(jnp.asarray(image), jnp.asarray(target)), "image_loss(image, target)")
    want = float(np.mean((np.float64(image) - target) ** 2))
    if not math.isclose(got, want, rel_tol=1e-4, abs_tol=1e-7):
        raise Failure(f"image_loss {where} is {fmt(got)}; {_loss_symptom(got, image, target)}")
    return got


def _loss_symptom(got: float, image, target) -> str:
    diff = np.float64(image) - target
    mean_square = float(np.mean(diff**2))
    if mean_square > 0 and math.isclose(got / mean_square, diff.size, rel_tol=1e-3):
        return f"that is {diff.size} times the mean: it grows with the number of pixels"
    if math.isclose(got, math.sqrt(mean_square), rel_tol=1e-3):
        return "that is the square root of what a mean squared error gives"
    if math.isclose(got, float(np.mean(np.abs(diff))), rel_tol=1e-3):
        return "that is the mean of the differences' sizes, not of their squares"
    if math.isclose(got, -mean_square, rel_tol=1e-3):
        return "it is negative: a loss that descent can lower without end"
    return f"for these images a mean squared error is {fmt(mean_square)}"


def check_loss_number(fn):
    image, target = _images(1)
    _loss(fn, image, target, "of two 8 x 6 images")


def check_loss_zero(fn):
    image, _ = _images(2)
    got = number(fn(jnp.asarray(image), jnp.asarray(image)), "image_loss(image, image)")
    if abs(got) > 1e-7:
        raise Failure(f"image_loss of an image against itself is {fmt(got)}, not 0")


def check_loss_sizes(fn):
    for shape in ((3, 4, 3), (12, 20, 3)):
        image, target = _images(3, shape)
        _loss(fn, image, target, f"of two {shape[1]} x {shape[0]} images")


def check_loss_random(fn):
    rng = np.random.default_rng([71, run_seed()])
    for _ in range(3):
        h, w = (int(n) for n in rng.integers(2, 30, 2))
        image, target = _images(int(rng.integers(2**31)), (h, w, 3))
        _loss(fn, image, target, "of two random images")


def _loss_ratio(fn):
    image, target = _images(1)
    got = attempt(fn, jnp.asarray(image), jnp.asarray(target))
    if got is None:
        return None
    return float(np.asarray(got)) / float(np.mean((np.float64(image) - target) ** 2))


def summed(fn):
    ratio = _loss_ratio(fn)
    return ratio is not None and math.isclose(ratio, 6 * 8 * 3, rel_tol=1e-3)


def rooted(fn):
    image, target = _images(1)
    got = attempt(fn, jnp.asarray(image), jnp.asarray(target))
    want = math.sqrt(float(np.mean((np.float64(image) - target) ** 2)))
    return got is not None and math.isclose(float(np.asarray(got)), want, rel_tol=1e-3)


# --- descent_step ----------------------------------------------------------------------------------


def _params(seed: int):
    rng = np.random.default_rng(seed)
    params = {"vfov": np.float32(rng.uniform(20, 60)), "lookat": rng.normal(size=3).astype(np.float32)}
    grads = {"vfov": np.float32(rng.normal()), "lookat": rng.normal(size=3).astype(np.float32)}
    return params, grads


def _step(fn, params, grads, rate, where: str):
    got = fn({k: jnp.asarray(v) for k, v in params.items()},
             {k: jnp.asarray(v) for k, v in grads.items()}, rate)  # fmt: skip
    if not isinstance(got, dict) or set(got) != set(params):
        names = sorted(got) if isinstance(got, dict) else type(got).__name__
        raise Failure(f"should return a dict with the same names as params {sorted(params)}, "
                      f"got {names}")  # fmt: skip
    for name in params:
        value = np.asarray(got[name], np.float64)
        start, slope = np.float64(params[name]), np.float64(grads[name])
        want = start - rate * slope
        if value.shape != np.shape(want) or not np.allclose(value, want, rtol=1e-5, atol=1e-6):
            moved = value - start
            if np.allclose(moved, rate * slope, rtol=1e-5, atol=1e-6):
                raise Failure(f"{name} {where} moved along its gradient, uphill: the loss grows")
            if np.allclose(moved, 0, atol=1e-9):
                raise Failure(f"{name} {where} did not move")
            if np.allclose(moved, -slope, rtol=1e-5, atol=1e-6) and rate != 1:
                raise Failure(f"{name} {where} moved by its whole gradient: the step size "
                              f"{fmt(rate)} plays no part")  # fmt: skip
            raise Failure(f"{name} {where} went from {fmt(start)} to {fmt(value)}; its gradient "
                          f"was {fmt(slope)} and the step size {fmt(rate)}")  # fmt: skip


def check_step_one(fn):
    params, grads = _params(4)
    _step(fn, {"vfov": params["vfov"]}, {"vfov": grads["vfov"]}, 0.5, "after one step")


def check_step_every_name(fn):
    params, grads = _params(5)
    _step(fn, params, grads, 0.1, "after one step")


def check_step_random(fn):
    rng = np.random.default_rng([72, run_seed()])
    params, grads = _params(int(rng.integers(2**31)))
    _step(fn, params, grads, float(rng.uniform(0.01, 3)), "after one step")


def _moved(fn):
    got = attempt(fn, {"vfov": jnp.float32(30.0)}, {"vfov": jnp.float32(1.0)}, 0.5)
    try:
        return float(np.asarray(got["vfov"])) - 30.0
    except (TypeError, KeyError, ValueError, IndexError):
        return None


def uphill(fn):
    moved = _moved(fn)
    return moved is not None and math.isclose(moved, 0.5, rel_tol=1e-4)


def rate_ignored(fn):
    moved = _moved(fn)
    return moved is not None and math.isclose(moved, -1.0, rel_tol=1e-4)


# --- fit_vfov -------------------------------------------------------------------------------------------


def _fit(fn, truth: float, start: float, steps: int = STEPS, rate: float = LEARNING_RATE):
    target = np.asarray(ball_sizes(truth), np.float32)
    return number(fn(jnp.asarray(target), start, steps, rate), "fit_vfov(...)")


def _expect_fit(fn, truth: float, start: float, where: str):
    got = _fit(fn, truth, start)
    if abs(got - truth) > VFOV_TOLERANCE:
        if abs(got - start) < 1e-6:
            raise Failure(f"{where} the fit returned its start, {fmt(start)} degrees: nothing moved")
        if abs(got - truth) > abs(start - truth):
            raise Failure(f"{where} vfov went from {fmt(start)} to {fmt(got)} degrees, away from "
                          f"the answer: the loss grew")  # fmt: skip
        raise Failure(f"{where} vfov went from {fmt(start)} to {fmt(got)} degrees, still "
                      f"{fmt(abs(got - truth))} degrees from the target's (allowed: "
                      f"{VFOV_TOLERANCE})")  # fmt: skip


def check_fit_lesson(fn):
    _expect_fit(fn, TRUE_VFOV, START_VFOV, f"from {START_VFOV:g} degrees,")


def check_fit_steps(fn):
    got = _fit(fn, TRUE_VFOV, START_VFOV, steps=0)
    if abs(got - START_VFOV) > 1e-4:
        raise Failure(f"with steps=0 the fit should return its start, {START_VFOV:g} degrees; "
                      f"it returned {fmt(got)}")  # fmt: skip
    one = _fit(fn, TRUE_VFOV, START_VFOV, steps=1)
    if not START_VFOV > one > TRUE_VFOV - 5:
        raise Failure(f"one step from {START_VFOV:g} degrees went to {fmt(one)}, not a little "
                      f"way towards the target's {TRUE_VFOV:g}")  # fmt: skip


def check_fit_random(fn):
    rng = np.random.default_rng([73, run_seed()])
    truth = float(rng.uniform(24, 36))
    start = truth + float(rng.choice([-1, 1])) * float(rng.uniform(3, 6))
    _expect_fit(fn, truth, start, "for another camera,")


def fit_goes_uphill(fn):
    got = attempt(_fit, fn, TRUE_VFOV, START_VFOV)
    return got is not None and got > START_VFOV + 1


def steps_ignored(fn):
    one = attempt(_fit, fn, TRUE_VFOV, START_VFOV, 1)
    many = attempt(_fit, fn, TRUE_VFOV, START_VFOV, 50)
    return one is not None and many is not None and abs(one - many) < 1e-6 and one != START_VFOV


FIT_LESSON = f"fits the lesson's vfov from {START_VFOV:g} degrees, within {VFOV_TOLERANCE} degrees"
# The written answers this exercise asks for (its source's "# %% [answer] ID" cells).
ANSWERS = ("why-silhouettes",)

QUESTIONS = (
    Question(
        EXERCISE,
        "image_loss",
        "A loss: how far a picture is from the target",
        (
            Check("one number, the mean squared error of two images", 2, check_loss_number),
            Check("zero for a picture against itself", 1, check_loss_zero),
            Check("the same rule for images of every size", 1, check_loss_sizes),
            Check("random images", 1, check_loss_random, hidden=True),
        ),
        (
            Mistake(
                "summed, not averaged",
                "The loss grows with the number of pixels, so the same fit needs another step "
                "size for every image size: what turns a total into a typical value per pixel?",
                summed,
            ),
            Mistake(
                "square root taken",
                "The loss is the root of the mean squared error. It has the same minimum, but "
                "its gradient is not the one lesson 08's step sizes are tuned for: which "
                "quantity does the name mean squared error describe?",
                rooted,
            ),
        ),
        reference=reference_loss,
        holds_back=("raytrace.fitting.mse",),
    ),
    Question(
        EXERCISE,
        "descent_step",
        "One step of gradient descent",
        (
            Check("one parameter takes one step downhill", 2, check_step_one),
            Check("every parameter in the dict takes its step", 1, check_step_every_name),
            Check("random parameters and step sizes", 1, check_step_random, hidden=True),
        ),
        (
            Mistake(
                "steps uphill",
                "The step moves along the gradient, which points the way the loss grows "
                "fastest: which way must a step go to make the loss smaller?",
                uphill,
            ),
            Mistake(
                "learning rate ignored",
                "Every step is the whole gradient, whatever the step size: where does the "
                "learning rate belong in the update?",
                rate_ignored,
            ),
        ),
        reference=reference_step,
        holds_back=("raytrace.fitting.adam_step",),
    ),
    Question(
        EXERCISE,
        "fit_vfov",
        "Fit the camera's vfov to a target",
        (
            Check(FIT_LESSON, 3, check_fit_lesson),
            Check("takes exactly the steps it is asked for", 1, check_fit_steps),
            Check("another camera, from too wide or too narrow", 2, check_fit_random,
                  hidden=True),
        ),
        (
            Mistake(
                "fit goes uphill",
                "vfov moves away from the target and the loss grows step by step: check the "
                "sign of the update, and what the gradient you take is the gradient of.",
                fit_goes_uphill,
            ),
            Mistake(
                "steps ignored",
                "The fit gives the same vfov whatever number of steps it is asked for: does "
                "the loop run steps times, and does each step start where the last one ended?",
                steps_ignored,
            ),
        ),
        helpers=("image_loss", "descent_step"),
        holds_back=("raytrace.fitting.fit",),
    ),
)
