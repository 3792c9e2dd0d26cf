"""Exercise 2: the image height and the viewport's size from ``vfov``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .core import Check, Failure, Mistake, Question, run_seed
from .probe import attempt, close, differ_number, fmt, number, parts

EXERCISE = "02-field-of-view"


def reference_height(image_width, aspect_ratio) -> int:
    return max(1, int(image_width / aspect_ratio))


def reference_viewport(vfov, focus_dist, image_width, aspect_ratio):
    height = 2 * math.tan(math.radians(vfov) / 2) * focus_dist
    return height * image_width / reference_height(image_width, aspect_ratio), height


# --- image_height_for ---------------------------------------------------------------------------


def _height(fn, image_width, aspect_ratio):
    got = fn(image_width, aspect_ratio)
    where = f"for image_width={image_width}, aspect_ratio={fmt(aspect_ratio)}"
    if isinstance(got, bool) or not isinstance(got, (int, np.integer)):
        raise Failure(f"should return a whole number (an int), got {fmt(got)} {where}")
    want = reference_height(image_width, aspect_ratio)
    if got != want:
        rows = image_width / aspect_ratio
        if got < 1:
            raise Failure(f"the image is {got} pixels high {where}: it has no rows at all")
        if abs(got - rows) < 1 and got > rows:
            raise Failure(
                f"{got} rows {where}, where only {fmt(rows)} rows fit: a part row was counted"
            )
        raise Failure(f"{got} rows {where}: that makes the aspect ratio {fmt(image_width / got)}")


def check_height_book(fn):
    _height(fn, 400, 16 / 9)


def check_height_rounds_down(fn):
    _height(fn, 300, 16 / 9)  # 168.75 pixels: the book keeps 168
    _height(fn, 100, 16 / 9)


def check_height_at_least_one(fn):
    _height(fn, 1, 2.0)
    _height(fn, 10, 100.0)


def check_height_random(fn):
    rng = np.random.default_rng([11, run_seed()])
    for _ in range(30):
        _height(fn, int(rng.integers(1, 2000)), float(rng.uniform(0.2, 5.0)))


def height_rounded(fn):
    return attempt(fn, 300, 16 / 9) == 169


def height_not_clamped(fn):
    return attempt(fn, 10, 100.0) == 0


# --- viewport_size --------------------------------------------------------------------------------


def _viewport(fn, vfov, focus_dist, image_width, aspect_ratio):
    width, height = parts(fn(vfov, focus_dist, image_width, aspect_ratio), 2, "width, height")
    return number(width, "viewport_width"), number(height, "viewport_height")


def _expect(fn, vfov, focus_dist, image_width, aspect_ratio, which="wh"):
    got = dict(zip("wh", _viewport(fn, vfov, focus_dist, image_width, aspect_ratio)))
    want = dict(zip("wh", reference_viewport(vfov, focus_dist, image_width, aspect_ratio)))
    names = {"w": "viewport_width", "h": "viewport_height"}
    where = (
        f"for vfov={fmt(vfov)}, focus_dist={fmt(focus_dist)}, image_width={image_width}, "
        f"aspect_ratio={fmt(aspect_ratio)}"
    )
    if "w" in which and "h" in which and close(got["h"], want["h"]) and got["h"] != 0:
        ratio, real = got["w"] / got["h"], want["w"] / want["h"]
        if not close(ratio, real):
            raise Failure(
                f"the viewport's width over its height is {fmt(ratio)} {where}, but the image "
                f"of whole pixels is {image_width} by {reference_height(image_width, aspect_ratio)}"
            )
    for k in which:
        if not close(got[k], want[k]):
            raise Failure(differ_number(got[k], want[k], names[k], where))


def check_viewport_shape(fn):
    _viewport(fn, 90.0, 1.0, 400, 16 / 9)


def check_viewport_90(fn):
    _expect(fn, 90.0, 1.0, 400, 16 / 9, "h")


def check_viewport_20(fn):
    _expect(fn, 20.0, 10.0, 400, 16 / 9, "h")


def check_real_ratio(fn):
    _expect(fn, 90.0, 1.0, 100, 16 / 9)  # 100 x 56 pixels: the ratio is 1.786, not 1.778
    _expect(fn, 40.0, 2.0, 30, 4 / 3)


def check_focus_dist(fn):
    _expect(fn, 60.0, 0.5, 200, 1.5)
    _expect(fn, 60.0, 7.0, 200, 1.5)


def check_viewport_random(fn):
    rng = np.random.default_rng([12, run_seed()])
    for _ in range(20):
        _expect(
            fn, float(rng.uniform(1, 170)), float(rng.uniform(0.1, 20)),
            int(rng.integers(1, 1000)), float(rng.uniform(0.3, 4)),
        )  # fmt: skip


def _height_is(fn, vfov, focus_dist, value):
    got = attempt(_viewport, fn, vfov, focus_dist, 400, 16 / 9)
    return got is not None and close(got[1], value)


def degrees_as_radians(fn):
    return _height_is(fn, 20.0, 10.0, 2 * math.tan(20.0 / 2) * 10.0) or _height_is(
        fn, 20.0, 10.0, 2 * math.tan(20.0) * 10.0
    )


def full_angle(fn):
    return _height_is(fn, 20.0, 10.0, 2 * math.tan(math.radians(20.0)) * 10.0)


def missing_two(fn):
    return _height_is(fn, 20.0, 10.0, math.tan(math.radians(10.0)) * 10.0)


def ignores_focus_dist(fn):
    return _height_is(fn, 20.0, 10.0, 2 * math.tan(math.radians(10.0)))


def requested_ratio(fn):
    got = attempt(_viewport, fn, 90.0, 1.0, 100, 16 / 9)
    return got is not None and got[1] != 0 and close(got[0] / got[1], 16 / 9)


QUESTIONS = (
    Question(
        EXERCISE,
        "image_height_for",
        "The image height from its width and aspect ratio",
        (
            Check("400 pixels wide at 16:9 is 225 high", 1, check_height_book),
            Check("the height rounds down to whole rows", 1, check_height_rounds_down),
            Check("the height is at least 1", 1, check_height_at_least_one),
            Check("30 random sizes", 1, check_height_random, hidden=True),
        ),
        (
            Mistake(
                "rounded to nearest",
                "the height was rounded to the nearest whole number: 300 pixels at 16:9 make "
                "168.75 rows, and only 168 whole rows fit. Which conversion keeps the whole part?",
                height_rounded,
            ),
            Mistake(
                "height not clamped",
                "a very wide aspect ratio gave an image 0 pixels high; an image needs at least "
                "one row.",
                height_not_clamped,
            ),
        ),
        holds_back=("raytrace.validate.image_height_for",),
    ),
    Question(
        EXERCISE,
        "viewport_size",
        "The viewport's size from vfov",
        (
            Check("returns two numbers (viewport_width, viewport_height)", 1, check_viewport_shape),
            Check("a vfov of 90 degrees at focus_dist 1", 2, check_viewport_90),
            Check("vfov 20 at focus_dist 10", 2, check_viewport_20),
            Check("the width uses the real image ratio", 2, check_real_ratio),
            Check("the viewport grows with focus_dist", 1, check_focus_dist),
            Check("20 random cameras", 2, check_viewport_random, hidden=True),
        ),
        (
            Mistake(
                "degrees used as radians",
                "vfov is in degrees, but the tangent takes its angle in radians: convert the "
                "angle first.",
                degrees_as_radians,
            ),
            Mistake(
                "tan(theta) instead of tan(theta/2)",
                "vfov is the whole angle from the bottom of the view to the top. The right "
                "triangle from the camera to the top edge of the viewport has only half of it.",
                full_angle,
            ),
            Mistake(
                "half the viewport",
                "the viewport is half as high as it should be: the tangent of the half-angle "
                "reaches from the view's centre to its top edge, half of the viewport.",
                missing_two,
            ),
            Mistake(
                "focus_dist ignored",
                "the viewport does not grow with focus_dist: it sits focus_dist in front of the "
                "camera, and the same angle spans more there than at distance 1.",
                ignores_focus_dist,
            ),
            Mistake(
                "requested aspect ratio",
                "the width uses the requested aspect_ratio; once the height is rounded down to "
                "whole pixels the image's real ratio differs, and the viewport must match the "
                "image.",
                requested_ratio,
            ),
        ),
        holds_back=("raytrace.camera.initialize",),
    ),
)


# viewport_size calls image_height_for: it is graded with a correct one (one mistake, one question).
QUESTIONS = (
    dataclasses.replace(QUESTIONS[0], reference=reference_height),
    dataclasses.replace(QUESTIONS[1], helpers=("image_height_for",)),
)
