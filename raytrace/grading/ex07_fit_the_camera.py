"""Exercise 7: fit the camera by gradient descent: a loss, a step, and the loop that fits vfov.

Lesson 08 fits ``vfov`` and ``lookat`` by differentiating a whole render; compiling that takes a
minute, too long for a check. The exercise builds the same loop on a cheaper picture of the
same camera: how large the three balls of the lesson's scene look (``ball_sizes``, the
tangent rule of lesson 05), a smooth function of ``vfov`` whose gradient ``jax.grad`` gives.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, found_right, run_seed
from .probe import attempt, fmt, kind, number

EXERCISE = "07-fit-the-camera"

# The lesson's scene: three balls of radius 0.5 in a row, seen from (0, 1, 3).
BALLS = ((-1.1, 0.0, -1.0), (0.0, 0.0, -1.0), (1.1, 0.0, -1.0))
RADIUS = 0.5
LOOKFROM = (0.0, 1.0, 3.0)
TRUE_VFOV, START_VFOV = 30.0, 36.0  # lesson 08's fit: the target's vfov, 6 degrees wider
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


_gradient = jax.jit(jax.grad(lambda vfov, target: reference_loss(ball_sizes(vfov), target)))


def reference_fit(target, start_vfov, steps, learning_rate):
    """The exercise's fit (lesson 08's loop on the balls' sizes), for the pictures."""
    vfov = jnp.asarray(start_vfov, jnp.float32)
    for _ in range(int(steps)):
        vfov = vfov - learning_rate * _gradient(vfov, jnp.asarray(target))
    return vfov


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


def _one_number(fn, image, target, name="image_loss(image, target)") -> float:
    return number(fn(jnp.asarray(image), jnp.asarray(target)), name)


def check_loss_number(fn):
    image, target = _images(1)
    _one_number(fn, image, target)


def check_loss_value(fn):
    image, target = _images(1)
    _loss(fn, image, target, "of two 8 x 6 images")


def check_loss_zero(fn):
    image, _ = _images(2)
    got = _one_number(fn, image, image, "image_loss(image, image)")
    if abs(got) > 1e-7:
        raise Failure(f"image_loss of an image against itself is {fmt(got)}, not 0")


def check_loss_sizes(fn):
    """The same kind of number for a picture of any size: a picture and the same picture tiled
    4 x 4 times have the same loss (whatever rule the loss follows: that is the value's check)."""
    image, target = _images(3, (3, 4, 3))
    small = _one_number(fn, image, target)
    tiled = _one_number(fn, np.tile(image, (4, 4, 1)), np.tile(target, (4, 4, 1)))
    if not math.isclose(tiled, small, rel_tol=1e-4, abs_tol=1e-7):
        raise Failure(f"image_loss of a 4 x 3 picture is {fmt(small)}, and of the same picture "
                      f"tiled 4 x 4 times {fmt(tiled)}: {fmt(tiled / small) if small else 'a'} "
                      "times as much for the same difference per pixel")  # fmt: skip


def check_loss_random(fn):
    """On fresh images, the properties the visible checks found right."""
    one, valued, zero, sized = found_right(check_loss_number, check_loss_value, check_loss_zero,
                                           check_loss_sizes)  # fmt: skip
    rng = np.random.default_rng([71, run_seed()])
    for _ in range(3):
        h, w = (int(n) for n in rng.integers(2, 30, 2))
        image, target = _images(int(rng.integers(2**31)), (h, w, 3))
        if one:
            _one_number(fn, image, target)
        if zero:
            got = _one_number(fn, image, image, "image_loss(image, image)")
            if abs(got) > 1e-7:
                raise Failure(f"image_loss of a random {w} x {h} image against itself is "
                              f"{fmt(got)}, not 0")  # fmt: skip
        if valued:
            _loss(fn, image, target, f"of two random {w} x {h} images")
        if sized:
            small = _one_number(fn, image, target)
            tiled = _one_number(fn, np.tile(image, (2, 3, 1)), np.tile(target, (2, 3, 1)))
            if not math.isclose(tiled, small, rel_tol=1e-4, abs_tol=1e-7):
                raise Failure(f"image_loss of a random {w} x {h} picture tiled 3 x 2 times is "
                              f"{fmt(tiled / small) if small else 'not'} times its loss alone")  # fmt: skip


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
    # Gradients away from zero: a step far below float32's spacing at the parameter would not
    # move it at all, however right the update.
    def slope(*shape):
        return (rng.choice([-1.0, 1.0], shape) * rng.uniform(0.2, 2.0, shape)).astype(np.float32)

    grads = {"vfov": slope(), "lookat": slope(3)}
    return params, grads


def _step(fn, params, grads, rate):
    """The student's new parameters, as float64 arrays by name (a Failure unless a dict with
    the same names: the dict's check)."""
    got = fn({k: jnp.asarray(v) for k, v in params.items()},
             {k: jnp.asarray(v) for k, v in grads.items()}, rate)  # fmt: skip
    if not isinstance(got, dict) or set(got) != set(params):
        names = sorted(got) if isinstance(got, dict) else kind(got)
        raise Failure(f"should return a dict with the same names as params {sorted(params)}, "
                      f"got {names}")  # fmt: skip
    return {name: np.asarray(got[name], np.float64) for name in params}


def _moves(fn, params, grads, rate):
    """``{name: (moved, step, slack)}``: how far each parameter moved, the gradient times the
    rate, and how far float32 rounding alone may move the result (the parameters are float32:
    ``vfov - rate * grad`` near 60 degrees is rounded to about 4e-6, which is a relative error
    of 1e-3 on a step of 0.004, so a fixed relative tolerance would fail a right answer)."""
    got = _step(fn, params, grads, rate)
    out = {}
    eps = float(np.finfo(np.float32).eps)
    for name in params:
        start, slope = np.float64(params[name]), np.float64(grads[name])
        if got[name].shape != np.shape(start):
            raise Failure(f"{name} came back with shape {got[name].shape}, where it was "
                          f"{np.shape(start)}")  # fmt: skip
        step = rate * slope
        # Rounding the product and the difference, each to half a float32 step, with room.
        slack = 2 * eps * (np.abs(start) + 2 * np.abs(step)) + 1e-9
        out[name] = (got[name] - start, step, slack)
    return out


def _expect_downhill(moves, where):
    for name, (moved, step, slack) in moves.items():
        if np.allclose(moved, 0, atol=1e-9):
            raise Failure(f"{name} {where} did not move")
        if float(np.sum(moved * step)) > 0:
            raise Failure(f"{name} {where} moved along its gradient, uphill: the loss grows")
        # The direction of the step, within what rounding can turn it.
        turn = 2 * float(np.linalg.norm(slack)) / float(np.linalg.norm(moved))
        if not np.allclose(moved / np.linalg.norm(moved), -step / np.linalg.norm(step),
                           atol=1e-5 + turn):  # fmt: skip
            raise Failure(f"{name} {where} did not move straight against its gradient")


def _expect_size(moves, rate, where):
    for name, (moved, step, slack) in moves.items():
        size, want = float(np.linalg.norm(moved)), float(np.linalg.norm(step))
        if want == 0 or size == 0:
            continue  # nothing moved: the downhill check says so
        room = 1e-6 + float(np.linalg.norm(slack))
        if not math.isclose(size, want, rel_tol=1e-5, abs_tol=room):
            rule = (f": the step size {fmt(rate)} plays no part"
                    if math.isclose(size, want / rate, rel_tol=1e-5, abs_tol=room) and rate != 1
                    else "")  # fmt: skip
            raise Failure(f"{name} {where} moved {fmt(size)}, where its gradient was "
                          f"{fmt(want / rate)} long and the step size {fmt(rate)}{rule}")  # fmt: skip


def check_step_dict(fn):
    params, grads = _params(5)
    _step(fn, params, grads, 0.1)


def check_step_downhill(fn):
    params, grads = _params(4)
    _expect_downhill(_moves(fn, {"vfov": params["vfov"]}, {"vfov": grads["vfov"]}, 0.5),
                     "after one step")  # fmt: skip


def check_step_size(fn):
    params, grads = _params(4)
    _expect_size(_moves(fn, {"vfov": params["vfov"]}, {"vfov": grads["vfov"]}, 0.5), 0.5,
                 "after one step")  # fmt: skip


def check_step_every_name(fn):
    """Every parameter of the dict takes the step the first one takes (whatever that step is:
    its direction and size are the checks above's)."""
    params, grads = _params(5)
    moves = _moves(fn, params, grads, 0.1)
    ratios = {name: np.asarray(m) / np.asarray(s) for name, (m, s, _) in moves.items()}
    first = float(np.ravel(ratios["vfov"])[0])
    for name, ratio in ratios.items():
        _, step, slack = moves[name]
        if not np.allclose(ratio, first, rtol=1e-4, atol=1e-6 + np.max(slack / np.abs(step))):
            raise Failure(f"{name} did not take the same step as vfov: each parameter should "
                          "move by its own gradient, the same way")  # fmt: skip


def check_step_random(fn):
    """On fresh parameters, the properties the visible checks found right."""
    candidates = (check_step_downhill, check_step_size, check_step_every_name)
    judged = [c for c, ok in zip(candidates, found_right(*candidates)) if ok]
    rng = np.random.default_rng([72, run_seed()])
    params, grads = _params(int(rng.integers(2**31)))
    rate = float(rng.uniform(0.01, 3))
    moves = _moves(fn, params, grads, rate)
    where = f"after one step of size {fmt(rate)}"
    if check_step_downhill in judged:
        _expect_downhill(moves, where)
    if check_step_size in judged:
        _expect_size(moves, rate, where)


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


def _expect_steps(fn, truth: float, start: float, where: str = ""):
    at = f"{where} " if where else ""
    got = _fit(fn, truth, start, steps=0)
    if abs(got - start) > 1e-4:
        raise Failure(f"{at}with steps=0 the fit should return its start, {fmt(start)} "
                      f"degrees; it returned {fmt(got)}")  # fmt: skip
    three = _fit(fn, truth, start, steps=3)
    then_two = _fit(fn, truth, three, steps=2)
    five = _fit(fn, truth, start, steps=5)
    if math.isclose(three, five, rel_tol=1e-6, abs_tol=1e-6):
        raise Failure(f"{at}3 steps and 5 steps from {fmt(start)} degrees both end at "
                      f"{fmt(five)}: the number of steps asked for makes no difference")  # fmt: skip
    if not math.isclose(then_two, five, rel_tol=1e-4, abs_tol=1e-4):
        raise Failure(f"{at}3 steps from {fmt(start)} degrees and then 2 more end at "
                      f"{fmt(then_two)}, 5 steps at {fmt(five)}: the fit does not take the "
                      "steps it is asked for")  # fmt: skip


def check_fit_steps(fn):
    """The loop takes exactly the steps asked for: none for steps=0, and 3 steps and then 2 more
    end where 5 steps end (whichever way each step goes: that is the next check's)."""
    _expect_steps(fn, TRUE_VFOV, START_VFOV)


def _expect_downhill_fit(fn, truth: float, start: float, where: str = ""):
    at = f"{where} " if where else ""
    one = _fit(fn, truth, start, steps=1)
    # Towards the target: from a narrow start the lesson's step size carries a right first
    # step past the target, sometimes farther than it started (from 18.3 degrees to 33.4, for
    # a target of 24.1; the fit still converges), so only the direction is the step's own.
    if not (one - start) * (truth - start) > 0:
        raise Failure(f"{at}one step from {fmt(start)} degrees went to {fmt(one)}, away from "
                      f"the target's {fmt(round(truth, 2))}")  # fmt: skip


def check_fit_downhill(fn):
    _expect_downhill_fit(fn, TRUE_VFOV, START_VFOV)


def check_fit_random(fn):
    """Another camera, fitted: judged when the lesson's fit is right (the visible checks say
    what is wrong otherwise)."""
    fitted, stepped, downhill = found_right(check_fit_lesson, check_fit_steps, check_fit_downhill)
    rng = np.random.default_rng([73, run_seed()])
    truth = float(rng.uniform(24, 36))
    start = truth + float(rng.choice([-1, 1])) * float(rng.uniform(3, 6))
    where = f"for another camera (from {fmt(round(start, 2))} degrees),"
    if fitted:
        _expect_fit(fn, truth, start, where)
    if stepped:
        _expect_steps(fn, truth, start, where)
    if downhill:
        _expect_downhill_fit(fn, truth, start, where)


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
            Check("returns one number", 1, check_loss_number),
            Check("the mean squared error of two images", 1, check_loss_value),
            Check("zero for a picture against itself", 1, check_loss_zero),
            Check("the same number for a picture tiled many times", 1, check_loss_sizes),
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
            Check("returns a dict with the same names as params", 1, check_step_dict),
            Check("a parameter moves against its gradient, downhill", 1, check_step_downhill),
            Check("it moves by the step size times its gradient", 1, check_step_size),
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
            Check(FIT_LESSON, 2, check_fit_lesson),
            Check("takes exactly the steps it is asked for", 1, check_fit_steps),
            Check("one step moves vfov towards the target", 1, check_fit_downhill),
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
