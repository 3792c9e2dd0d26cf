"""A renderer that ``jax.grad`` goes through: the gradient of a picture.

``render_differentiable(params, key, spp, max_depth)`` renders the same samples as ``rt.render``
(the same ``sample_keys``, the same per-ray physics), but every float of the scene is an input
(:class:`SceneParams`) and reverse-mode ``jax.grad`` of any loss on the image reaches all of them:
sphere albedos, ``fuzz``, refraction indices, centres and radii, the sky's colours, and the camera
(``lookfrom``, ``lookat``, ``vfov``, ``focus_dist``, ``defocus_angle``).

Three differences from ``rt.render``, each for the gradient's sake:

* **A fixed number of bounces.** A ``while_loop`` has no reverse-mode derivative, so every path
  takes exactly ``max_depth`` steps of a ``lax.scan``; a path that ended keeps its state and adds
  nothing. The image is the same; the work is ``max_depth`` segments per sample.
* **Memory bounded by checkpointing.** Reverse mode keeps what each step needs for its
  derivative. Over samples that is a ``scan`` whose body is ``jax.checkpoint``-ed: only the image
  so far is stored per sample, and one sample's bounces are recomputed on the way back, each
  bounce checkpointed again. Memory is then about one sample's paths, not ``spp`` of them.
* **The Fresnel choice carries its derivative.** Glass reflects with probability ``R``
  (Schlick) and refracts otherwise; which it does is a jump in the refraction index. The path is
  weighted by ``R / stop_gradient(R)`` (or ``(1 - R) / stop_gradient(1 - R)``): the weight is
  exactly 1, so the image does not change, but the gradient gains ``R' / R``, the score of the
  choice, and is an unbiased estimate of the derivative of the expected image.

**What it does not see: edges.** With the random numbers fixed, a sample's colour is a smooth
function of the parameters *until its ray crosses a silhouette*, where it jumps from the sphere
to what is behind it. Automatic differentiation differentiates the pieces, never the jump, so
the part of the derivative that comes from edges moving (a sphere growing, sliding, or the camera
turning, across the boundary between it and the sky) is missing. Where nothing on the image is
an edge (albedos, the sky, interiors), the gradient is right; where the picture changes by its
edges moving, it is not. Edge sampling (Li et al. 2018) adds the missing boundary integral by
sampling points on the silhouettes; reparameterisation (Loubet et al. 2019, as in Mitsuba 3)
moves the samples with the edges so the jump never happens inside an integral.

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

from . import frames
from . import kinds as material_kinds
from .camera import Camera, get_ray, initialize
from .hittable import SHAPES, Interval
from .kinds import Materials, emitted, scatter
from .material import reflectance
from .ray import Ray
from .scene import ConstantSky, Scene
from .sky import Sky, sky_color
from .trace import Path, camera_path, sample_keys
from .vec import cross, dot, unit
from .world import World, distinct_objects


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
    shapes = {
        key: jax.tree.map(_f32, SHAPES[key].to_arrays(objects)) for key, objects in groups.items()
    }
    codes, params = material_kinds.pack(
        [o.material for objects in groups.values() for o in objects]
    )
    if isinstance(scene.sky, ConstantSky):
        bottom = top = scene.sky.color
    else:
        bottom, top = scene.sky.bottom, scene.sky.top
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


def _to_frame(obj, rotation, origin):
    """``frames.to_frame`` in traced jnp: points move and turn, vectors turn, scalars stay."""
    changes = {}
    for f in dataclasses.fields(obj):
        if f.metadata.get("static"):
            continue
        x, kind = getattr(obj, f.name), frames.frame_of(type(obj), f.name)
        if kind == frames.POINT:
            x = (x - origin) @ rotation.T
        elif kind == frames.VECTOR:
            x = x @ rotation.T
        changes[f.name] = x
    return dataclasses.replace(obj, **changes)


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
            _to_frame(params.shapes[key], rotation, origin)
            for key in SHAPES
            if key in params.shapes
        ),
        materials=Materials(jnp.asarray(codes), params.materials),
        sky=Sky(params.sky.bottom, params.sky.top, rotation[:, 1]),  # where the world's +y went
        kinds=material_kinds.present(codes),
    )
    return _to_frame(camera, rotation, origin), world


def fresnel_weight(world: World, rec, direction, refracted) -> jax.Array:
    """``R / sg(R)`` where glass reflected, ``(1 - R) / sg(1 - R)`` where it refracted (``R``
    the chance of reflecting: 1 under total internal reflection, else Schlick's): exactly 1 in
    value, with the derivative of the choice, ``R' / R`` or ``-R' / (1 - R)``."""
    index = jnp.maximum(rec.index, 0)
    ri_material = world.materials.params["refraction_index"][index]
    ri = jnp.where(rec.front_face, 1.0 / ri_material, ri_material)
    cos_theta = jnp.minimum(dot(-unit(direction), rec.normal), 1.0)
    sin_theta = jnp.sqrt(jnp.maximum(0.0, 1.0 - cos_theta * cos_theta))
    p_reflect = jnp.where(ri * sin_theta > 1.0, 1.0, reflectance(cos_theta, ri))
    p = jnp.where(refracted, 1.0 - p_reflect, p_reflect)
    # Clamped so the branch never taken has no 0/0 (and no NaN in its zero cotangent).
    return p / jax.lax.stop_gradient(jnp.maximum(p, 1e-12))


def bounce_differentiable(world: World, key: jax.Array, path: Path):
    """``trace.bounce``, step for step, with the derivative of the Fresnel choice added (see
    ``fresnel_weight``): ``(next_path, radiance, done)`` for one path."""
    rec = world.nearest(world.shapes, path.ray, Interval(), path.leaving, path.inside, False)
    sky = path.throughput * sky_color(world.sky, path.ray.direction)
    out = scatter(key, world.materials, path.ray.direction, rec, world.kinds)
    attenuation = out.attenuation
    if "dielectric" in world.kinds:  # static: a scene without glass computes none of this
        glass = world.materials.kind[jnp.maximum(rec.index, 0)] == material_kinds.code("dielectric")
        weight = fresnel_weight(world, rec, path.ray.direction, out.refracted)
        attenuation = attenuation * jnp.where(glass, weight, 1.0)
    depth = path.depth - 1
    done = ~rec.hit | ~out.scattered | (depth <= 0)
    light = emitted(world.materials, rec, world.kinds)
    surface = jnp.zeros_like(sky) if light is None else path.throughput * light
    radiance = jnp.where(rec.hit, surface, sky)
    inside_next = ~rec.front_face ^ out.refracted
    next_path = Path(
        Ray(rec.p, out.direction), rec.index, inside_next, path.throughput * attenuation, depth
    )
    return next_path, radiance, done


def ray_color_fixed(world: World, key: jax.Array, ray: Ray, max_depth: int) -> jax.Array:
    """``trace.ray_color`` as a ``scan`` of exactly ``max_depth`` bounces (bounce ``b`` with
    ``fold_in(key, b)``, as there): ``[3]``. A path that ended is carried unchanged and adds
    nothing."""

    def step(carry, b):
        path, radiance, alive = carry
        next_path, gathered, done = bounce_differentiable(world, jax.random.fold_in(key, b), path)
        radiance = radiance + jnp.where(alive, gathered, 0.0)
        keep = alive & ~done
        path = jax.tree.map(lambda new, old: jnp.where(keep, new, old), next_path, path)
        return (path, radiance, keep), None

    start = (camera_path(ray, max_depth), jnp.zeros_like(ray.direction), jnp.bool_(True))
    (_, radiance, _), _ = jax.lax.scan(step, start, jnp.arange(max_depth, dtype=jnp.int32))
    return radiance


def render_differentiable(
    params: SceneParams,
    key: jax.Array,
    samples_per_pixel: int,
    max_depth: int,
    *,
    checkpoint: bool = True,
) -> jax.Array:
    """The linear image ``[H, W, 3]`` of ``params`` (in their float type, float32 unless they
    were cast), differentiable in every float.

    Sample ``s`` of pixel ``p`` draws from ``sample_keys(key, p, s)``, as ``rt.render`` does, so
    at the same scene the two agree up to rounding (this one changes frame in float32).
    ``samples_per_pixel`` and ``max_depth`` are static. ``checkpoint=False`` stores every
    sample's every bounce for the backward pass instead of recomputing them: faster, and memory
    grows with ``spp x max_depth`` (see ``gradient_memory``). Jit the caller (``jax.jit`` of a
    ``jax.value_and_grad``); this function is not jitted itself.
    """
    spp, depth = _counts(samples_per_pixel, max_depth)
    camera, world = camera_and_world(params)
    width, height = camera.image_width, camera.image_height
    pixel = jnp.arange(width * height, dtype=jnp.int32)

    def one_sample(pixel, sample):
        k_camera, k_path = sample_keys(key, pixel, sample)
        ray = get_ray(camera, k_camera, pixel % width, pixel // width)
        return ray_color_fixed(world, k_path, ray, depth)

    def add_sample(total, sample):
        return total + jax.vmap(one_sample, in_axes=(0, None))(pixel, sample), None

    if checkpoint:
        add_sample = jax.checkpoint(add_sample)
    total, _ = jax.lax.scan(
        add_sample,
        jnp.zeros((width * height, 3), world.dtype),
        jnp.arange(spp, dtype=jnp.int32),
    )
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


def render_warped(
    params: SceneParams, key: jax.Array, samples_per_pixel: int, max_depth: int
) -> jax.Array:
    """The image ``[H, W, 3]`` filtered by a tent over each pixel, whose gradient with respect
    to the camera's *direction and zoom* (``lookat``, ``vup``, ``vfov``) includes the edges.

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
    spp, depth = _counts(samples_per_pixel, max_depth)
    if params.camera.defocus:
        raise ValueError("render_warped: a camera with defocus moves its rays; use defocus=False")
    fixed = dataclasses.replace(params, camera=jax.lax.stop_gradient(params.camera))
    kernel_camera, world = camera_and_world(fixed)  # the world's floats keep their gradients
    c = params.camera
    live, still = _world_camera(params.camera), _world_camera(fixed.camera)
    width, height = c.image_width, c.image_height
    # Sample cells cover the image and a border one pixel wide: a pixel's tent reaches that far.
    cells_w, cells_h = width + 2, height + 2
    cell = jnp.arange(cells_w * cells_h, dtype=jnp.int32)

    def warp(ab):
        return _direction_to_pixel(live, _pixel_to_direction(still, ab))

    def one_sample(cell, sample):
        k_camera, k_path = sample_keys(key, cell, sample)
        jitter = jax.random.uniform(k_camera, (2,), world.dtype) - 0.5
        ab = jnp.stack([cell % cells_w - 1, cell // cells_w - 1]).astype(world.dtype) + jitter
        direction = (
            kernel_camera.pixel00_loc
            + ab[0] * kernel_camera.pixel_delta_u
            + ab[1] * kernel_camera.pixel_delta_v
            - kernel_camera.center
        )
        radiance = ray_color_fixed(world, k_path, Ray(kernel_camera.center, direction), depth)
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

    def add_sample(total, sample):
        target, contribution = jax.vmap(one_sample, in_axes=(0, None))(cell, sample)
        total = total.at[target.reshape(-1)].add(contribution.reshape(-1, 3), mode="drop")
        return total, None

    total, _ = jax.lax.scan(
        jax.checkpoint(add_sample),
        jnp.zeros((width * height, 3), world.dtype),
        jnp.arange(spp, dtype=jnp.int32),
    )
    return (total / spp).reshape(height, width, 3)


def _counts(spp, depth) -> tuple[int, int]:
    for name, value in (("samples_per_pixel", spp), ("max_depth", depth)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    return int(spp), int(depth)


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
    "bounce_differentiable",
    "camera_and_world",
    "fresnel_weight",
    "gradient_memory",
    "ray_color_fixed",
    "render_differentiable",
    "render_warped",
    "scene_params",
]


if __name__ == "__main__":
    raise SystemExit(main())
