"""Exercise 3: the viewport vectors, the pixel deltas and ``pixel00_loc``."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, run_seed
from .ex01_camera_basis import reference as basis
from .probe import attempt, close, expect_close, fmt, parts, vec

EXERCISE = "03-viewport-and-pixels"

BOOK_U, BOOK_V, BOOK_W = basis((-2.0, 2.0, 1.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))


def reference_vectors(u, v, viewport_width, viewport_height):
    return viewport_width * np.asarray(u), -viewport_height * np.asarray(v)


def reference_grid(center, w, focus_dist, viewport_u, viewport_v, image_width, image_height):
    center, w, vu, vv = (np.asarray(a, np.float64) for a in (center, w, viewport_u, viewport_v))
    du, dv = vu / image_width, vv / image_height
    upper_left = center - focus_dist * w - vu / 2 - vv / 2
    return upper_left + 0.5 * (du + dv), du, dv


def _f(a):
    return jnp.asarray(a, dtype=float)


# --- viewport_vectors ---------------------------------------------------------------------------


def _vectors(fn, u, v, width, height):
    got = parts(fn(_f(u), _f(v), width, height), 2, "viewport_u, viewport_v")
    return vec(got[0], "viewport_u"), vec(got[1], "viewport_v")


def check_vectors_shape(fn):
    _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)


def check_viewport_u(fn):
    got = _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)[0]
    expect_close(got, 3.2 * BOOK_U, "viewport_u (width 3.2 along u)")


def check_viewport_v(fn):
    got = _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)[1]
    expect_close(got, -1.8 * BOOK_V, "viewport_v (height 1.8, down the image)")


def check_vectors_random(fn):
    rng = np.random.default_rng([31, run_seed()])
    for _ in range(10):
        u, v, _w = basis(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
        width, height = (float(x) for x in rng.uniform(0.1, 10, 2))
        got = _vectors(fn, u, v, width, height)
        for g, want, name in zip(got, reference_vectors(u, v, width, height), ("u", "v")):
            expect_close(g, want, f"viewport_{name}")


def _vectors_are(fn, want_u, want_v):
    got = attempt(_vectors, fn, BOOK_U, BOOK_V, 3.2, 1.8)
    return got is not None and close(got[0], want_u) and close(got[1], want_v)


def v_not_negated(fn):
    return _vectors_are(fn, 3.2 * BOOK_U, 1.8 * BOOK_V)


def sizes_swapped(fn):
    return _vectors_are(fn, 1.8 * BOOK_U, -3.2 * BOOK_V) or _vectors_are(
        fn, 1.8 * BOOK_U, 3.2 * BOOK_V
    )


# --- pixel_grid -----------------------------------------------------------------------------------

CENTER = np.array([-2.0, 2.0, 1.0])
FOCUS = 3.0
VIEWPORT = reference_vectors(BOOK_U, BOOK_V, 4.0, 2.25)
SIZE = (16, 9)


def _grid(fn, center=CENTER, w=BOOK_W, focus_dist=FOCUS, viewport=VIEWPORT, size=SIZE):
    got = fn(_f(center), _f(w), focus_dist, _f(viewport[0]), _f(viewport[1]), *size)
    p, du, dv = parts(got, 3, "pixel00_loc, pixel_delta_u, pixel_delta_v")
    return vec(p, "pixel00_loc"), vec(du, "pixel_delta_u"), vec(dv, "pixel_delta_v")


def check_grid_shape(fn):
    _grid(fn)


def check_delta_u(fn):
    expect_close(_grid(fn)[1], VIEWPORT[0] / SIZE[0], "pixel_delta_u (viewport_u / image_width)")


def check_delta_v(fn):
    expect_close(_grid(fn)[2], VIEWPORT[1] / SIZE[1], "pixel_delta_v (viewport_v / image_height)")


def check_pixel00(fn):
    want = reference_grid(CENTER, BOOK_W, FOCUS, *VIEWPORT, *SIZE)[0]
    expect_close(_grid(fn)[0], want, "pixel00_loc (the centre of the top-left pixel)")


def check_middle_pixel(fn):
    size = (15, 9)  # odd sizes: one pixel sits exactly in the middle
    vp = reference_vectors(BOOK_U, BOOK_V, 3.0, 1.8)
    p, du, dv = _grid(fn, viewport=vp, size=size)
    middle = p + (size[0] - 1) / 2 * du + (size[1] - 1) / 2 * dv
    want = CENTER - FOCUS * BOOK_W
    if not close(middle, want):
        raise Failure(
            f"the middle pixel of a 15 x 9 image should be focus_dist straight ahead, at "
            f"{fmt(want)}; it is at {fmt(middle)}"
        )


def check_grid_random(fn):
    rng = np.random.default_rng([32, run_seed()])
    for _ in range(10):
        center = rng.uniform(-10, 10, 3)
        u, v, w = basis(center, rng.normal(size=3), rng.normal(size=3))
        focus = float(rng.uniform(0.5, 10))
        vp = reference_vectors(u, v, *(float(x) for x in rng.uniform(0.5, 10, 2)))
        size = (int(rng.integers(1, 500)), int(rng.integers(1, 500)))
        got = _grid(fn, center, w, focus, vp, size)
        for g, want, name in zip(got, reference_grid(center, w, focus, *vp, *size), "pdd"):
            expect_close(g, want, name)


def _grid_variant(fn, pixel00):
    got = attempt(_grid, fn)
    return got is not None and close(got[0], pixel00)


def no_half_pixel(fn):
    upper_left = CENTER - FOCUS * BOOK_W - VIEWPORT[0] / 2 - VIEWPORT[1] / 2
    return _grid_variant(fn, upper_left)


def w_added(fn):
    p = reference_grid(CENTER, -BOOK_W, FOCUS, *VIEWPORT, *SIZE)[0]
    return _grid_variant(fn, p)


def focus_ignored(fn):
    p = reference_grid(CENTER, BOOK_W / FOCUS, FOCUS, *VIEWPORT, *SIZE)[0]
    return _grid_variant(fn, p)


def deltas_swapped(fn):
    got = attempt(_grid, fn)
    return got is not None and (
        close(got[1], VIEWPORT[0] / SIZE[1]) or close(got[2], VIEWPORT[1] / SIZE[0])
    )


def upper_left_not_centred(fn):
    p = CENTER - FOCUS * BOOK_W + 0.5 * (VIEWPORT[0] / SIZE[0] + VIEWPORT[1] / SIZE[1])
    return _grid_variant(fn, p)


QUESTIONS = (
    Question(
        EXERCISE,
        "viewport_vectors",
        "The viewport's edge vectors",
        (
            Check("returns two 3-vectors (viewport_u, viewport_v)", 1, check_vectors_shape),
            Check("viewport_u runs along u, viewport_width long", 1, check_viewport_u),
            Check("viewport_v runs down the image, viewport_height long", 2, check_viewport_v),
            Check("10 random cameras", 1, check_vectors_random, hidden=True),
        ),
        (
            Mistake(
                "viewport_v not negated",
                "viewport_v points up: pixel rows are counted from the top down while v points "
                "up, so viewport_v = viewport_height * -v.",
                v_not_negated,
            ),
            Mistake(
                "width and height swapped",
                "viewport_u spans the width and viewport_v the height.",
                sizes_swapped,
            ),
        ),
    ),
    Question(
        EXERCISE,
        "pixel_grid",
        "Pixel deltas and pixel00_loc",
        (
            Check("returns three 3-vectors (pixel00_loc, deltas)", 1, check_grid_shape),
            Check("pixel_delta_u is viewport_u / image_width", 1, check_delta_u),
            Check("pixel_delta_v is viewport_v / image_height", 1, check_delta_v),
            Check("pixel00_loc is the centre of the top-left pixel", 2, check_pixel00),
            Check("the middle pixel is focus_dist straight ahead", 1, check_middle_pixel),
            Check("10 random cameras", 2, check_grid_random, hidden=True),
        ),
        (
            Mistake(
                "no half-pixel offset",
                "pixel00_loc is the upper-left corner of the viewport: the pixel's centre is "
                "half a pixel in, pixel00_loc = viewport_upper_left + 0.5 * (pixel_delta_u + "
                "pixel_delta_v).",
                no_half_pixel,
            ),
            Mistake(
                "viewport behind the camera",
                "the viewport is behind the camera: the camera looks down -w, so "
                "viewport_upper_left = center - focus_dist * w - viewport_u / 2 - viewport_v / 2.",
                w_added,
            ),
            Mistake(
                "focus_dist ignored",
                "the viewport sits focus_dist in front of the camera: center - focus_dist * w.",
                focus_ignored,
            ),
            Mistake(
                "deltas swapped",
                "pixel_delta_u divides viewport_u by the image width, pixel_delta_v divides "
                "viewport_v by the image height.",
                deltas_swapped,
            ),
            Mistake(
                "upper left not reached",
                "start from the viewport's upper-left corner: subtract viewport_u / 2 and "
                "viewport_v / 2 from the viewport's centre.",
                upper_left_not_centred,
            ),
        ),
    ),
)
