"""A renderer that ``jax.grad`` goes through: the gradient of a picture.

``render_differentiable(params, key, spp, max_depth)`` renders the same samples as ``rt.render``
(the same ``sample_keys``, the same per-ray step ``trace.bounce``, in the same per-pixel loop
``trace.sample_image``), but every float of the scene is an input (:class:`SceneParams`) and
reverse-mode ``jax.grad`` of any loss on the image reaches all of them: sphere albedos,
``fuzz``, refraction indices, centres and radii, the sky's colours, and the camera
(``lookfrom``, ``lookat``, ``vfov``, ``focus_dist``, ``defocus_angle``).

Three differences from ``rt.render``, each for the gradient's sake, each a parameter of the
shared code rather than a copy of it:

* **A fixed number of bounces** (``trace.ray_color(..., differentiable=True)``). A
  ``while_loop`` has no reverse-mode derivative, so every path takes exactly ``max_depth``
  steps of a ``lax.scan``; a path that ended keeps its state and adds nothing. The image is the
  same; the work is ``max_depth`` segments per sample.
* **Memory bounded by checkpointing** (``trace.sample_image(..., checkpoint=True)``). Reverse
  mode keeps what each step needs for its derivative. Over samples that is a ``scan`` whose body
  is ``jax.checkpoint``-ed: only the image so far is stored per sample, and one sample's bounces
  are recomputed on the way back. Memory is then about one sample's paths, not ``spp`` of them.
* **A random choice carries its derivative** (``trace.bounce(..., differentiable=True)``).
  Glass reflects with probability ``R`` (Schlick) and refracts otherwise; which it does is a
  jump in the refraction index. Each material kind reports the chance of the option it took
  (``kinds.Scattered.chance``), and the path is weighted by ``chance / stop_gradient(chance)``:
  exactly 1, so the image does not change, but the gradient gains ``chance' / chance``, the
  score of the choice, and is an unbiased estimate of the derivative of the expected image. A
  new kind with a random choice needs nothing here.

**What it does not see: edges.** With the random numbers fixed, a sample's colour is a smooth
function of the parameters *until its ray crosses a silhouette*, where it jumps from the sphere
to what is behind it. Automatic differentiation differentiates the pieces, never the jump, so
the part of the derivative that comes from edges moving (a sphere growing, sliding, or the camera
turning, across the boundary between it and the sky) is missing. Where nothing on the image is
an edge (albedos, the sky, interiors), the gradient is right; where the picture changes by its
edges moving, it is not. Edge sampling (Li et al. 2018) adds the missing boundary integral by
sampling points on the silhouettes; reparameterisation (Loubet et al. 2019, as in Mitsuba 3)
moves the samples with the edges so the jump never happens inside an integral.
``render_differentiable(..., camera_edges=True)`` does the latter for the camera's turning and
zoom (see ``_warped``).

The scene is moved into the camera's frame as ``world.prepare`` does, but in float32 and traced
(``prepare`` works in float64 on the host, which ``grad`` cannot go through): for lesson-sized
scenes near the origin the difference is rounding.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import kinds as material_kinds
from . import rng
from .camera import Camera, get_ray, initialize
from .frames import to_frame
from .hittable import SHAPES
from .kinds import Materials
from .ray import Ray
from .scene import Scene
from .sky import Sky
from .trace import ray_color, sample_image, sample_keys
from .validate import prng_key, whole_at_least
from .vec import cross, dot
from .world import World, check_range, distinct_objects


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CameraParams:
    """The book camera's public settings as traced float32 arrays: ``lookfrom``, ``lookat``,
    ``vup: [3]``, ``vfov``, ``defocus_angle`` (degrees), ``focus_dist``. Static: the image size
    and ``defocus`` (whether rays start on the lens disk at all)."""

    lookfrom: jax.Array
    lookat: jax.Array
    vup: jax.Array
    vfov: jax.Array
    defocus_angle: jax.Array
    focus_dist: jax.Array
    image_width: int = dataclasses.field(metadata={"static": True})
    image_height: int = dataclasses.field(metadata={"static": True})
    defocus: bool = dataclasses.field(metadata={"static": True})


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SkyParams:
    """The sky's two colours ``bottom``, ``top: [3]`` (a constant sky has both equal)."""

    bottom: jax.Array
    top: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneParams:
    """Every float of a scene as one pytree: ``jax.grad`` of a loss returns one of these.

    ``camera``: :class:`CameraParams`; ``shapes``: the primitives in world coordinates, one
    struct of arrays per shape kind by its scene-file key (``shapes["spheres"].center: [n, 3]``,
    ``.radius: [n]``); ``materials``: one ``[n, ...]`` array per material parameter, by name
    (``"albedo"``, ``"fuzz"``, ``"refraction_index"``; a parameter a primitive's kind does not
    use holds a fill value and gets a zero gradient); ``sky``: :class:`SkyParams`. Static:
    ``kind``, each primitive's material code. Name one float with a dotted path:
    ``"camera.vfov"``, ``"spheres.center"``, ``"materials.albedo"``, ``"sky.top"``.
    """

    camera: CameraParams
    shapes: dict
    materials: dict
    sky: SkyParams
    kind: tuple[int, ...] = dataclasses.field(metadata={"static": True})

    def get(self, name: str) -> jax.Array:
        """The array a dotted ``name`` names (see the class docstring)."""
        group, field = _split(name, self)
        return getattr(group, field) if not isinstance(group, dict) else group[field]

    def replace(self, **changes) -> SceneParams:
        """A copy with the arrays named by dotted names replaced: ``p.replace(**{"camera.vfov":
        25.0})`` (values become arrays of the float type they replace)."""
        out = self
        for name, value in changes.items():
            head, field = name.split(".") if name.count(".") == 1 else (name, "")
            value = jnp.asarray(value, jnp.result_type(out.get(name)))  # checks the name
            if head == "materials":
                out = dataclasses.replace(out, materials={**out.materials, field: value})
            elif head in ("camera", "sky"):
                group = dataclasses.replace(getattr(out, head), **{field: value})
                out = dataclasses.replace(out, **{head: group})
            else:
                shape = dataclasses.replace(out.shapes[head], **{field: value})
                out = dataclasses.replace(out, shapes={**out.shapes, head: shape})
        return out

    def names(self) -> tuple[str, ...]:
        """Every dotted name this scene's parameters hold."""
        out = [f"camera.{f}" for f in CAMERA_FIELDS] + [f"sky.{f}" for f in ("bottom", "top")]
        for key, shape in self.shapes.items():
            out += [f"{key}.{f.name}" for f in dataclasses.fields(shape)]
        return tuple(out + [f"materials.{k}" for k in self.materials])


CAMERA_FIELDS = ("lookfrom", "lookat", "vup", "vfov", "defocus_angle", "focus_dist")


def _split(name: str, params: SceneParams):
    head, _, field = str(name).partition(".")
    group = {"camera": params.camera, "sky": params.sky, "materials": params.materials}.get(
        head, params.shapes.get(head)
    )
    ok = group is not None and (
        field in group
        if isinstance(group, dict)
        else field in {f.name for f in dataclasses.fields(group)}
    )
    if not ok or field in ("image_width", "image_height", "defocus"):
        raise ValueError(f"{name!r}: not a float of these parameters; they are {params.names()}")
    return group, field


def _f32(x) -> jax.Array:
    return jnp.asarray(x, jnp.float32)


def scene_params(scene: Scene, *, defocus: bool | None = None) -> SceneParams:
    """The floats of ``scene`` (its camera settings, its distinct primitives in world
    coordinates, their materials, its sky) as float32 :class:`SceneParams`. ``defocus``
    (static) defaults to ``defocus_angle > 0``; pass True to differentiate with respect to
    ``defocus_angle`` starting from 0."""
    c = scene.camera
    groups = {key: objects for key, objects in distinct_objects(scene).items() if objects}
    if not groups:
        raise ValueError("the scene has no primitives: nothing to differentiate")
    arrays = {key: SHAPES[key].to_arrays(objects) for key, objects in groups.items()}
    lookfrom = np.asarray(c.lookfrom, np.float64)
    for key, shape in arrays.items():  # too big for float32: refused, as rt.render does
        check_range(key, to_frame(shape, np.eye(3), lookfrom), jnp.float32, groups[key])
    shapes = {key: jax.tree.map(_f32, shape) for key, shape in arrays.items()}
    codes, params = material_kinds.pack(
        [o.material for objects in groups.values() for o in objects]
    )
    bottom, top = scene.sky.colors()
    camera = CameraParams(
        lookfrom=_f32(c.lookfrom), lookat=_f32(c.lookat), vup=_f32(c.vup), vfov=_f32(c.vfov),
        defocus_angle=_f32(c.defocus_angle), focus_dist=_f32(c.focus_dist),
        image_width=c.image_width, image_height=c.image_height,
        defocus=c.defocus_angle > 0 if defocus is None else bool(defocus),
    )  # fmt: skip
    return SceneParams(
        camera=camera,
        shapes=shapes,
        materials={k: _f32(v) for k, v in params.items()},
        sky=SkyParams(_f32(bottom), _f32(top)),
        kind=tuple(int(k) for k in codes),
    )


def camera_and_world(params: SceneParams) -> tuple[Camera, World]:
    """The book's camera (``initialize``, traced) and the world, both moved into the camera's
    frame (origin ``lookfrom``, axes ``u, v, w``) as ``world.prepare`` moves them, but traced,
    so the change of frame is differentiated too. Lambertian and metal bounces draw their random
    unit vectors in this frame, so the same key gives ``rt.render``'s samples."""
    c = params.camera
    camera = initialize(
        image_width=c.image_width, image_height=c.image_height, vfov=c.vfov,
        lookfrom=c.lookfrom, lookat=c.lookat, vup=c.vup,
        defocus_angle=c.defocus_angle, focus_dist=c.focus_dist, defocus=c.defocus,
    )  # fmt: skip
    rotation = jnp.stack([camera.u, camera.v, camera.w])  # rows u, v, w
    origin = camera.center
    codes = np.asarray(params.kind, np.int32)
    world = World(
        shapes=tuple(
            to_frame(params.shapes[key], rotation, origin) for key in SHAPES if key in params.shapes
        ),
        materials=Materials(jnp.asarray(codes), params.materials),
        sky=Sky(params.sky.bottom, params.sky.top, rotation[:, 1]),  # where the world's +y went
        kinds=material_kinds.present(codes),
    )
    return to_frame(camera, rotation, origin), world


def render_differentiable(
    params: SceneParams,
    key: jax.Array,
    samples_per_pixel: int,
    max_depth: int,
    *,
    checkpoint: bool = True,
    camera_edges: bool = False,
) -> jax.Array:
    """The linear image ``[H, W, 3]`` of ``params`` (in their float type, float32 unless they
    were cast), differentiable in every float.

    Sample ``s`` of pixel ``p`` draws from ``sample_keys(key, p, s)``, as ``rt.render`` does, so
    at the same scene the two agree up to rounding (this one changes frame in float32).
    ``samples_per_pixel`` and ``max_depth`` are static. ``checkpoint=False`` stores every
    sample's every bounce for the backward pass instead of recomputing them: faster, and memory
    grows with ``spp x max_depth`` (see ``gradient_memory``). ``camera_edges=True``: the image
    filtered by a tent over each pixel, whose gradient with respect to the camera's direction
    and zoom includes the edges (see ``_warped``; no defocus). Jit the caller (``jax.jit`` of a
    ``jax.value_and_grad``); this function is not jitted itself.
    """
    spp = whole_at_least("samples_per_pixel", samples_per_pixel)
    depth = whole_at_least("max_depth", max_depth)
    key = prng_key(key)
    if camera_edges:
        return _warped(params, key, spp, depth)
    camera, world = camera_and_world(params)
    width, height = camera.image_width, camera.image_height

    def sample(pixel, s):
        k_camera, k_path = sample_keys(key, pixel, s)
        ray = get_ray(camera, k_camera, pixel % width, pixel // width)
        return ray_color(world, k_path, ray, depth, differentiable=True)

    total = sample_image(sample, width * height, spp, checkpoint=checkpoint)
    return (total / spp).reshape(height, width, 3)


# --- a camera whose edges have a gradient ----------------------------------------------------


def _tent(t):
    """The tent filter ``max(0, 1 - |t|)``: a pixel's weight for a point ``t`` pixels away."""
    return jnp.maximum(0.0, 1.0 - jnp.abs(t))


def _pixel_to_direction(camera: Camera, ab):
    """The world direction through continuous pixel position ``ab = (a, b)`` (pixel ``(i, j)``'s
    centre at ``a = i, b = j``)."""
    return (
        camera.pixel00_loc
        + ab[0] * camera.pixel_delta_u
        + ab[1] * camera.pixel_delta_v
        - (camera.center)
    )


def _direction_to_pixel(camera: Camera, direction):
    """Where ``direction`` lands on the image plane, in continuous pixel coordinates."""
    # Solve a du + b dv + 1 p = s d for (a, b) by Cramer's rule (triple products; the
    # determinant and the scale s cancel in the ratios).
    du, dv, p = camera.pixel_delta_u, camera.pixel_delta_v, camera.pixel00_loc - camera.center
    depth = dot(du, cross(dv, direction))
    return jnp.stack([dot(direction, cross(dv, p)), dot(du, cross(direction, p))]) / depth


def _world_camera(c: CameraParams) -> Camera:
    """The pinhole camera of ``c`` in world coordinates."""
    return initialize(
        image_width=c.image_width, image_height=c.image_height, vfov=c.vfov,
        lookfrom=c.lookfrom, lookat=c.lookat, vup=c.vup, defocus=False,
    )  # fmt: skip


def _warped(params: SceneParams, key: jax.Array, spp: int, depth: int) -> jax.Array:
    """The image ``[H, W, 3]`` filtered by a tent over each pixel, whose gradient with respect
    to the camera's *direction and zoom* (``lookat``, ``vup``, ``vfov``) includes the edges
    (``render_differentiable(..., camera_edges=True)``).

    Turning or zooming a camera about a fixed ``lookfrom`` moves no ray relative to the scene:
    the same rays land on other pixels. So the rays are drawn from the camera with its
    gradient stopped (one jittered ray per pixel-sized cell ``x'``, direction ``d``), traced
    with no camera gradient at all, and each is splatted onto the pixels ``c`` near where ``d``
    falls in the live camera, ``x = H(x')`` (a homography), with weight
    ``k(x - c) |det dH/dx'|`` (``k`` the tent). The weights move continuously as the camera
    turns, edges and all. This is
    reparameterisation (Loubet et al. 2019) for the one motion that needs no knowledge of the
    scene; moving ``lookfrom`` (parallax) or the balls would need the general method, so here
    their gradients are the per-sample ones of ``render_differentiable``. Needs no defocus.
    """
    if params.camera.defocus:
        raise ValueError(
            "camera_edges: a camera with defocus moves its rays; use scene_params(..., "
            "defocus=False)"
        )
    fixed = dataclasses.replace(params, camera=jax.lax.stop_gradient(params.camera))
    kernel_camera, world = camera_and_world(fixed)  # the world's floats keep their gradients
    c = params.camera
    live, still = _world_camera(params.camera), _world_camera(fixed.camera)
    width, height = c.image_width, c.image_height
    # Sample cells cover the image and a border one pixel wide: a pixel's tent reaches that far.
    cells_w, cells_h = width + 2, height + 2

    def warp(ab):
        return _direction_to_pixel(live, _pixel_to_direction(still, ab))

    def sample(cell, s):
        k_camera, k_path = sample_keys(key, cell, s)
        jitter = rng.uniform(k_camera, 2, world.dtype) - 0.5
        ab = jnp.stack([cell % cells_w - 1, cell // cells_w - 1]).astype(world.dtype) + jitter
        direction = (
            kernel_camera.pixel00_loc
            + ab[0] * kernel_camera.pixel_delta_u
            + ab[1] * kernel_camera.pixel_delta_v
            - kernel_camera.center
        )
        ray = Ray(kernel_camera.center, direction)
        radiance = ray_color(world, k_path, ray, depth, differentiable=True)
        moved = warp(ab)
        jacobian = jnp.abs(jnp.linalg.det(jax.jacfwd(warp)(ab)))
        # Splat onto the four pixels whose tents cover the moved point: their weights sum to 1,
        # so where the picture is flat the camera's gradient cancels exactly.
        corner = jnp.floor(jax.lax.stop_gradient(moved)).astype(jnp.int32)
        i = corner[0] + jnp.array([0, 1, 0, 1])
        j = corner[1] + jnp.array([0, 0, 1, 1])
        weight = _tent(moved[0] - i) * _tent(moved[1] - j) * jacobian
        inside = (i >= 0) & (i < width) & (j >= 0) & (j < height)
        target = jnp.where(inside, j * width + i, width * height)  # outside: dropped
        return target, weight[:, None] * radiance

    total = sample_image(sample, cells_w * cells_h, spp, checkpoint=True, splat=width * height)
    return (total / spp).reshape(height, width, 3)


# --- memory -----------------------------------------------------------------------------------


class GradientMemory(NamedTuple):
    """XLA's own account of one compiled gradient (``Compiled.memory_analysis()``), in bytes:
    ``temp``, the scratch the computation needs at its peak; ``arguments`` and ``outputs``."""

    temp: int
    arguments: int
    outputs: int

    @property
    def total_mib(self) -> float:
        return (self.temp + self.arguments + self.outputs) / 2**20


def gradient_memory(
    params: SceneParams, samples_per_pixel: int, max_depth: int, *, checkpoint: bool = True
) -> GradientMemory:
    """The memory of ``jax.grad`` of a mean-squared loss through ``render_differentiable`` at
    ``params``' image size, from the compiled program's ``memory_analysis()`` (compiles; does
    not run)."""

    def loss(p, key, target):
        image = render_differentiable(p, key, samples_per_pixel, max_depth, checkpoint=checkpoint)
        return jnp.mean((image - target) ** 2)

    target = jax.ShapeDtypeStruct(
        (params.camera.image_height, params.camera.image_width, 3), jnp.float32
    )
    compiled = jax.jit(jax.grad(loss)).lower(params, jax.random.key(0), target).compile()
    stats = compiled.memory_analysis()
    return GradientMemory(
        int(stats.temp_size_in_bytes),
        int(stats.argument_size_in_bytes),
        int(stats.output_size_in_bytes),
    )


def main(argv=None) -> int:
    """``python -m raytrace.differentiable --memory``: the gradient's memory at 200x112,
    16 spp, depth 8 (the lesson scene), with and without checkpointing."""
    import argparse

    from .scene import builtin_scene

    parser = argparse.ArgumentParser(prog="python -m raytrace.differentiable")
    parser.add_argument("--memory", action="store_true", help="print the gradient's memory")
    args = parser.parse_args(argv)
    if not args.memory:
        parser.print_help()
        return 0
    params = scene_params(builtin_scene("lesson_camera").with_camera(image_width=200))
    c = params.camera
    for checkpoint in (True, False):
        m = gradient_memory(params, 16, 8, checkpoint=checkpoint)
        print(
            f"grad of a loss on a {c.image_width}x{c.image_height} render, 16 spp, depth 8, "
            f"checkpoint={checkpoint}: {m.temp / 2**20:.0f} MiB scratch, "
            f"{m.total_mib:.0f} MiB in all (XLA memory_analysis of the compiled gradient)"
        )
    return 0


__all__ = [
    "CAMERA_FIELDS",
    "CameraParams",
    "GradientMemory",
    "SceneParams",
    "SkyParams",
    "camera_and_world",
    "gradient_memory",
    "render_differentiable",
    "scene_params",
]


if __name__ == "__main__":
    raise SystemExit(main())
