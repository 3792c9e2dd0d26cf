"""Small tools the checks share: read a student's answer as float64 arrays and compare it.

Students may return tuples, lists, NumPy or JAX arrays, in float32 or float64; every comparison
goes through :func:`vec` and allows float32 rounding.
"""

from __future__ import annotations

import math

import numpy as np

from .core import Failure

RTOL = 1e-4  # float32 answers are accepted


def vec(x, name: str = "the result", size: int = 3) -> np.ndarray:
    """``x`` as a float64 array whose last axis has ``size`` entries (a Failure otherwise)."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except Exception as err:
        raise Failure(f"{name} should be {size} numbers, got {type(x).__name__}") from err
    if a.shape[-1:] != (size,):
        raise Failure(f"{name} should have {size} components, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise Failure(f"{name} contains NaN or infinity: {fmt(a)}")
    return a


def number(x, name: str = "the result") -> float:
    try:
        a = np.asarray(x, dtype=np.float64)
    except Exception as err:
        raise Failure(f"{name} should be a number, got {type(x).__name__}") from err
    if a.shape != ():
        raise Failure(f"{name} should be one number, got shape {a.shape}")
    if not math.isfinite(float(a)):
        raise Failure(f"{name} is {num(a)}")
    return float(a)


def parts(x, count: int, what: str) -> tuple:
    """A tuple of ``count`` results (the function returned ``what``)."""
    if not isinstance(x, (tuple, list)) or len(x) != count:
        got = f"{len(x)} values" if isinstance(x, (tuple, list)) else type(x).__name__
        raise Failure(f"should return {count} values ({what}), got {got}")
    return tuple(x)


def units(x, unit: str = "unit") -> str:
    """``x`` scene units in words: "1 unit", "0.5 units", "3 units"."""
    return f"{num(x)} {unit}" if num(x) == "1" else f"{num(x)} {unit}s"


def num(x) -> str:
    """A number as a student writes it: ``3``, ``-0.25``, ``1.235e+04`` (never ``np.float64(3.0)``)."""
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    text = f"{x + 0.0:.4g}"  # + 0.0: no "-0"
    return "0" if text == "-0" else text


def fmt(a) -> str:
    """Numbers, vectors and nested sequences of them as plain text: ``(-2, 2, 1)``; anything else
    by its type's name. Every message that shows a value goes through here."""
    if isinstance(a, str):
        return repr(a)
    if isinstance(a, (bool, np.bool_)):
        return str(bool(a))
    try:
        arr = np.asarray(a, np.float64)
    except (TypeError, ValueError):
        return type(a).__name__
    if arr.ndim == 0:
        return num(arr)
    if arr.size > 12:
        return f"an array of shape {arr.shape}"
    if arr.ndim == 1:
        return "(" + ", ".join(num(x) for x in arr) + ")"
    return "(" + ", ".join(fmt(row) for row in arr) + ")"


def ordinal(n: int) -> str:
    return {1: "first", 2: "second", 3: "third"}.get(n, f"{n}th")


def times(ratio: float) -> str:
    """``ratio`` in words: "2 times too large", "half as large", "4.3% too small"."""
    if not math.isfinite(ratio):
        return f"{num(ratio)} times what it should be"
    for k, name in ((2, "twice"), (3, "3 times"), (4, "4 times"), (10, "10 times")):
        if abs(ratio - k) < 1e-3 * k:
            return f"{name} as large as it should be"
        if abs(ratio - 1 / k) < 1e-3 / k:
            return f"{'half' if k == 2 else f'1/{k}'} as large as it should be"
    if ratio < 0:
        return f"{num(-ratio)} times as large as it should be, and of the wrong sign"
    if 0.5 < ratio < 2:
        return f"{abs(ratio - 1):.1%} too {'large' if ratio > 1 else 'small'}"
    return f"{num(ratio)} times what it should be"


def differ_number(got: float, want: float, name: str, where: str = "") -> str:
    """What is wrong with the number ``got``, as a measured symptom (never the expected value)."""
    at = f" {where}" if where else ""
    if want == 0:
        return f"{name}{at} should be 0; it is {num(got)}"
    if got == 0:
        return f"{name}{at} is 0"
    return f"{name}{at} is {times(got / want)}"


def differ_vector(got, want, name: str, meaning: str, where: str = "") -> str:
    """What is wrong with the vector ``got``: its direction against ``meaning`` ("the camera's
    right") and its length, measured; the expected vector itself is never shown."""
    got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
    at = f" {where}" if where else ""
    lg, lw = float(np.linalg.norm(got)), float(np.linalg.norm(want))
    if lw == 0:
        return f"{name}{at} should be the zero vector; it is {num(lg)} long"
    if lg == 0:
        return f"{name}{at} is the zero vector; it should point along {meaning}"
    angle = math.degrees(math.acos(max(-1.0, min(1.0, float(got @ want) / (lg * lw)))))
    if angle < 0.05:
        if abs(lw - 1) < 1e-9:
            return f"{name}{at} points along {meaning} but is {num(lg)} long, not a unit vector"
        return f"{name}{at} points along {meaning} but its length is {times(lg / lw)}"
    if angle > 179.95:
        return f"{name}{at} points the opposite way to {meaning}"
    return f"{name}{at} is {num(round(angle, 1))} degrees away from {meaning}"


def angle_between(a, b) -> float:
    """The angle between the vectors ``a`` and ``b``, in radians, accurate for small angles
    (pi when either is zero)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    la, lb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if la == 0 or lb == 0:
        return math.pi
    a, b = a / la, b / lb
    return 2 * math.atan2(float(np.linalg.norm(a - b)), float(np.linalg.norm(a + b)))


def differ_direction(got, want, name: str, meaning: str, where: str = "") -> str:
    """What is wrong with the direction of ``got`` (its length is not this message's business):
    "u is 35.3 degrees away from the camera's right", "points the opposite way to ..."."""
    got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
    at = f" {where}" if where else ""
    if float(np.linalg.norm(got)) == 0:
        return f"{name}{at} is the zero vector; it should point along {meaning}"
    angle = math.degrees(angle_between(got, want))
    if angle > 179.95:
        return f"{name}{at} points the opposite way to {meaning}"
    shown = num(round(angle, 1)) if angle >= 0.1 else f"{angle:.2g}"
    return f"{name}{at} is {shown} degrees away from {meaning}"


def kind(x) -> str:
    """A value and its type as a student would name them: "225.0, a float", "3, an int",
    "a tuple of 2", "an array of shape (3,)" (for messages about a wrong type)."""
    if isinstance(x, bool):
        return f"{x}, a bool"
    if isinstance(x, int):
        return f"{x}, an int"
    if isinstance(x, float):
        return f"{x!r}, a float" if math.isfinite(x) and abs(x) < 1e15 else f"{x}, a float"
    if isinstance(x, np.generic):
        value = x.item()
        shown = repr(value) if isinstance(value, float) else str(value)
        return f"{shown}, a NumPy {x.dtype.name}"
    if isinstance(x, (tuple, list, dict)):
        return f"a {type(x).__name__} of {len(x)}"
    shape = getattr(x, "shape", None)
    if shape is not None:
        if tuple(shape) == ():
            value = np.asarray(x).item()
            shown = repr(value) if isinstance(value, float) else str(value)
            return f"{shown}, an array of dtype {np.asarray(x).dtype.name}"
        return f"an array of shape {tuple(shape)}"
    return "None" if x is None else f"a {type(x).__name__}"


def expect_vector(got, want, name: str, meaning: str, where: str = "", rtol: float = RTOL):
    """A Failure saying what is wrong with ``got`` unless it is close to ``want``."""
    if not close(got, want, rtol):
        raise Failure(differ_vector(got, want, name, meaning, where))


def close(a, b, rtol: float = RTOL, atol: float | None = None) -> bool:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        return False
    scale = max(1.0, float(np.max(np.abs(b), initial=0.0)))
    return bool(np.allclose(a, b, rtol=rtol, atol=rtol * scale if atol is None else atol))


def unit_vector(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def same_direction(a, b, tol: float = 1e-4) -> bool:
    """``a`` and ``b`` point the same way (any lengths)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    if np.any(na == 0) or np.any(nb == 0):
        return False
    return bool(np.all(np.abs(np.sum(a * b, -1) / (na * nb) - 1) < tol))


def attempt(fn, *args):
    """``fn(*args)``, or None when it raises (for recognising mistakes)."""
    try:
        return fn(*args)
    except Exception:  # noqa: BLE001
        return None
