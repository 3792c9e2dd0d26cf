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
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from . import kinds as material_kinds
from .accel import accelerate
from .camera import Camera, initialize
from .frames import to_frame
from .hittable import SHAPES, nearest_hit
from .kinds import Materials
from .scene import CameraSettings, Scene, group_by_kind
from .sky import Sky


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class World:
    """Everything a ray can meet: ``shapes``, one struct of arrays per shape kind present (in
    the order of ``hittable.SHAPES``; primitive numbers run over them in that order),
    ``materials`` by primitive number, and the ``sky``.

    Static: ``kinds``, the names of the material kinds present (in table order); ``naive``,
    whether shapes use the book's float-naive tests (see ``sphere``); ``nearest``, the
    nearest-hit query ``trace.bounce`` asks (``hittable.nearest_hit``, or an accelerated one
    with the same contract).
    """

    shapes: tuple
    materials: Materials
    sky: Sky
    kinds: tuple[str, ...] = dataclasses.field(metadata={"static": True})
    naive: bool = dataclasses.field(default=False, metadata={"static": True})
    nearest: Callable = dataclasses.field(default=nearest_hit, metadata={"static": True})

    @property
    def dtype(self):
        """The float type the kernel traces."""
        return self.sky.top.dtype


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


def distinct_objects(scene: Scene) -> dict[str, list]:
    """The scene's primitives by shape kind, without exact copies of an earlier one (the same
    kind and geometry). A copy can never be the nearest hit (ties go to the first), but a ray
    leaving one twin would test the other in full, from a start point rounded off its surface:
    in float32, a grazing bounce then "hits" it."""
    groups = {}
    for key, objects in group_by_kind(scene.objects).items():
        seen, out = set(), []
        for o in objects:
            geometry = tuple(
                getattr(o, f.name) for f in dataclasses.fields(o) if f.name != "material"
            )
            if geometry not in seen:
                seen.add(geometry)
                out.append(o)
        groups[key] = out
    return groups


def check_range(name: str, arrays, dtype, objects=None) -> None:
    """Refuse a shape whose numbers, in the frame the kernel traces in, are too big for
    ``dtype``: the ray tests square distances and sizes, and a square beyond the largest float
    is ``inf``, which makes the shape silently vanish from the image (a sphere of radius 1e30
    around a float32 camera renders as sky). The limit, a quarter of the square root of the
    largest float (4.6e18 in float32), leaves room for sums of three squares of differences.
    ``arrays``: one shape kind's float64 arrays, ``objects`` (named in the error) along the
    leading axis."""
    limit = float(np.sqrt(np.finfo(np.dtype(dtype)).max)) / 4
    for leaf in jax.tree.leaves(arrays):
        leaf = np.asarray(leaf)
        if leaf.dtype.kind != "f" or leaf.ndim == 0 or not leaf.size:
            continue
        size = np.abs(leaf).reshape(leaf.shape[0], -1).max(axis=1)
        (bad,) = np.nonzero(size > limit)
        if bad.size:
            i = int(bad[0])
            which = f"{name}[{i}]"
            if objects is not None:
                o = objects[i]
                which = f"{name}: the one with " + ", ".join(
                    f"{f.name} {getattr(o, f.name)}"
                    for f in dataclasses.fields(o)
                    if f.name != "material"
                )
            raise ValueError(
                f"{which}: a coordinate or size of {size[i]:.3g} (measured from the "
                f"camera) is more than {np.dtype(dtype).name} can square (limit {limit:.2g}): "
                "scale the scene down, or render with precision float64"
            )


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
    and one world. The camera's leaves must be concrete (this runs on the host). Every point and
    vector field of the camera and of the shapes is moved by what its field declares
    (``frames``), so a new field is moved too, or refused by name.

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

    def cast(x):
        return jnp.asarray(x, dtype)

    groups = {key: objects for key, objects in distinct_objects(scene).items() if objects}
    # Each shape kind in the camera frame, in float64, then cast; spheres enough to pay for it
    # also get their acceleration structure, built here on those float64 numbers (``accel``).
    framed = {
        key: to_frame(SHAPES[key].to_arrays(objects), rotation, origin)
        for key, objects in groups.items()
    }
    for key, arrays in framed.items():
        check_range(key, arrays, dtype, groups[key])
    shapes = tuple(accelerate(arrays, rotation, cast, naive=naive) for arrays in framed.values())
    codes, params = material_kinds.pack(
        [o.material for objects in groups.values() for o in objects]
    )
    kernel_camera = dataclasses.replace(
        to_frame(cam, rotation, origin, cast), defocus=camera.defocus or not specialise
    )
    bottom, top = (np.asarray(c, np.float64) for c in scene.sky.colors())
    world = World(
        shapes=shapes,
        materials=Materials(jnp.asarray(codes), {k: cast(v) for k, v in params.items()}),
        # The sky needs to know where the world's "up" (+y) went: the rotation's second column.
        sky=Sky(cast(bottom), cast(top), cast(rotation[:, 1])),
        kinds=material_kinds.present(codes, every=not specialise),
        naive=naive,
    )
    return kernel_camera, world


__all__ = ["World", "camera_from_settings", "check_range", "distinct_objects", "prepare"]
