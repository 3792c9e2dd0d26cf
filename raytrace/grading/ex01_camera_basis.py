"""Exercise 1: the camera basis ``camera_basis(lookfrom, lookat, vup) -> (u, v, w)``."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, run_seed
from .probe import attempt, close, expect_close, fmt, parts, same_direction, unit_vector, vec

EXERCISE = "01-camera-basis"

DEFAULT = ((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))
BOOK = ((-2.0, 2.0, 1.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))
TILTED_VUP = ((3.0, 3.0, 2.0), (0.0, 0.0, -1.0), (0.25, 1.0, -0.5))
FAR = ((1000.5, 2000.25, -3000.0), (1002.5, 1999.25, -3002.0), (0.0, 1.0, 0.0))


def _random_cases(count: int = 20, seed: int = 2024):
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < count:
        lookfrom, lookat, vup = rng.uniform(-5, 5, 3), rng.uniform(-5, 5, 3), rng.normal(size=3)
        view = lookat - lookfrom
        if np.linalg.norm(np.cross(vup, view)) > 0.3 * np.linalg.norm(vup) * np.linalg.norm(view):
            cases.append(tuple(tuple(float(x) for x in a) for a in (lookfrom, lookat, vup)))
    return cases


def reference(lookfrom, lookat, vup):
    """The book's basis in float64."""
    lookfrom, lookat, vup = (np.asarray(a, np.float64) for a in (lookfrom, lookat, vup))
    w = unit_vector(lookfrom - lookat)
    u = unit_vector(np.cross(vup, w))
    return u, np.cross(w, u), w


def answer(fn, case):
    """The student's ``(u, v, w)`` for ``case`` as float64 arrays (a Failure when malformed)."""
    result = fn(*(jnp.asarray(a, dtype=float) for a in case))
    u, v, w = parts(result, 3, "u, v, w")
    return vec(u, "u"), vec(v, "v"), vec(w, "w")


def _expect(fn, case, which: str, rtol=1e-4):
    got = dict(zip("uvw", answer(fn, case)))
    want = dict(zip("uvw", reference(*case)))
    for name in which:
        expect_close(got[name], want[name], f"{name} for lookfrom={case[0]}, lookat={case[1]}")


def check_shapes(fn):
    answer(fn, BOOK)


def check_w(fn):
    for case in (DEFAULT, BOOK):
        _expect(fn, case, "w")


def check_u(fn):
    _expect(fn, BOOK, "u")


def check_v(fn):
    _expect(fn, BOOK, "v")


def check_right_handed(fn):
    u, v, w = answer(fn, TILTED_VUP)
    gram = np.array([[a @ b for b in (u, v, w)] for a in (u, v, w)])
    if not close(gram, np.eye(3)):
        raise Failure(
            f"u, v, w should be unit length and perpendicular; their dot products {fmt(gram)}"
        )
    if not close(np.cross(u, v), w):
        raise Failure("cross(u, v) should equal w (a right-handed frame)")


def check_tilted_vup(fn):
    _expect(fn, TILTED_VUP, "uvw")


def check_random(fn):
    for case in _random_cases(seed=run_seed()):
        _expect(fn, case, "uvw")


def check_far(fn):
    rng = np.random.default_rng([1, run_seed()])
    shift = rng.uniform(-3000, 3000, 3)
    far = tuple(tuple(float(x) for x in np.asarray(a) + shift) for a in FAR[:2]) + (FAR[2],)
    _expect(fn, far, "uvw", rtol=1e-3)


# --- the mistakes the hints name ---------------------------------------------------------------


def _components(fn, case):
    got = attempt(answer, fn, case)
    return None if got is None else (got, reference(*case))


def w_not_normalised(fn):
    c = _components(fn, BOOK)
    return (
        c is not None
        and same_direction(c[0][2], c[1][2])
        and not close(np.linalg.norm(c[0][2]), 1.0)
    )


def w_forward(fn):
    c = _components(fn, BOOK)
    return c is not None and same_direction(c[0][2], -c[1][2])


def _u_flipped(fn):
    c = _components(fn, BOOK)
    if c is None or not same_direction(c[0][0], -c[1][0]) or same_direction(c[0][2], -c[1][2]):
        return None
    return c


def cross_swapped_mirror(fn):
    c = _u_flipped(fn)
    return c is not None and same_direction(c[0][1], c[1][1])


def cross_swapped_turned(fn):
    c = _u_flipped(fn)
    return c is not None and same_direction(c[0][1], -c[1][1])


def v_down(fn):
    c = _components(fn, BOOK)
    return c is not None and close(c[0][0], c[1][0]) and same_direction(c[0][1], -c[1][1])


def u_not_normalised(fn):
    c = _components(fn, TILTED_VUP)
    return (
        c is not None
        and same_direction(c[0][0], c[1][0])
        and not close(np.linalg.norm(c[0][0]), 1.0)
    )


QUESTIONS = (
    Question(
        EXERCISE,
        "camera_basis",
        "The camera basis u, v, w",
        (
            Check("returns three 3-vectors (u, v, w)", 1, check_shapes),
            Check("w is a unit vector pointing from lookat back to lookfrom", 2, check_w),
            Check("u is a unit vector pointing to the right of the image", 2, check_u),
            Check("v is a unit vector pointing up the image", 2, check_v),
            Check(
                "u, v, w are orthonormal and right-handed (cross(u, v) = w)", 1, check_right_handed
            ),
            Check("vup need not be perpendicular to the view direction", 1, check_tilted_vup),
            Check("20 random cameras", 2, check_random, hidden=True),
            Check("a camera far from the origin", 1, check_far, hidden=True),
        ),
        (
            Mistake(
                "w not normalised",
                "w is not a unit vector: divide lookfrom - lookat by its length, "
                "w = unit(lookfrom - lookat).",
                w_not_normalised,
            ),
            Mistake(
                "w points forward",
                "w points forward, from lookfrom to lookat. The book's w points backward, "
                "w = unit(lookfrom - lookat), and the camera looks down -w.",
                w_forward,
            ),
            Mistake(
                "cross product swapped (mirrored)",
                "u points left: cross(w, vup) instead of cross(vup, w), with v still up, mirrors "
                "the image left to right (a left-handed frame). Use u = unit(cross(vup, w)) and "
                "v = cross(w, u).",
                cross_swapped_mirror,
            ),
            Mistake(
                "cross product swapped (turned)",
                "u points left and v down: cross(w, vup) instead of cross(vup, w) flips u, and "
                "v = cross(w, u) then flips too, turning the picture upside down. Use "
                "u = unit(cross(vup, w)).",
                cross_swapped_turned,
            ),
            Mistake(
                "v points down",
                "v points down: the order of a cross product matters, use v = cross(w, u).",
                v_down,
            ),
            Mistake(
                "u not normalised",
                "u is not a unit vector when vup is not perpendicular to the view direction: "
                "normalise it, u = unit(cross(vup, w)).",
                u_not_normalised,
            ),
        ),
    ),
)
