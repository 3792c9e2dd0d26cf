"""Exercise 1: the camera basis ``camera_basis(lookfrom, lookat, vup) -> (u, v, w)``."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, run_seed
from .probe import attempt, close, differ_vector, fmt, parts, same_direction, unit_vector, vec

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
    return tuple(vec(a, f"{name} {_where(case)}") for a, name in zip((u, v, w), "uvw"))


MEANING = {
    "u": "the camera's right",
    "v": "the picture's up",
    "w": "the direction from lookat back to lookfrom",
}


def _where(case) -> str:
    return f"for lookfrom={fmt(case[0])}, lookat={fmt(case[1])}, vup={fmt(case[2])}"


def _expect(fn, case, which: str, rtol=1e-4):
    got = dict(zip("uvw", answer(fn, case)))
    want = dict(zip("uvw", reference(*case)))
    for name in which:
        if not close(got[name], want[name], rtol):
            raise Failure(differ_vector(got[name], want[name], name, MEANING[name], _where(case)))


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
    frame = {"u": u, "v": v, "w": w}
    for name, a in frame.items():
        if not close(np.linalg.norm(a), 1.0):
            raise Failure(f"{name} is {fmt(np.linalg.norm(a))} long {_where(TILTED_VUP)}")
    for a, b in ("uv", "uw", "vw"):
        cos = float(frame[a] @ frame[b])
        if abs(cos) > 1e-4:
            angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
            raise Failure(
                f"{a} and {b} are {angle:.1f} degrees apart, not perpendicular, {_where(TILTED_VUP)}"
            )
    if not close(np.cross(u, v), w):
        raise Failure(
            f"u, v, w form a left-handed frame (the mirror image of a right-handed one) "
            f"{_where(TILTED_VUP)}: the picture would come out mirrored"
        )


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


# The written answers this exercise asks for (its source's "# %% [answer] ID" cells).
ANSWERS = ("why-v-is-unit",)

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
            Check("u, v, w are orthonormal and right-handed", 1, check_right_handed),
            Check("vup need not be perpendicular to the view direction", 1, check_tilted_vup),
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
