"""Exercise 3: the viewport vectors, the pixel deltas and ``pixel00_loc``."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, run_seed
from .ex01_camera_basis import reference as basis
from .probe import attempt, close, expect_vector, num, parts, vec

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


ALONG_U, DOWN_V = "the camera's right (u)", "the way down the picture (against v)"
BOOK_SIZE = "for a viewport 3.2 wide and 1.8 high"


def check_viewport_u(fn):
    got = _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)[0]
    expect_vector(got, 3.2 * BOOK_U, "viewport_u", ALONG_U, BOOK_SIZE)


def check_viewport_v(fn):
    got = _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)[1]
    expect_vector(got, -1.8 * BOOK_V, "viewport_v", DOWN_V, BOOK_SIZE)


def check_vectors_random(fn):
    rng = np.random.default_rng([31, run_seed()])
    for _ in range(10):
        u, v, _w = basis(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
        width, height = (float(x) for x in rng.uniform(0.1, 10, 2))
        got = _vectors(fn, u, v, width, height)
        for g, want, name, meaning in zip(
            got, reference_vectors(u, v, width, height), "uv", (ALONG_U, DOWN_V)
        ):
            expect_vector(g, want, f"viewport_{name}", meaning, "for another camera")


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
    expect_vector(_grid(fn)[1], VIEWPORT[0] / SIZE[0], "pixel_delta_u",
                  "viewport_u", "for a 16 x 9 image")  # fmt: skip


def check_delta_v(fn):
    expect_vector(_grid(fn)[2], VIEWPORT[1] / SIZE[1], "pixel_delta_v",
                  "viewport_v", "for a 16 x 9 image")  # fmt: skip


def misplaced(got, want, w, du, dv) -> str:
    """How far the point ``got`` is from where it should be, in pixels across and down the
    picture and in scene units along the view (``w`` backward): "0.5 pixel to the left and 0.5
    pixel up"."""
    d = np.asarray(got, np.float64) - want
    across, down = d @ du / (du @ du), d @ dv / (dv @ dv)
    forward = -(d @ w)
    words = []
    for amount, plus, minus, unit in (
        (across, "to the right", "to the left", "pixel"), (down, "down", "up", "pixel"),
        (forward, "further along the view", "back towards the camera", "unit"),
    ):  # fmt: skip
        if abs(amount) > 1e-4 * max(1.0, np.linalg.norm(want)):
            size = num(abs(amount))
            words.append(
                f"{size} {unit if abs(amount) <= 1 else unit + 's'} {plus if amount > 0 else minus}"
            )
    return " and ".join(words) or "a tiny amount"


def check_pixel00(fn):
    want = reference_grid(CENTER, BOOK_W, FOCUS, *VIEWPORT, *SIZE)[0]
    got = _grid(fn)[0]
    if not close(got, want):
        du, dv = VIEWPORT[0] / SIZE[0], VIEWPORT[1] / SIZE[1]
        raise Failure(
            f"pixel00_loc is off the centre of the top-left pixel by "
            f"{misplaced(got, want, BOOK_W, du, dv)}"
        )


def check_middle_pixel(fn):
    size = (15, 9)  # odd sizes: one pixel sits exactly in the middle
    vp = reference_vectors(BOOK_U, BOOK_V, 3.0, 1.8)
    p, du, dv = _grid(fn, viewport=vp, size=size)
    middle = p + (size[0] - 1) / 2 * du + (size[1] - 1) / 2 * dv
    want = CENTER - FOCUS * BOOK_W
    if not close(middle, want):
        raise Failure(
            "the middle pixel of a 15 x 9 image is off the point focus_dist straight ahead of "
            f"the camera by {misplaced(middle, want, BOOK_W, vp[0] / size[0], vp[1] / size[1])}"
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
        want = reference_grid(center, w, focus, *vp, *size)
        if not close(got[0], want[0]):
            raise Failure(
                "for another camera, pixel00_loc is off the centre of the top-left pixel by "
                f"{misplaced(got[0], want[0], w, want[1], want[2])}"
            )
        expect_vector(got[1], want[1], "pixel_delta_u", "viewport_u", "for another camera")
        expect_vector(got[2], want[2], "pixel_delta_v", "viewport_v", "for another camera")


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
                "viewport_v points up the picture. Pixel rows are counted from the top down, "
                "while v points up: which way must viewport_v point?",
                v_not_negated,
            ),
            Mistake(
                "width and height swapped",
                "the sizes are swapped: viewport_u spans the viewport's width and viewport_v its "
                "height.",
                sizes_swapped,
            ),
        ),
        holds_back=("raytrace.camera.initialize",),
    ),
    Question(
        EXERCISE,
        "pixel_grid",
        "Pixel deltas and pixel00_loc",
        (
            Check("returns three 3-vectors (pixel00_loc, deltas)", 1, check_grid_shape),
            Check("pixel_delta_u is one pixel's step across", 1, check_delta_u),
            Check("pixel_delta_v is one pixel's step down", 1, check_delta_v),
            Check("pixel00_loc is the centre of the top-left pixel", 2, check_pixel00),
            Check("the middle pixel is focus_dist straight ahead", 1, check_middle_pixel),
            Check("10 random cameras", 2, check_grid_random, hidden=True),
        ),
        (
            Mistake(
                "no half-pixel offset",
                "pixel00_loc is the viewport's upper-left corner, not the centre of the top-left "
                "pixel: that centre is half a pixel further in, across and down.",
                no_half_pixel,
            ),
            Mistake(
                "viewport behind the camera",
                "the viewport is behind the camera: the camera looks down -w, so the viewport "
                "lies on the side of the camera that w points away from.",
                w_added,
            ),
            Mistake(
                "focus_dist ignored",
                "the viewport sits 1 unit in front of the camera; it should be focus_dist away.",
                focus_ignored,
            ),
            Mistake(
                "deltas swapped",
                "a pixel delta is divided by the wrong count: one step across shares the "
                "viewport's width among the columns, one step down its height among the rows.",
                deltas_swapped,
            ),
            Mistake(
                "upper left not reached",
                "pixel00_loc starts from the viewport's centre, not its upper-left corner: the "
                "corner is half the viewport to the left of the centre and half of it up.",
                upper_left_not_centred,
            ),
        ),
        holds_back=("raytrace.camera.initialize",),
    ),
)
