"""Exercise 3: the viewport vectors, the pixel deltas and ``pixel00_loc``."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .core import Check, Failure, Mistake, Question, found_right, run_seed
from .ex01_camera_basis import reference as basis
from .probe import (
    angle_between,
    attempt,
    close,
    differ_direction,
    expect_vector,
    num,
    parts,
    units,
    vec,
)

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


def _direction(got, want, name, meaning, where):
    if angle_between(got, want) > 1e-4:
        raise Failure(differ_direction(got, want, name, meaning, where))


def _length(got, want, name, what, where):
    length, size = float(np.linalg.norm(got)), float(np.linalg.norm(want))
    if not close(length, size):
        raise Failure(f"viewport_{name} {where} is {num(length)} long; it spans the viewport's "
                      f"{what}")  # fmt: skip


def check_viewport_u(fn):
    got = _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)[0]
    _direction(got, BOOK_U, "viewport_u", ALONG_U, BOOK_SIZE)


def check_viewport_v(fn):
    got = _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)[1]
    _direction(got, -BOOK_V, "viewport_v", DOWN_V, BOOK_SIZE)


def check_vector_lengths(fn):
    got = _vectors(fn, BOOK_U, BOOK_V, 3.2, 1.8)
    _length(got[0], 3.2 * BOOK_U, "u", "width", BOOK_SIZE)
    _length(got[1], 1.8 * BOOK_V, "v", "height", BOOK_SIZE)


def check_vectors_random(fn):
    """On fresh cameras, the properties the visible checks found right."""
    u_ok, v_ok, sized = found_right(check_viewport_u, check_viewport_v, check_vector_lengths)
    rng = np.random.default_rng([31, run_seed()])
    for _ in range(10):
        u, v, _w = basis(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
        width, height = (float(x) for x in rng.uniform(0.1, 10, 2))
        got = _vectors(fn, u, v, width, height)
        where = f"for a viewport {num(width)} wide and {num(height)} high"
        if u_ok:
            _direction(got[0], u, "viewport_u", ALONG_U, f"{where} and another camera")
        if v_ok:
            _direction(got[1], -v, "viewport_v", DOWN_V, f"{where} and another camera")
        if sized:
            _length(got[0], width * u, "u", "width", where)
            _length(got[1], height * v, "v", "height", where)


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


def _expect_distance(got, center, w, focus_dist, where: str = "") -> None:
    """The pixel grid lies in the plane ``focus_dist`` in front of the camera (along -w)."""
    ahead = float((np.asarray(got[0]) - center) @ -np.asarray(w))
    if not close(ahead, focus_dist):
        side = (f"{units(ahead)} in front of the camera" if ahead > 0
                else f"{units(-ahead)} behind the camera" if ahead < 0
                else "level with the camera")  # fmt: skip
        at = f" {where}" if where else ""
        raise Failure(f"the pixel grid{at} lies {side} (along -w), where focus_dist is "
                      f"{num(focus_dist)}")  # fmt: skip


def _expect_corner(got, center, w, viewport, true_steps, where: str = "") -> None:
    """Within the viewport's plane, pixel00_loc is half of the function's own pixel steps in from
    the upper-left corner (where the plane is, and how long the steps are, are other checks')."""
    w = np.asarray(w, np.float64)
    p00, du, dv = (np.asarray(a, np.float64) for a in got)

    def flat(x):  # the part within the viewport's plane
        return x - (x @ w) * w

    want = flat(-viewport[0] / 2 - viewport[1] / 2 + 0.5 * (du + dv))
    have = flat(p00 - center)
    if not close(have, want, atol=1e-4 * max(1.0, float(np.linalg.norm(viewport[0])))):
        at = f"{where}, " if where else ""
        raise Failure(f"{at}pixel00_loc is off the centre of the top-left pixel by "
                      f"{misplaced(have, want, w, *true_steps)}")  # fmt: skip


def check_distance(fn):
    _expect_distance(_grid(fn), CENTER, BOOK_W, FOCUS)


def check_pixel00(fn):
    _expect_corner(_grid(fn), CENTER, BOOK_W, VIEWPORT, (VIEWPORT[0] / 16, VIEWPORT[1] / 9))


def check_grid_random(fn):
    """On fresh cameras, the properties the visible checks found right."""
    du_ok, dv_ok, ahead, corner = found_right(check_delta_u, check_delta_v, check_distance,
                                              check_pixel00)  # fmt: skip
    rng = np.random.default_rng([32, run_seed()])
    for _ in range(10):
        center = rng.uniform(-10, 10, 3)
        u, v, w = basis(center, rng.normal(size=3), rng.normal(size=3))
        focus = float(rng.uniform(0.5, 10))
        vp = reference_vectors(u, v, *(float(x) for x in rng.uniform(0.5, 10, 2)))
        size = (int(rng.integers(1, 500)), int(rng.integers(1, 500)))
        got = _grid(fn, center, w, focus, vp, size)
        want = reference_grid(center, w, focus, *vp, *size)
        where = f"for another camera and a {size[0]} x {size[1]} image"
        if du_ok:
            expect_vector(got[1], want[1], "pixel_delta_u", "viewport_u", where)
        if dv_ok:
            expect_vector(got[2], want[2], "pixel_delta_v", "viewport_v", where)
        if ahead:
            _expect_distance(got, center, w, focus, where)
        if corner:
            _expect_corner(got, center, w, vp, want[1:], where)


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
            Check("viewport_u runs along u, left to right", 1, check_viewport_u),
            Check("viewport_v runs down the picture", 1, check_viewport_v),
            Check("they are the viewport's width and height long", 1, check_vector_lengths),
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
            Check("the pixel grid lies focus_dist in front of the camera", 1, check_distance),
            Check("pixel00_loc is the centre of the top-left pixel", 2, check_pixel00),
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
