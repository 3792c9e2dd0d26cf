"""Exercise 5: practice with the positionable camera, graded by where the balls land in the image.

Each task is a function returning camera settings, ``dict(lookfrom=..., lookat=..., vup=...,
vfov=...)``. The checks project points of the lesson's scene through that camera (the book's
pinhole model) and measure the goal: nothing here reads the student's code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .. import camera as rtcamera
from .core import Check, Failure, Mistake, Question
from .ex01_camera_basis import reference as basis
from .probe import fmt

EXERCISE = "05-practice-camera"
IMAGE_WIDTH, IMAGE_HEIGHT = 400, 225  # the lesson scene's image

GROUND = ((0.0, -100.5, -1.0), 100.0)
BALLS = {
    "blue": ((0.0, 0.0, -1.2), 0.5),
    "glass": ((-1.0, 0.0, -1.0), 0.5),
    "metal": ((1.0, 0.0, -1.0), 0.5),
}
DEFAULTS = {"vup": (0.0, 1.0, 0.0), "vfov": 90.0}
KEYS = {"lookfrom", "lookat", "vup", "vfov"}


def settings(fn) -> dict:
    """The student's settings, with the book's defaults for vup and vfov, checked by the library's
    ``initialize`` (which names a degenerate value)."""
    got = fn()
    if not isinstance(got, Mapping):
        raise Failure(
            f"should return dict(lookfrom=..., lookat=..., vup=..., vfov=...), got {type(got).__name__}"
        )
    unknown = set(got) - KEYS
    if unknown:
        raise Failure(
            f"unknown setting {fmt(min(unknown, key=str))}: use lookfrom, lookat, vup, vfov"
        )
    missing = {"lookfrom", "lookat"} - set(got)
    if missing:
        raise Failure(f"missing {min(missing)!r}")
    s = {**DEFAULTS, **got}
    try:
        rtcamera.initialize(image_width=IMAGE_WIDTH, image_height=IMAGE_HEIGHT, **s)
    except ValueError as err:
        raise Failure(str(err)) from err
    return {
        "lookfrom": np.asarray(s["lookfrom"], np.float64),
        "lookat": np.asarray(s["lookat"], np.float64),
        "vup": np.asarray(s["vup"], np.float64),
        "vfov": float(s["vfov"]),
    }


def project(s: dict, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates ``(x, y, depth)`` of world points: x to the right from the left edge, y
    down from the top edge (the image spans ``[0, W] x [0, H]``), depth along the view."""
    u, v, w = basis(s["lookfrom"], s["lookat"], s["vup"])
    d = np.asarray(points, np.float64) - s["lookfrom"]
    depth = -(d @ w)
    h = math.tan(math.radians(s["vfov"]) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (d @ u) / depth / (h * IMAGE_WIDTH / IMAGE_HEIGHT)
        y = (d @ v) / depth / h
    return IMAGE_WIDTH / 2 * (1 + x), IMAGE_HEIGHT / 2 * (1 - y), depth


def sphere_points(center, radius, count: int = 4000) -> np.ndarray:
    """Points spread evenly over a sphere (a Fibonacci lattice)."""
    k = np.arange(count) + 0.5
    z = 1 - 2 * k / count
    phi = math.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z * z)
    return np.asarray(center) + radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


def extent(s: dict, ball: str):
    """``(x0, x1, y0, y1)`` of the ball's picture, or None when part of it is behind the camera."""
    x, y, depth = project(s, sphere_points(*BALLS[ball]))
    if np.any(depth <= 0):
        return None
    return x.min(), x.max(), y.min(), y.max()


def inside_a_ball(s: dict, ground: bool = True) -> str | None:
    for name, (center, radius) in {**BALLS, **({"ground": GROUND} if ground else {})}.items():
        if np.linalg.norm(s["lookfrom"] - center) <= radius:
            return "below the ground" if name == "ground" else f"inside the {name} ball"
    return None


def check_valid(fn, ground: bool = True):
    s = settings(fn)
    where = inside_a_ball(s, ground)
    if where:
        raise Failure(f"lookfrom {fmt(s['lookfrom'])} is {where}")


def _in_image(fn, ball):
    s = settings(fn)
    box = extent(s, ball)
    if box is None:
        raise Failure(f"the {ball} ball is (partly) behind the camera")
    x0, x1, y0, y1 = box
    if x0 < 0 or y0 < 0 or x1 > IMAGE_WIDTH or y1 > IMAGE_HEIGHT:
        raise Failure(
            f"the {ball} ball spans x {x0:.0f}..{x1:.0f}, y {y0:.0f}..{y1:.0f}; the image is "
            f"0..{IMAGE_WIDTH} by 0..{IMAGE_HEIGHT}"
        )
    return box


# --- the tasks ------------------------------------------------------------------------------------


def check_glass_centred(fn):
    s = settings(fn)
    x, y, depth = project(s, [BALLS["glass"][0]])
    if depth[0] <= 0:
        raise Failure("the glass ball is behind the camera")
    cx, cy = IMAGE_WIDTH / 2, IMAGE_HEIGHT / 2
    if math.hypot(x[0] - cx, y[0] - cy) > 1.0:
        raise Failure(
            f"the glass ball's centre lands at pixel ({x[0]:.1f}, {y[0]:.1f}); the image centre is ({cx:g}, {cy:g})"
        )


def _boxes(fn) -> dict:
    """Each ball's picture ``(x0, x1, y0, y1)``; a Failure names a ball behind the camera."""
    s = settings(fn)
    boxes = {ball: extent(s, ball) for ball in BALLS}
    behind = [ball for ball, box in boxes.items() if box is None]
    if behind:
        names = " and ".join(f"the {ball} ball" for ball in behind)
        raise Failure(f"{names} {'is' if len(behind) == 1 else 'are'} (partly) behind the camera")
    return boxes


def check_frame_in_front(fn):
    _boxes(fn)


def check_frame_inside(fn):
    """No ball cut off by an edge (however large they are: that is the next check's)."""
    boxes = _boxes(fn)
    cut = [ball for ball, (x0, x1, y0, y1) in boxes.items()
           if x0 < 0 or y0 < 0 or x1 > IMAGE_WIDTH or y1 > IMAGE_HEIGHT]  # fmt: skip
    if cut:
        x0, x1, y0, y1 = boxes[cut[0]]
        names = ", ".join(f"the {ball} ball" for ball in cut)
        raise Failure(
            f"cut off by an edge: {names} (the {cut[0]} ball spans x {x0:.0f}..{x1:.0f}, "
            f"y {y0:.0f}..{y1:.0f}; the image is 0..{IMAGE_WIDTH} by 0..{IMAGE_HEIGHT})"
        )


def check_frame_filled(fn):
    """How much of the picture the three balls take up (cut off or not: that is the check
    above's)."""
    boxes = list(_boxes(fn).values())
    width = max(b[1] for b in boxes) - min(b[0] for b in boxes)
    height = max(b[3] for b in boxes) - min(b[2] for b in boxes)
    if width < IMAGE_WIDTH / 2 and height < IMAGE_HEIGHT / 2:
        raise Failure(
            f"the three balls take up only {width / IMAGE_WIDTH:.0%} of the width and "
            f"{height / IMAGE_HEIGHT:.0%} of the height: move closer or narrow vfov"
        )


def check_metal_in_view(fn):
    _in_image(fn, "metal")


FILL, FILL_TOLERANCE = 0.80, 0.03  # the metal ball's share of the height: 77% to 83%


def check_metal_80(fn):
    _, _, y0, y1 = _in_image(fn, "metal")
    fraction = (y1 - y0) / IMAGE_HEIGHT
    if abs(fraction - FILL) > FILL_TOLERANCE:
        advice = (
            "zoom in: narrow vfov or move closer" if fraction < FILL else "zoom out: widen vfov"
        )
        raise Failure(
            f"the metal ball fills {fraction:.1%} of the image height, outside 77% to 83%: {advice}"
        )


def check_blue_in_view(fn):
    s = settings(fn)
    x, y, depth = project(s, [BALLS["blue"][0]])
    if not (depth[0] > 0 and 0 <= x[0] <= IMAGE_WIDTH and 0 <= y[0] <= IMAGE_HEIGHT):
        raise Failure("the blue ball's centre is not in the picture")


TURN_TOLERANCE = 10.0  # degrees: "upside down" is a half turn, 170 to 190 degrees


def turn(s: dict) -> float | None:
    """How far the picture is turned, in degrees (0: upright, 180: upside down, positive
    anticlockwise): the angle in the picture between straight up and the world's up, projected
    onto the image plane. None when the camera looks straight up or down (no up in the picture)."""
    u, v, _w = basis(s["lookfrom"], s["lookat"], s["vup"])
    up = np.array([0.0, 1.0, 0.0])
    across, along = up @ u, up @ v
    if math.hypot(across, along) < 1e-6:
        return None
    return math.degrees(math.atan2(-across, along))


def check_upside_down(fn):
    s = settings(fn)
    angle = turn(s)
    if angle is None:
        raise Failure("the camera looks straight up or down: the picture has no up or down")
    if abs(abs(angle) - 180.0) > TURN_TOLERANCE:
        if abs(angle) < TURN_TOLERANCE:
            raise Failure("the picture is the right way up: the world's up points up the picture")
        side = "anticlockwise" if angle > 0 else "clockwise"
        raise Failure(
            f"the picture is turned {abs(angle):.0f} degrees {side}; upside down is 180 (within "
            f"{TURN_TOLERANCE:g})"
        )


def check_above_ground(fn):
    s = settings(fn)
    if inside_a_ball(s) == "below the ground" or s["lookfrom"][1] < -0.5:
        raise Failure(f"lookfrom {fmt(s['lookfrom'])} is below the ground")


def vfov_in_radians(fn):
    try:
        return settings(fn)["vfov"] < 3.2
    except Exception:  # noqa: BLE001
        return False


def vfov_from_angle(fn):
    """vfov made by dividing the ball's angular size by 0.8, not its tangent."""
    try:
        s = settings(fn)
    except Exception:  # noqa: BLE001
        return False
    center, radius = BALLS["metal"]
    d = float(np.linalg.norm(s["lookfrom"] - np.asarray(center)))
    if d <= radius:
        return False
    angle = 2 * math.degrees(math.asin(radius / d))
    return abs(s["vfov"] - angle / FILL) < 0.01 * s["vfov"]


def camera_below_ground(fn):
    try:
        s = settings(fn)
    except Exception:  # noqa: BLE001
        return False
    return bool(s["lookfrom"][1] < -0.5)


RADIANS = Mistake(
    "vfov in radians",
    "vfov is in degrees: a vfov of about 1 is a view one degree high, an extreme zoom, not a "
    "wide view.",
    vfov_in_radians,
)


def _valid(ground: bool = True):
    name = "returns settings the camera accepts, lookfrom outside every ball"
    if ground:
        return Check(name, 1, check_valid)
    return Check(name, 1, lambda fn: check_valid(fn, ground=False))  # the ground has its check


# The written answers this exercise asks for (its source's "# %% [answer] ID" cells).
ANSWERS = ("why-glass-ball-changes-sides",)

QUESTIONS = (
    Question(
        EXERCISE,
        "centre_the_glass_ball",
        "Practice: the glass ball in the middle of the picture",
        (
            _valid(),
            Check(
                "the glass ball's centre is within 1 pixel of the image centre",
                2,
                check_glass_centred,
            ),
        ),
        (RADIANS,),
    ),
    Question(
        EXERCISE,
        "frame_all_three_balls",
        "Practice: all three balls in the picture",
        (
            _valid(),
            Check("all three balls are in front of the camera", 1, check_frame_in_front),
            Check("no ball is cut off by an edge of the picture", 2, check_frame_inside),
            Check("together they fill at least half the width or height", 1, check_frame_filled),
        ),
        (RADIANS,),
    ),
    Question(
        EXERCISE,
        "metal_ball_fills_80_percent",
        "Practice: zoom until the metal ball fills 80% of the height",
        (
            _valid(),
            Check("the metal ball is entirely inside the image", 1, check_metal_in_view),
            Check("it fills 77% to 83% of the image height", 2, check_metal_80),
        ),
        (
            Mistake(
                "the angle scaled, not its tangent",
                "the ball's height on the screen grows as the tangent of half the angle it spans, "
                "not as the angle itself: scaling the angle by 1 / 0.8 is nearly right for a "
                "far ball and wrong for a near one.",
                vfov_from_angle,
            ),
            RADIANS,
        ),
    ),
    Question(
        EXERCISE,
        "upside_down",
        "Practice: turn the picture upside down with vup",
        (
            _valid(ground=False),
            Check("the blue ball is in the picture", 1, check_blue_in_view),
            Check(
                "the picture is upside down: turned 180 degrees, give or take 10",
                2,
                check_upside_down,
            ),
            Check("the camera stays above the ground", 1, check_above_ground),
        ),
        (
            Mistake(
                "camera below the ground",
                "the camera went below the ground to look up at the scene. Keep it above the "
                "ground and turn the picture instead: which setting says where up is in the "
                "picture?",
                camera_below_ground,
            ),
            RADIANS,
        ),
    ),
)

# The instructor's answers, for the pictures beside the student's (reference renders).
REFERENCE = {
    "centre_the_glass_ball": {
        "lookfrom": (-2.0, 2.0, 1.0),
        "lookat": (-1.0, 0.0, -1.0),
        "vfov": 40.0,
    },
    "frame_all_three_balls": {
        "lookfrom": (0.0, 1.5, 2.5),
        "lookat": (0.0, 0.0, -1.0),
        "vfov": 40.0,
    },
    "metal_ball_fills_80_percent": {
        "lookfrom": (3.0, 3.0, 2.0),
        "lookat": (1.0, 0.0, -1.0),
        "vfov": 2 * math.degrees(math.atan(math.tan(math.asin(0.5 / math.sqrt(22.0))) / 0.8)),
    },
    "upside_down": {
        "lookfrom": (-2.0, 2.0, 1.0),
        "lookat": (0.0, 0.0, -1.0),
        "vup": (0.0, -1.0, 0.0),
    },
}
