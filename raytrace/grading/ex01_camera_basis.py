"""Exercise 1: the camera basis ``camera_basis(lookfrom, lookat, vup) -> (u, v, w)``.

One check per property: each vector's direction, their lengths, and how the frame follows a
``vup`` that is not perpendicular to the view. A slip that turns one vector fails that vector's
check and no other (a swapped cross product that turns ``u`` also turns ``v``, made from it: two
checks). The hidden checks judge, on fresh cameras, the properties the visible checks found
right, so a function that was right only for the shown cameras is caught there.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, found_right, run_seed
from .probe import (
    angle_between,
    attempt,
    close,
    differ_direction,
    fmt,
    parts,
    same_direction,
    unit_vector,
    vec,
)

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


def answer(fn, case, which: str = "uvw"):
    """The student's ``{name: vector}`` for ``case`` as float64 arrays, checked (a Failure when
    malformed) only for the vectors ``which`` names: a NaN in ``u`` is ``u``'s check's business."""
    result = fn(*(jnp.asarray(a, dtype=float) for a in case))
    got = dict(zip("uvw", parts(result, 3, "u, v, w")))
    return {name: vec(got[name], f"{name} {_where(case)}") for name in which}


MEANING = {
    "u": "the camera's right",
    "v": "the picture's up",
    "w": "the direction from lookat back to lookfrom",
}


def _where(case) -> str:
    return f"for lookfrom={fmt(case[0])}, lookat={fmt(case[1])}, vup={fmt(case[2])}"


def _expect_direction(fn, case, which: str, tolerance: float = 1e-4):
    """Each vector of ``which`` points the way it should, within ``tolerance`` radians (its
    length is another check's business)."""
    got, want = answer(fn, case, which), dict(zip("uvw", reference(*case)))
    for name in which:
        if angle_between(got[name], want[name]) > tolerance:
            raise Failure(differ_direction(got[name], want[name], name, MEANING[name], _where(case)))


def _expect_unit(fn, case, which: str = "uvw"):
    got = answer(fn, case, which)
    for name in which:
        length = float(np.linalg.norm(got[name]))
        if not close(length, 1.0):
            raise Failure(f"{name} {_where(case)} is {fmt(length)} long, not a unit vector")


def check_shapes(fn):
    answer(fn, BOOK)


def check_w(fn):
    for case in (DEFAULT, BOOK):
        _expect_direction(fn, case, "w")


def check_u(fn):
    _expect_direction(fn, BOOK, "u")


def check_v(fn):
    _expect_direction(fn, BOOK, "v")


def check_unit(fn):
    for case in (BOOK, TILTED_VUP):
        _expect_unit(fn, case)


def check_tilted_vup(fn):
    """The directions found right for the book's camera, for a tilted vup (a wrong one has its
    own check)."""
    right = "".join(n for n, ok in zip("uvw", found_right(check_u, check_v, check_w)) if ok)
    _expect_direction(fn, TILTED_VUP, right)


def _generalises(fn, cases, rtol: float = 1e-4):
    """The properties the visible checks found right hold on ``cases`` too."""
    *directions, unit = found_right(check_u, check_v, check_w, check_unit)
    right = "".join(name for name, ok in zip("uvw", directions) if ok)
    for case in cases:
        _expect_direction(fn, case, right, tolerance=rtol)
        if unit:
            got = answer(fn, case)
            for name, a in got.items():
                if not close(np.linalg.norm(a), 1.0, rtol):
                    raise Failure(f"{name} {_where(case)} is {fmt(np.linalg.norm(a))} long, "
                                  "not a unit vector")  # fmt: skip


def check_random(fn):
    _generalises(fn, _random_cases(seed=run_seed()))


def check_far(fn):
    rng = np.random.default_rng([1, run_seed()])
    shift = rng.uniform(-3000, 3000, 3)
    far = tuple(tuple(float(x) for x in np.asarray(a) + shift) for a in FAR[:2]) + (FAR[2],)
    _generalises(fn, [far], rtol=1e-3)


# --- the mistakes the hints name ---------------------------------------------------------------


def _components(fn, case):
    got = attempt(answer, fn, case)
    return None if got is None else (tuple(got.values()), reference(*case))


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


# The written answers this exercise asks for (its source's "# %% [answer] ID" cells).
ANSWERS = ("why-v-is-unit",)

QUESTIONS = (
    Question(
        EXERCISE,
        "camera_basis",
        "The camera basis u, v, w",
        (
            Check("returns three 3-vectors (u, v, w)", 1, check_shapes),
            Check("w points from lookat back to lookfrom", 2, check_w),
            Check("u points to the right of the picture", 2, check_u),
            Check("v points up the picture", 2, check_v),
            Check("u, v and w are each one unit long", 1, check_unit),
            Check("the frame follows a vup not perpendicular to the view", 1, check_tilted_vup),
            Check("20 random cameras", 2, check_random, hidden=True),
            Check("a camera far from the origin", 1, check_far, hidden=True),
        ),
        (
            Mistake(
                "w not normalised",
                "w points the right way but is not one unit long: what do you divide a vector by "
                "to make it a unit vector?",
                w_not_normalised,
            ),
            Mistake(
                "w points forward",
                "w points forward, from lookfrom towards lookat. The camera looks down -w, so w "
                "must point backward, from the scene to the camera.",
                w_forward,
            ),
            Mistake(
                "cross product swapped (mirrored)",
                "u points to the camera's left while v points up: the frame is left-handed and "
                "the picture comes out mirrored. u must point to the camera's right; which order "
                "of the cross product of vup and w gives that?",
                cross_swapped_mirror,
            ),
            Mistake(
                "cross product swapped (turned)",
                "u points to the camera's left, and v, made from w and u, then points down: the "
                "picture is turned upside down. u must point to the camera's right; which order "
                "of the cross product of vup and w gives that?",
                cross_swapped_turned,
            ),
            Mistake(
                "v points down",
                "v points down the picture. u, v, w must form a right-handed frame (right, up, "
                "backward); which order of the cross product of w and u gives an up vector?",
                v_down,
            ),
            Mistake(
                "u not normalised",
                "u points to the right but is not one unit long when vup is not perpendicular to "
                "the view: the cross product of two unit vectors is a unit vector only when they "
                "are perpendicular.",
                u_not_normalised,
            ),
        ),
        holds_back=("raytrace.camera.camera_basis", "raytrace.camera.initialize"),
    ),
)
