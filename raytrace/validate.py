"""One check per rule, each raising an error that names the bad key and value.

Scene files, ``Scene.with_camera``, ``camera.initialize``, the renderer and the command line all
check the same few rules; each rule is written here once. Scene-file checks raise
:class:`SceneError` (a ``ValueError``) with the key's path first (``spheres[3].radius: ...``).

``CHECKS`` maps the ``check`` names that host dataclass fields declare in their metadata
(``dataclasses.field(metadata={"check": "color"})``) to these functions, so a material or shape
kind's scene-file fields are parsed without code of their own.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

Vec3 = tuple[float, float, float]


class SceneError(ValueError):
    """A scene (file, dict or override) that cannot be rendered; the message names the key."""


def number(value: Any, name: str) -> float:
    """A finite JSON number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{name}: expected a number, got {json.dumps(value, default=str)}")
    x = float(value)
    if not math.isfinite(x):
        raise SceneError(f"{name}: expected a finite number, got {value!r}")
    return x


def positive(value: Any, name: str) -> float:
    x = number(value, name)
    if x <= 0:
        raise SceneError(f"{name}: must be > 0, got {x}")
    return x


def nonnegative(value: Any, name: str) -> float:
    x = number(value, name)
    if x < 0:
        raise SceneError(f"{name}: must be >= 0, got {x}")
    return x


def is_whole(value: Any) -> bool:
    """An ``int`` (or NumPy integer), not a bool: what a count or a size must be."""
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def whole_at_least(name: str, value: Any, minimum: int = 1) -> int:
    """The rule "a whole number >= minimum" for library arguments: ``ValueError`` naming
    ``name`` otherwise."""
    if not is_whole(value) or value < minimum:
        raise ValueError(f"{name} must be a whole number >= {minimum}, got {value!r}")
    return int(value)


def integer(value: Any, name: str, minimum: int = 1) -> int:
    """A whole JSON number >= ``minimum`` (``3.0`` counts as 3)."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if not is_whole(value):
        raise SceneError(f"{name}: expected a whole number, got {json.dumps(value, default=str)}")
    if value < minimum:
        raise SceneError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def vec3(value: Any, name: str) -> Vec3:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise SceneError(f"{name}: expected 3 numbers, got {json.dumps(value, default=str)}")
    return tuple(number(x, f"{name}[{i}]") for i, x in enumerate(value))


def color(value: Any, name: str) -> Vec3:
    """An RGB reflectance: three numbers in [0, 1]."""
    rgb = vec3(value, name)
    for i, x in enumerate(rgb):
        if not 0.0 <= x <= 1.0:
            raise SceneError(f"{name}[{i}]: must be in [0, 1], got {x}")
    return rgb


def radiance(value: Any, name: str) -> Vec3:
    """An RGB radiance (a sky, a light): three numbers >= 0."""
    rgb = vec3(value, name)
    for i, x in enumerate(rgb):
        if x < 0:
            raise SceneError(f"{name}[{i}]: must be >= 0, got {x}")
    return rgb


def json_object(value: Any, name: str) -> dict:
    if not isinstance(value, dict):
        raise SceneError(f"{name}: expected an object, got {json.dumps(value, default=str)}")
    return value


CHECKS = {
    "number": number,
    "positive": positive,
    "nonnegative": nonnegative,
    "vec3": vec3,
    "color": color,
    "radiance": radiance,
}
"""Field checks by the name a host dataclass field gives in ``metadata["check"]``."""

VECTOR_CHECKS = frozenset({"vec3", "color", "radiance"})
"""The checks whose value is three numbers (a ``[3]`` kernel array per primitive)."""


MAX_SAMPLES = 2**31 - 2**24
"""The most samples one kernel call takes: its sample numbers are int32, and the lanes and the
samples drawn ahead run past the last one (by far less than the 2^24 of slack)."""


def samples_limit(n_cameras: int, image_width: int, image_height: int, spp: int) -> int:
    """The samples of one render, ``n_cameras x image_width x image_height x spp``;
    ``ValueError`` when that is ``MAX_SAMPLES`` or more (split the work: ``batch.plan_chunks``)."""
    total = int(n_cameras) * int(image_width) * int(image_height) * int(spp)
    if total >= MAX_SAMPLES:
        raise ValueError(
            f"{n_cameras} x {image_width}x{image_height} at {spp} samples per pixel is more "
            "than 2^31 samples in one render: use fewer samples and average several renders"
        )
    return total


def prng_key(key: Any, name: str = "key"):
    """``key`` as one typed PRNG key (shape ``()``): a typed key as it is; a raw key of the
    older style (``jax.random.PRNGKey(seed)``: uint32 words) wrapped as a key of JAX's default
    implementation, which draws exactly what ``jax.random`` draws from the raw key; anything
    else refused by name (an int seed, a stack of keys)."""
    import jax

    if isinstance(key, (jax.Array, np.ndarray)):
        if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
            if key.shape == ():
                return key
            raise ValueError(
                f"{name}: expected one PRNG key (shape ()), got an array of keys of shape "
                f"{key.shape}: pass one of them (keys[0]); render_batch renders one image a key"
            )
        raw = jax.eval_shape(lambda: jax.random.key_data(jax.random.key(0)))
        if key.dtype == np.uint32 and key.shape == raw.shape:  # jax.random.PRNGKey(seed)
            return jax.random.wrap_key_data(key)
    shown = f"{type(key).__name__} {key!r}" if isinstance(key, (int, float, str)) else (
        f"{type(key).__name__} of shape {np.shape(key)} and dtype {getattr(key, 'dtype', '?')}"
    )  # fmt: skip
    raise TypeError(f"{name}: expected a JAX PRNG key such as jax.random.key(0), got {shown}")


def render_counts(scene, samples_per_pixel=None, max_depth=None) -> tuple[int, int]:
    """``(samples_per_pixel, max_depth)``: the ones given, else the scene's own, each checked
    to be a whole number >= 1 (and ``scene`` checked to be a scene)."""
    if not (hasattr(scene, "camera") and hasattr(scene, "objects")):
        shown = repr(scene) if isinstance(scene, (str, int, float)) or scene is None else ""
        raise TypeError(
            "scene: expected a raytrace Scene (rt.builtin_scene(name), rt.load_scene(path)), "
            f"got {type(scene).__name__} {shown}".rstrip()
        )
    spp = scene.camera.samples_per_pixel if samples_per_pixel is None else samples_per_pixel
    depth = scene.camera.max_depth if max_depth is None else max_depth
    return whole_at_least("samples_per_pixel", spp), whole_at_least("max_depth", depth)


# --- the camera -------------------------------------------------------------------------------


def image_height_for(image_width: int, aspect_ratio: float) -> int:
    """The book's rule: ``max(1, int(image_width / aspect_ratio))``."""
    return max(1, int(image_width / aspect_ratio))


def camera_problem(vfov, lookfrom, lookat, vup, defocus_angle, focus_dist) -> tuple[str, str]:
    """``(key, what is wrong)`` for the first broken camera rule, or ``("", "")``.

    Takes float64 NumPy values (a stack of cameras allowed: leading axes); ``None`` for a value
    not known on the host (traced), which is then not checked. The rules: ``0 < vfov < 180``;
    ``0 <= defocus_angle < 180``; ``focus_dist > 0``; the vectors finite 3-vectors;
    ``lookfrom != lookat``; ``vup`` not zero and not parallel to the view.
    """
    vectors = {"lookfrom": lookfrom, "lookat": lookat, "vup": vup}
    for key, x in vectors.items():
        if x is None:
            continue
        if x.shape[-1:] != (3,):
            return key, "must be 3 numbers"
        if not np.all(np.isfinite(x)):
            return key, "must be finite"
    if vfov is not None and not (np.all(np.isfinite(vfov)) and np.all((vfov > 0) & (vfov < 180))):
        return "vfov", "must be between 0 and 180 degrees (exclusive)"
    a = defocus_angle
    if a is not None and not (np.all(np.isfinite(a)) and np.all((a >= 0) & (a < 180))):
        return "defocus_angle", "must be >= 0 and < 180 degrees"
    f = focus_dist
    if f is not None and not (np.all(np.isfinite(f)) and np.all(f > 0)):
        return "focus_dist", "must be > 0 (and finite)"
    if any(x is None for x in vectors.values()):
        return "", ""
    view = lookat - lookfrom
    dist = np.linalg.norm(view, axis=-1)
    if np.any(dist == 0):
        return "lookat", f"equals lookfrom {_show(lookfrom)}: the view direction is undefined"
    up_len = np.linalg.norm(vup, axis=-1)
    if np.any(up_len == 0):
        return "vup", "must not be the zero vector"
    sin_angle = np.linalg.norm(np.cross(vup, view), axis=-1) / (up_len * dist)
    if np.any(sin_angle < 1e-12):
        return "vup", "is parallel to the view direction lookat - lookfrom: 'up' is undefined"
    return "", ""


def _show(x) -> str:
    return str(np.asarray(x).tolist())


__all__ = [
    "CHECKS",
    "MAX_SAMPLES",
    "VECTOR_CHECKS",
    "SceneError",
    "camera_problem",
    "color",
    "image_height_for",
    "integer",
    "is_whole",
    "json_object",
    "nonnegative",
    "number",
    "positive",
    "prng_key",
    "radiance",
    "render_counts",
    "samples_limit",
    "vec3",
    "whole_at_least",
]
