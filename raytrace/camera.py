"""The positionable camera: ``lookfrom``, ``lookat``, ``vup``, ``vfov`` and defocus blur.

The book's ``camera`` keeps its public settings apart from what ``initialize()`` derives from them.
Here the settings are keyword arguments and ``initialize`` is a pure function returning a
:class:`Camera` pytree of the derived quantities:

* the orthonormal basis ``w = unit(lookfrom - lookat)`` (pointing *backward*),
  ``u = unit(cross(vup, w))`` (right), ``v = cross(w, u)`` (up);
* the viewport, ``2 tan(vfov / 2) focus_dist`` high and as wide as the *real* image ratio;
* ``pixel00_loc``, the centre of the top-left pixel, and the steps ``pixel_delta_u`` / ``_v``;
* the defocus disk, radius ``focus_dist tan(defocus_angle / 2)``.

``get_ray`` turns a pixel ``(i, j)`` and a PRNG key into one jittered camera ray.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from . import frames, rng
from .ray import Ray
from .sampling import disk_from_uniform
from .validate import camera_problem, image_height_for, whole_at_least
from .vec import cross, unit


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Camera:
    """What ``initialize`` derives; every vector is ``[3]`` (or ``[B, 3]`` for a batch of cameras).

    ``image_width``, ``image_height`` and ``defocus`` are static: they fix array shapes and whether
    the kernel samples the defocus disk at all. Every float is a traced leaf, so moving or turning
    the camera never recompiles a jitted render. Each traced field says whether it is a point or
    a vector (``frames``): that is how ``world.prepare`` moves it into the camera's own frame.
    """

    center: jax.Array = frames.point()
    pixel00_loc: jax.Array = frames.point()
    pixel_delta_u: jax.Array = frames.vector()
    pixel_delta_v: jax.Array = frames.vector()
    u: jax.Array = frames.vector()
    v: jax.Array = frames.vector()
    w: jax.Array = frames.vector()
    defocus_disk_u: jax.Array = frames.vector()
    defocus_disk_v: jax.Array = frames.vector()
    image_width: int = dataclasses.field(metadata={"static": True})
    image_height: int = dataclasses.field(metadata={"static": True})
    defocus: bool = dataclasses.field(metadata={"static": True})


def camera_basis(lookfrom: ArrayLike, lookat: ArrayLike, vup: ArrayLike):
    """The camera's frame ``(u, v, w)``: right, up and *backward*, each ``[..., 3]``.

    ``w`` points from ``lookat`` back to ``lookfrom`` so that ``(u, v, w)`` is right-handed
    (``cross(u, v) = w``) with the camera looking down ``-w``. ``vup`` only has to lie in the plane
    that contains ``w`` and the up direction; ``cross(vup, w)`` removes its component along ``w``.
    It must not be parallel to the view direction, which leaves "up" undefined (see ``initialize``).
    """
    lookfrom, lookat, vup = (jnp.asarray(x, dtype=_float_dtype()) for x in (lookfrom, lookat, vup))
    w = unit(lookfrom - lookat)
    u = unit(cross(vup, w))
    v = cross(w, u)
    return u, v, w


def initialize(
    *,
    image_width: int,
    image_height: int | None = None,
    aspect_ratio: float = 16.0 / 9.0,
    vfov: ArrayLike = 90.0,
    lookfrom: ArrayLike = (0.0, 0.0, 0.0),
    lookat: ArrayLike = (0.0, 0.0, -1.0),
    vup: ArrayLike = (0.0, 1.0, 0.0),
    defocus_angle: ArrayLike = 0.0,
    focus_dist: ArrayLike = 10.0,
    defocus: bool | None = None,
) -> Camera:
    """The book's ``camera::initialize()`` as a pure function.

    ``image_height`` defaults to ``image_height_for(image_width, aspect_ratio)``; the viewport uses
    the real ratio ``image_width / image_height``, not ``aspect_ratio``, so pixels stay square.
    ``defocus`` (static) says whether rays start on the defocus disk; by default it is
    ``defocus_angle > 0`` when that is known on the host, else True.

    Concrete (non-traced) arguments are checked, and a degenerate camera raises ``ValueError``
    naming the bad value. Under ``jit`` or ``vmap`` the floats are traced and not checked.
    """
    if image_height is None:
        _check_positive_number("aspect_ratio", aspect_ratio)
        image_height = image_height_for(int(image_width), float(aspect_ratio))
    whole_at_least("image_width", image_width)
    whole_at_least("image_height", image_height)
    _check_camera(vfov, lookfrom, lookat, vup, defocus_angle, focus_dist)
    if defocus is None:
        angle = _concrete(defocus_angle)
        defocus = True if angle is None else bool(np.all(angle > 0))

    dtype = _float_dtype()
    u, v, w = camera_basis(lookfrom, lookat, vup)
    center = jnp.asarray(lookfrom, dtype)
    vfov, defocus_angle, focus_dist = (
        jnp.asarray(x, dtype) for x in (vfov, defocus_angle, focus_dist)
    )

    theta = jnp.deg2rad(vfov)
    h = jnp.tan(theta / 2)
    viewport_height = 2 * h * focus_dist
    viewport_width = viewport_height * (image_width / image_height)

    # viewport_v runs *down* the image: pixel row 0 is the top, but v points up.
    viewport_u = viewport_width[..., None] * u
    viewport_v = -viewport_height[..., None] * v
    pixel_delta_u = viewport_u / image_width
    pixel_delta_v = viewport_v / image_height

    viewport_upper_left = center - focus_dist[..., None] * w - viewport_u / 2 - viewport_v / 2
    pixel00_loc = viewport_upper_left + 0.5 * (pixel_delta_u + pixel_delta_v)

    defocus_radius = focus_dist * jnp.tan(jnp.deg2rad(defocus_angle / 2))
    return Camera(
        center=center,
        pixel00_loc=pixel00_loc,
        pixel_delta_u=pixel_delta_u,
        pixel_delta_v=pixel_delta_v,
        u=u,
        v=v,
        w=w,
        defocus_disk_u=defocus_radius[..., None] * u,
        defocus_disk_v=defocus_radius[..., None] * v,
        image_width=int(image_width),
        image_height=int(image_height),
        defocus=bool(defocus),
    )


def n_draws(camera: Camera) -> int:
    """How many uniform numbers ``get_ray`` draws: 2 for the jitter, 2 more with defocus."""
    return 4 if camera.defocus else 2


def get_ray(camera: Camera, key: jax.Array, i: ArrayLike, j: ArrayLike) -> Ray:
    """A camera ray through a random point of pixel ``(i, j)`` (column ``i``, row ``j``).

    The point is jittered uniformly over the pixel's square, ``[-0.5, 0.5)`` in each direction,
    so averaging many samples antialiases edges. With defocus the ray starts at a random point of
    the defocus disk instead of the centre, and still passes through the same point of the focus
    plane: objects at ``focus_dist`` stay sharp, the rest blur. ``key`` may also be the uniform
    numbers ``[n_draws(camera)]`` drawn from it, ``jax.random.uniform(key, (n,))`` (the
    wavefront draws them ahead of time).
    """
    dtype = camera.pixel00_loc.dtype
    # One draw from the key: the jitter (uniform in [-0.5, 0.5)², the book's sample_square),
    # then, with defocus, a point of the lens disk.
    if jax.dtypes.issubdtype(jnp.result_type(key), jax.dtypes.prng_key):
        u = rng.uniform(key, n_draws(camera), dtype)
    else:
        u = jnp.asarray(key, dtype)
    offset = u[:2] - 0.5
    pixel_sample = (
        camera.pixel00_loc
        + (jnp.asarray(i, dtype) + offset[0]) * camera.pixel_delta_u
        + (jnp.asarray(j, dtype) + offset[1]) * camera.pixel_delta_v
    )
    if camera.defocus:
        p = disk_from_uniform(u[2:])
        origin = camera.center + p[0] * camera.defocus_disk_u + p[1] * camera.defocus_disk_v
    else:
        origin = camera.center
    return Ray(origin, pixel_sample - origin)


# --- checks on concrete inputs ---------------------------------------------------------------


def _float_dtype():
    return jnp.result_type(float)


def _concrete(x) -> np.ndarray | None:
    """``x`` as a float64 NumPy array, or None when it is traced (inside jit/vmap)."""
    try:
        return np.asarray(x, dtype=np.float64)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None
    except (TypeError, ValueError) as err:
        raise ValueError(f"expected a number or vector, got {x!r}") from err


def _check_positive_number(name: str, value) -> None:
    x = _concrete(value)
    if x is not None and not (np.all(np.isfinite(x)) and np.all(x > 0)):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_camera(vfov, lookfrom, lookat, vup, defocus_angle, focus_dist) -> None:
    """The camera rules (``validate.camera_problem``) on the values known on the host."""
    values = {
        "vfov": vfov, "lookfrom": lookfrom, "lookat": lookat, "vup": vup,
        "defocus_angle": defocus_angle, "focus_dist": focus_dist,
    }  # fmt: skip
    key, problem = camera_problem(**{k: _concrete(v) for k, v in values.items()})
    if key:
        raise ValueError(f"{key} {problem}, got {values[key]!r}")


__all__ = ["Camera", "camera_basis", "get_ray", "image_height_for", "initialize", "n_draws"]
