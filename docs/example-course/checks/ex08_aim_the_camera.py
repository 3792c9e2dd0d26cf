"""Exercise 8, a course's own: aim the camera so a sphere is centred and fills half the picture.

``aim_at_sphere(lookfrom, center, radius)`` returns ``dict(lookat=..., vfov=...)``. The checks
project the sphere through that camera (the book's pinhole, 400 x 225 pixels) and measure two
properties apart: where its centre lands (``lookat``) and how much of the height it fills
(``vfov``, judged as if ``lookat`` were right), so one slip costs one check.
"""

from __future__ import annotations

import math

import numpy as np

from raytrace.camera import camera_basis
from raytrace.grading.core import Check, Failure, Mistake, Question, found_right, run_seed
from raytrace.grading.probe import fmt, number

EXERCISE = "08-aim-the-camera"
ANSWERS = ()  # no written answers
IMAGE_WIDTH, IMAGE_HEIGHT = 400, 225
FILL, TOLERANCE = 0.5, 0.01  # the sphere's share of the picture's height: 49% to 51%
BOOK = ((3.0, 2.0, 4.0), (0.0, 0.0, -1.0), 0.5)  # lookfrom, the sphere's centre, its radius
# A sphere seen from close by, below and to the side: the tangent and the angle part ways there
# (far away they agree to within the tolerance), and lookat's three coordinates all matter.
NEAR = ((0.4, -0.3, 0.2), (-0.4, 0.5, -1.0), 0.9)
CASES = (BOOK, NEAR)


def reference(lookfrom, center, radius):
    """The camera that does it: aimed at the centre; the edge, seen at asin(r / d) from it,
    lands FILL of the way from the middle to the top edge (heights go as the tangent)."""
    distance = math.dist(lookfrom, center)
    half_height = math.tan(math.asin(radius / distance)) / FILL
    return {"lookat": tuple(center), "vfov": 2 * math.degrees(math.atan(half_height))}


def _settings(fn, case):
    got = fn(*case)
    if not isinstance(got, dict) or not {"lookat", "vfov"} <= set(got):
        raise Failure(f"should return dict(lookat=..., vfov=...), got {type(got).__name__}")
    lookat = np.asarray(got["lookat"], np.float64)
    if lookat.shape != (3,):
        raise Failure(f"lookat should be three numbers, got shape {lookat.shape}")
    return lookat, number(got["vfov"], "vfov")


def _where(case) -> str:
    return f"for a sphere of radius {fmt(case[2])} at {fmt(case[1])} seen from {fmt(case[0])}"


def centre_pixel(case, lookat, vfov):
    """Where the sphere's centre lands, in pixels from the picture's upper-left corner."""
    lookfrom, center = np.asarray(case[0], np.float64), np.asarray(case[1], np.float64)
    u, v, w = (np.asarray(a, np.float64) for a in camera_basis(lookfrom, lookat, (0.0, 1.0, 0.0)))
    d = center - lookfrom
    depth = -(d @ w)
    h = math.tan(math.radians(vfov) / 2)
    x = (d @ u) / depth / (h * IMAGE_WIDTH / IMAGE_HEIGHT)
    y = (d @ v) / depth / h
    return IMAGE_WIDTH / 2 * (1 + x), IMAGE_HEIGHT / 2 * (1 - y), depth


def fill(case, vfov) -> float:
    """The sphere's height on the picture, as a share of the picture's, aimed at its centre."""
    distance = math.dist(case[0], case[1])
    return math.tan(math.asin(case[2] / distance)) / math.tan(math.radians(vfov) / 2)


def _expect_centred(fn, case):
    lookat, vfov = _settings(fn, case)
    if not np.all(np.isfinite(lookat)) or np.allclose(lookat, case[0]):
        raise Failure(f"{_where(case)} lookat is {fmt(lookat)}: the camera at {fmt(case[0])} "
                      "looks in no direction")
    x, y, depth = centre_pixel(case, lookat, vfov)
    if not depth > 0:
        raise Failure(f"{_where(case)} the camera looks away from the sphere")
    if math.hypot(x - IMAGE_WIDTH / 2, y - IMAGE_HEIGHT / 2) > 0.5:
        raise Failure(f"{_where(case)} the sphere's centre lands at pixel ({x:.1f}, {y:.1f}); "
                      f"the picture's centre is ({IMAGE_WIDTH / 2:g}, {IMAGE_HEIGHT / 2:g})")


def _expect_fill(fn, case):
    _, vfov = _settings(fn, case)
    if not 0 < vfov < 180:
        raise Failure(f"{_where(case)} vfov is {fmt(vfov)} degrees: a view must be wider than 0 "
                      "and narrower than 180")
    share = fill(case, vfov)
    if not abs(share - FILL) <= TOLERANCE:
        raise Failure(f"{_where(case)} the sphere fills {share:.1%} of the picture's height, "
                      f"outside {FILL - TOLERANCE:.0%} to {FILL + TOLERANCE:.0%}")


def check_returns(fn):
    _settings(fn, BOOK)


def check_centred(fn):
    for case in CASES:
        _expect_centred(fn, case)


def check_fill(fn):
    for case in CASES:
        _expect_fill(fn, case)


def check_random(fn):
    """Fresh spheres: the properties the visible checks found right."""
    centred, filled = found_right(check_centred, check_fill)
    rng = np.random.default_rng([81, run_seed()])
    for _ in range(10):
        center = tuple(float(x) for x in rng.uniform(-3, 3, 3))
        lookfrom = tuple(float(x) for x in np.asarray(center) + rng.uniform(2, 6) * (
            rng.normal(size=3) / np.linalg.norm(rng.normal(size=3))))
        case = (lookfrom, center, float(rng.uniform(0.2, 1.0)))
        if math.dist(lookfrom, center) <= case[2] * 1.5:
            continue
        if centred:
            _expect_centred(fn, case)
        if filled:
            _expect_fill(fn, case)


def vfov_in_radians(fn):
    try:
        return _settings(fn, BOOK)[1] < math.pi
    except Exception:  # noqa: BLE001 - a mistake that cannot be tested did not match
        return False


def angle_not_tangent(fn):
    try:
        vfov = _settings(fn, NEAR)[1]  # near: there the two differ by far more than 1%
    except Exception:  # noqa: BLE001
        return False
    distance = math.dist(NEAR[0], NEAR[1])
    return abs(vfov - 2 * math.degrees(math.asin(NEAR[2] / distance)) / FILL) < 0.01 * vfov


QUESTIONS = (
    Question(
        EXERCISE,
        "aim_at_sphere",
        "Aim the camera: a sphere centred, filling half the picture",
        (
            Check("returns lookat and vfov", 1, check_returns),
            Check("the sphere's centre lands in the middle of the picture (far and near)", 2,
                  check_centred),
            Check("the sphere fills half of the picture's height (far and near)", 2, check_fill),
            Check("10 random spheres", 1, check_random, hidden=True),
        ),
        (
            Mistake(
                "vfov in radians",
                "vfov is in degrees: a vfov of about 1 is a view one degree high.",
                vfov_in_radians,
            ),
            Mistake(
                "the angle scaled, not its tangent",
                "heights on the picture grow as the tangent of the angle from the middle of the "
                "view, not as the angle itself: scaling the angle by 2 is nearly right only for "
                "a far sphere.",
                angle_not_tangent,
            ),
        ),
        reference=reference,
        # Building the library's camera would let a function search for the answer; the
        # exercise asks for it worked out. The grader's sandbox holds it back while it runs.
        holds_back=("raytrace.camera.initialize",),
    ),
)
