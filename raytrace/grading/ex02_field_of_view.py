"""Exercise 2: the image height and the viewport's size from ``vfov``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .core import Check, Failure, Mistake, NotJudged, Question, found_right, passed, run_seed
from .probe import attempt, close, differ_number, fmt, kind, number, parts

EXERCISE = "02-field-of-view"


def reference_height(image_width, aspect_ratio) -> int:
    return max(1, int(image_width / aspect_ratio))


def reference_viewport(vfov, focus_dist, image_width, aspect_ratio):
    height = 2 * math.tan(math.radians(vfov) / 2) * focus_dist
    return height * image_width / reference_height(image_width, aspect_ratio), height


# --- image_height_for ---------------------------------------------------------------------------
# One check per property: the type (an int), the size (the width over the ratio), rounding down,
# at least one row. A height of the right size returned as a float is judged on its value and
# charged once, by the type's check.


def _where_height(image_width, aspect_ratio) -> str:
    return f"for image_width={image_width}, aspect_ratio={fmt(aspect_ratio)}"


def _height_value(got, where: str) -> float:
    """The student's height as a number (whatever its type: the type has its own check)."""
    if isinstance(got, bool) or not isinstance(got, (int, float, np.integer, np.floating)):
        try:
            value = np.asarray(got, np.float64)
        except (TypeError, ValueError):
            value = None
        if value is None or value.shape != ():
            raise Failure(f"should return one number of pixels {where}, got {kind(got)}")
        return float(value)
    return float(got)


def _height(fn, image_width, aspect_ratio):
    _expect_height_value(fn(image_width, aspect_ratio), image_width, aspect_ratio)


def _expect_height_value(got, image_width, aspect_ratio):
    where = _where_height(image_width, aspect_ratio)
    got = _height_value(got, where)
    want = reference_height(image_width, aspect_ratio)
    if got == want:
        return
    rows = image_width / aspect_ratio
    shown = fmt(got) if got.is_integer() else repr(got)
    if got < 1:
        raise Failure(f"the image is {shown} pixels high {where}: it has no rows at all")
    if not got.is_integer():
        raise Failure(f"{shown} rows {where}: a part of a row is not a pixel")
    if abs(got - rows) < 1 and got > rows:
        raise Failure(f"{shown} rows {where}, where only {fmt(rows)} rows fit: a part row was "
                      "counted")  # fmt: skip
    raise Failure(f"{shown} rows {where}: that makes the aspect ratio {fmt(image_width / got)}")


def _expect_int(got, size) -> None:
    if isinstance(got, bool) or not isinstance(got, (int, np.integer)):
        raise Failure(f"{_where_height(*size)} it returned {kind(got)}: a height in pixels "
                      "should be an int")  # fmt: skip


def check_height_type(fn):
    for size in ((400, 16 / 9), (300, 16 / 9)):
        _expect_int(fn(*size), size)


def check_height_book(fn):
    _height(fn, 400, 16 / 9)


def check_height_rounds_down(fn):
    _height(fn, 300, 16 / 9)  # 168.75 pixels: the book keeps 168
    _height(fn, 100, 16 / 9)


def check_height_at_least_one(fn):
    _height(fn, 1, 2.0)
    _height(fn, 10, 100.0)


def check_height_random(fn):
    """On fresh sizes, the properties the visible checks found right."""
    typed, sized, rounded, clamped = found_right(check_height_type, check_height_book,
                                                 check_height_rounds_down,
                                                 check_height_at_least_one)  # fmt: skip
    rng = np.random.default_rng([11, run_seed()])
    for n in range(30):
        # A third of the sizes leave less than one row: the clamp's cases.
        width = int(rng.integers(1, 2000)) if n % 3 else int(rng.integers(1, 5))
        size = (width, float(rng.uniform(0.2, 5.0)) if n % 3 else float(rng.uniform(6, 50)))
        got = fn(*size)
        if typed:
            _expect_int(got, size)
        value, rows = _height_value(got, _where_height(*size)), size[0] / size[1]
        if rows < 1:  # the clamp's case
            wrong = clamped and value != reference_height(*size)
        else:  # roughly the width over the ratio (the size), and exactly its whole part
            wrong = (sized and abs(value - rows) >= 1) or (
                rounded and value != reference_height(*size))
        if wrong:
            _expect_height_value(got, *size)


def height_rounded(fn):
    return attempt(fn, 300, 16 / 9) == 169


def height_not_clamped(fn):
    return attempt(fn, 10, 100.0) == 0


# --- viewport_size --------------------------------------------------------------------------------
# One check per property: the height for a vfov (at focus_dist 1), the width's ratio to the height,
# the growth with focus_dist. A wrong height does not make the ratio or the growth wrong.


def _viewport(fn, vfov, focus_dist, image_width, aspect_ratio):
    width, height = parts(fn(vfov, focus_dist, image_width, aspect_ratio), 2, "width, height")
    return number(width, "viewport_width"), number(height, "viewport_height")


def _where_viewport(vfov, focus_dist, image_width, aspect_ratio) -> str:
    return (f"for vfov={fmt(vfov)}, focus_dist={fmt(focus_dist)}, image_width={image_width}, "
            f"aspect_ratio={fmt(aspect_ratio)}")  # fmt: skip


def _expect_height(fn, vfov, image_width=400, aspect_ratio=16 / 9, focus_dist=1.0):
    got = _viewport(fn, vfov, focus_dist, image_width, aspect_ratio)[1]
    want = reference_viewport(vfov, focus_dist, image_width, aspect_ratio)[1]
    if not close(got, want):
        where = _where_viewport(vfov, focus_dist, image_width, aspect_ratio)
        raise Failure(differ_number(got, want, "viewport_height", where))


def _expect_ratio(fn, vfov, focus_dist, image_width, aspect_ratio):
    width, height = _viewport(fn, vfov, focus_dist, image_width, aspect_ratio)
    where = _where_viewport(vfov, focus_dist, image_width, aspect_ratio)
    if height == 0:
        raise NotJudged("not judged: it needs a viewport_height that is not 0")
    ratio, rows = width / height, reference_height(image_width, aspect_ratio)
    if not close(ratio, image_width / rows):
        raise Failure(f"the viewport's width over its height is {fmt(ratio)} {where}, but the "
                      f"image of whole pixels is {image_width} by {rows}")  # fmt: skip


def _expect_growth(fn, vfov, near, far, image_width, aspect_ratio):
    a, b = (_viewport(fn, vfov, d, image_width, aspect_ratio) for d in (near, far))
    for name, x, y in zip(("viewport_width", "viewport_height"), a, b):
        if x == 0:
            raise NotJudged(f"not judged: it needs a {name} that is not 0")
        if not close(y / x, far / near):
            raise Failure(
                f"from focus_dist {fmt(near)} to {fmt(far)} ({fmt(far / near)} times as far) "
                f"{name} grows {fmt(y / x)} times (vfov={fmt(vfov)}, image_width={image_width}, "
                f"aspect_ratio={fmt(aspect_ratio)})"
            )


def check_viewport_shape(fn):
    _viewport(fn, 90.0, 1.0, 400, 16 / 9)


def check_viewport_90(fn):
    _expect_height(fn, 90.0)


def check_viewport_20(fn):
    for vfov in (20.0, 60.0, 135.0):
        _expect_height(fn, vfov)


def check_real_ratio(fn):
    _expect_ratio(fn, 90.0, 1.0, 100, 16 / 9)  # 100 x 56 pixels: the ratio is 1.786, not 1.778
    _expect_ratio(fn, 40.0, 2.0, 30, 4 / 3)


def check_focus_dist(fn):
    _expect_growth(fn, 60.0, 0.5, 7.0, 200, 1.5)


def check_viewport_random(fn):
    """On fresh cameras, the properties the visible checks found right."""
    height, ratio, growth = found_right(
        passed(check_viewport_90) and passed(check_viewport_20), check_real_ratio,
        check_focus_dist,
    )  # fmt: skip
    rng = np.random.default_rng([12, run_seed()])
    for _ in range(20):
        vfov, focus = float(rng.uniform(1, 170)), float(rng.uniform(0.1, 20))
        size = (int(rng.integers(1, 1000)), float(rng.uniform(0.3, 4)))
        if height:
            _expect_height(fn, vfov, *size)
        if ratio:
            _expect_ratio(fn, vfov, focus, *size)
        if growth:
            _expect_growth(fn, vfov, focus, focus * float(rng.uniform(1.5, 4)), *size)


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
            Check("returns an int, a whole number of pixels", 1, check_height_type),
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
            Check("the height for a vfov of 90 degrees at focus_dist 1", 2, check_viewport_90),
            Check("the height for other vfovs at focus_dist 1", 2, check_viewport_20),
            Check("the width over the height is the image's real ratio", 2, check_real_ratio),
            Check("the viewport grows in proportion to focus_dist", 1, check_focus_dist),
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
