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
        raise Failure(f"{name} is {float(a)}")
    return float(a)


def parts(x, count: int, what: str) -> tuple:
    """A tuple of ``count`` results (the function returned ``what``)."""
    if not isinstance(x, (tuple, list)) or len(x) != count:
        got = f"{len(x)} values" if isinstance(x, (tuple, list)) else type(x).__name__
        raise Failure(f"should return {count} values ({what}), got {got}")
    return tuple(x)


def fmt(a) -> str:
    return np.array2string(
        np.asarray(a, np.float64), precision=4, suppress_small=True, separator=", "
    )


def close(a, b, rtol: float = RTOL, atol: float | None = None) -> bool:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        return False
    scale = max(1.0, float(np.max(np.abs(b), initial=0.0)))
    return bool(np.allclose(a, b, rtol=rtol, atol=rtol * scale if atol is None else atol))


def expect_close(got, want, name: str, rtol: float = RTOL, atol: float | None = None) -> None:
    if not close(got, want, rtol, atol):
        raise Failure(f"{name}: expected {fmt(want)}, got {fmt(got)}")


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
