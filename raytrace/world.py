"""From a host :class:`~raytrace.scene.Scene` to the arrays a jitted kernel traces.

``prepare`` does in float64, on the host, the one step float32 cannot: it moves the scene into the
camera's own frame (origin at ``lookfrom``, axes ``u, v, w``). A scene a million units from the
origin then reaches the kernel as small numbers, a narrow field of view keeps its digits because a
camera ray's direction is ``(x, y, -focus_dist)`` with no mixing of axes, and a ``vup`` nearly
parallel to the view is resolved in float64. Rigid motions change nothing physical: only the sky
needs to know where the world's "up" went, and it is told.

What the kernel must know statically (the material kinds present, whether defocus is on, array
sizes) is kept apart from the traced floats, so moving the camera or recolouring a ball never
recompiles, and an absent material costs nothing.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .camera import Camera, initialize
from .material import DIELECTRIC, LAMBERTIAN, METAL, Materials
from .scene import CameraSettings, ConstantSky, Dielectric, Lambertian, Metal, Scene
from .sky import Sky
from .sphere import Spheres


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class World:
    """Everything a ray can meet. Static: ``kinds``, which of lambertian, metal and dielectric
    occur; ``textbook``, whether to use the book's float-naive sphere test (see ``sphere``)."""

    spheres: Spheres
    materials: Materials
    sky: Sky
    kinds: tuple[bool, bool, bool] = dataclasses.field(metadata={"static": True})
    textbook: bool = dataclasses.field(default=False, metadata={"static": True})


def camera_from_settings(settings: CameraSettings) -> Camera:
    """The camera ``initialize`` derives from a scene's settings, computed in float64 on the host
    (NumPy leaves), so ``prepare`` can move it to the camera frame without losing digits."""
    with jax.enable_x64(True):
        camera = initialize(
            image_width=settings.image_width,
            image_height=settings.image_height,
            vfov=np.float64(settings.vfov),
            lookfrom=np.asarray(settings.lookfrom, np.float64),
            lookat=np.asarray(settings.lookat, np.float64),
            vup=np.asarray(settings.vup, np.float64),
            defocus_angle=np.float64(settings.defocus_angle),
            focus_dist=np.float64(settings.focus_dist),
        )
        return jax.tree.map(lambda x: np.asarray(x, np.float64), camera)


def distinct_spheres(scene: Scene) -> list:
    """The scene's spheres without exact copies of an earlier one. A copy can never be the
    nearest hit (ties go to the first), but a ray leaving one twin would test the other in full,
    from a start point rounded off its surface: in float32, a grazing bounce then "hits" it."""
    seen, out = set(), []
    for s in scene.spheres:
        if (s.center, s.radius) not in seen:
            seen.add((s.center, s.radius))
            out.append(s)
    return out


def _host_arrays(scene: Scene):
    spheres = distinct_spheres(scene)
    centers = np.array([s.center for s in spheres], np.float64).reshape(-1, 3)
    radii = np.array([s.radius for s in spheres], np.float64)
    kind = np.zeros(len(spheres), np.int32)
    albedo = np.zeros((len(spheres), 3), np.float64)
    fuzz = np.zeros(len(spheres), np.float64)
    ri = np.ones(len(spheres), np.float64)
    for n, s in enumerate(spheres):
        m = s.material
        if isinstance(m, Lambertian):
            kind[n], albedo[n] = LAMBERTIAN, m.albedo
        elif isinstance(m, Metal):
            kind[n], albedo[n], fuzz[n] = METAL, m.albedo, min(m.fuzz, 1.0)
        elif isinstance(m, Dielectric):
            kind[n], ri[n] = DIELECTRIC, m.refraction_index
        else:
            raise TypeError(f"spheres[{n}].material: unknown material {m!r}")
    if isinstance(scene.sky, ConstantSky):
        bottom = top = np.asarray(scene.sky.color, np.float64)
    else:
        bottom, top = (
            np.asarray(scene.sky.bottom, np.float64),
            np.asarray(scene.sky.top, np.float64),
        )
    return centers, radii, kind, albedo, fuzz, ri, bottom, top


def prepare(
    scene: Scene,
    camera: Camera | None = None,
    *,
    dtype=jnp.float32,
    naive: bool = False,
    specialise: bool = True,
) -> tuple[Camera, World]:
    """``(camera, world)`` in the camera's frame, as ``dtype`` arrays ready for ``render``.

    ``camera`` defaults to the scene's own settings (computed in float64). It may be a stack of
    cameras (leading axis ``B``, for ``render_batch``): they then share the first camera's frame
    and one world. The camera's leaves must be concrete (this runs on the host).

    ``naive=True`` turns raytrace's float32 defences off, to show what they are for: the camera
    is computed in ``dtype`` and the scene stays in world coordinates, and the kernel uses the
    book's sphere test (no closest-approach discriminant, no knowledge of the sphere a ray left).

    ``specialise=False`` builds the general kernel instead of one for this scene: every material
    kind and the defocus disk are computed whether the scene needs them or not (the same image;
    for measuring what specialisation saves).
    """
    if camera is None:
        if naive:
            c = scene.camera
            camera = initialize(
                image_width=c.image_width, image_height=c.image_height, vfov=c.vfov,
                lookfrom=c.lookfrom, lookat=c.lookat, vup=c.vup,
                defocus_angle=c.defocus_angle, focus_dist=c.focus_dist,
            )  # fmt: skip
        else:
            camera = camera_from_settings(scene.camera)
    cam = jax.tree.map(lambda x: np.asarray(x, np.float64), camera)
    # The frame: the camera's own; for a stack of cameras, the first one's (all share the world).
    first = jax.tree.map(lambda x: x.reshape(-1, 3)[0], cam)
    rotation = np.stack([first.u, first.v, first.w])  # rows u, v, w
    # Re-orthonormalise a float32 camera's basis so the change of frame is a rigid motion.
    q, r = np.linalg.qr(rotation.T)
    rotation = (q * np.sign(np.diag(r))).T
    origin = first.center
    if naive:  # world coordinates: no move, no turn
        rotation, origin = np.eye(3), np.zeros(3)

    def vector(x):
        return x @ rotation.T

    def cast(x):
        return jnp.asarray(x, dtype)

    centers, radii, kind, albedo, fuzz, ri, bottom, top = _host_arrays(scene)
    kernel_camera = dataclasses.replace(
        camera,
        defocus=camera.defocus or not specialise,
        center=cast(vector(cam.center - origin)),
        pixel00_loc=cast(vector(cam.pixel00_loc - origin)),
        pixel_delta_u=cast(vector(cam.pixel_delta_u)),
        pixel_delta_v=cast(vector(cam.pixel_delta_v)),
        u=cast(vector(cam.u)),
        v=cast(vector(cam.v)),
        w=cast(vector(cam.w)),
        defocus_disk_u=cast(vector(cam.defocus_disk_u)),
        defocus_disk_v=cast(vector(cam.defocus_disk_v)),
    )
    world = World(
        spheres=Spheres(cast(vector(centers - origin)), cast(radii)),
        materials=Materials(jnp.asarray(kind), cast(albedo), cast(fuzz), cast(ri)),
        sky=Sky(cast(bottom), cast(top), cast(rotation[:, 1])),
        kinds=tuple(
            bool(np.any(kind == k)) or not specialise for k in (LAMBERTIAN, METAL, DIELECTRIC)
        ),
        textbook=naive,
    )
    return kernel_camera, world


__all__ = ["World", "camera_from_settings", "distinct_spheres", "prepare"]
