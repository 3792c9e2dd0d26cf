"""The renderer: every pixel, every sample, as a wavefront of paths.

The readable way to render is ``vmap(ray_color)`` over pixels and samples (``render_per_ray``
below). It is slow: a vmapped ``while_loop`` runs until its *slowest* lane ends, and in every batch
a few glass or metal paths bounce to ``max_depth`` while most end after two or three segments.

The wavefront keeps a fixed set of ``lanes`` paths in flight. Each step traces one segment of
every lane with the shared per-ray physics (``trace.bounce``, vmapped); a lane whose path ended
adds its radiance to its pixel and immediately takes the next sample in line, starting a fresh
camera ray. No lane waits for another, memory is ``lanes`` paths plus the image whatever the sample
count, and the work is proportional to the segments actually traced.

Samples are numbered ``s = sample * P + pixel`` (``P`` pixels, row 0 the top), and every sample's
random numbers come from ``trace.sample_keys(key, pixel, sample)``, so the image depends only on
the key, not on the schedule: the same key gives the same image bit for bit, and
``render_per_ray`` computes the same samples.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp

from .camera import Camera, get_ray
from .scene import Scene
from .trace import ray_color, sample_keys
from .validate import render_counts, whole_at_least
from .wavefront import (
    DEFAULT_LANES,
    LANES_BY_PLATFORM,
    Progress,
    RenderStats,
    default_lanes,
    default_shards,
    trace_prepared,
)
from .world import World, prepare


def render_prepared(
    camera: Camera,
    world: World,
    key: jax.Array,
    samples_per_pixel: int,
    max_depth: int,
    *,
    lanes: int | None = None,
    progress: Callable[[Progress], None] | None = None,
    batched: bool = False,
    shards: int | None = None,
    keys: jax.Array | None = None,
    slots: int | None = None,
) -> tuple[jax.Array, RenderStats]:
    """Render an already prepared ``(camera, world)``; see ``render``."""
    if not batched:  # one camera is a batch of one
        camera = jax.tree.map(lambda x: x[None], camera)
    n_cameras = camera.center.shape[0]
    if keys is not None:
        if not batched or jnp.shape(keys) != (n_cameras,):
            raise ValueError(
                "keys needs batched=True and one key per camera (shape [B]), got shape "
                f"{jnp.shape(keys)} for {n_cameras} cameras"
            )
    elif batched:
        keys = jax.vmap(lambda b: jax.random.fold_in(key, b))(jnp.arange(n_cameras))
    else:
        keys = key[None]
    image, stats = trace_prepared(
        camera, world, keys, samples_per_pixel, max_depth, lanes=lanes, progress=progress,
        shards=shards, slots=slots,
    )  # fmt: skip
    return (image if batched else image[0]), stats


def render(
    camera: Camera | None,
    scene: Scene,
    key: jax.Array,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    precision: str = "float32",
    lanes: int | None = None,
    progress: Callable[[Progress], None] | None = None,
    naive: bool = False,
) -> jax.Array:
    """Render ``scene`` through ``camera`` to a linear float32 image ``[H, W, 3]`` (row 0 the top).

    ``camera`` is a :class:`Camera` from ``initialize`` (``None``: the scene's own settings,
    computed in float64); ``samples_per_pixel`` and ``max_depth`` default to the scene's. The
    scene is moved into the camera's frame in float64 first (``world.prepare``), then traced in
    ``precision`` ("float32" or "float64"). The same key gives the same image bit for bit.
    ``naive=True`` renders without raytrace's float32 defences (see ``world.prepare``).
    """
    return render_with_stats(
        camera,
        scene,
        key,
        samples_per_pixel,
        max_depth,
        precision=precision,
        lanes=lanes,
        progress=progress,
        naive=naive,
    )[0]


def render_with_stats(
    camera,
    scene,
    key,
    samples_per_pixel=None,
    max_depth=None,
    *,
    precision="float32",
    lanes=None,
    progress=None,
    naive=False,
    shards=None,
    specialise=True,
) -> tuple[jax.Array, RenderStats]:
    """``render``, also returning a :class:`RenderStats` (seconds, ray segments, samples).
    ``shards`` (default: every device) is how many wavefronts run side by side;
    ``specialise=False`` uses the general kernel (see ``world.prepare``)."""
    spp, depth = render_counts(scene, samples_per_pixel, max_depth)
    if precision not in ("float32", "float64"):
        raise ValueError(f"precision must be 'float32' or 'float64', got {precision!r}")
    with jax.enable_x64(precision == "float64"):
        kernel_camera, world = prepare(
            scene, camera, dtype=jnp.dtype(precision), naive=naive, specialise=specialise
        )
        return render_prepared(
            kernel_camera, world, key, spp, depth, lanes=lanes, progress=progress, shards=shards
        )


def render_batch(
    cameras: Camera,
    scene: Scene,
    key: jax.Array,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    lanes: int | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> jax.Array:
    """Render one scene through a stack of cameras (leading axis ``B``, one image size) in one
    jitted call: ``[B, H, W, 3]``. Camera ``b`` draws from ``fold_in(key, b)``."""
    spp, depth = render_counts(scene, samples_per_pixel, max_depth)
    kernel_camera, world = prepare(scene, cameras)
    return render_prepared(
        kernel_camera, world, key, spp, depth, lanes=lanes, progress=progress, batched=True
    )[0]


def render_per_ray(
    camera: Camera | None, scene: Scene, key, samples_per_pixel=None, max_depth=None
):
    """The teaching renderer: ``vmap`` of ``ray_color`` over every pixel, looped over samples.

    Same samples, same image as ``render`` (up to float summation order), but every vmapped batch
    runs as long as its longest path: use it to read, not to render.
    """
    spp, depth = render_counts(scene, samples_per_pixel, max_depth)
    kernel_camera, world = prepare(scene, camera)
    return _render_per_ray(kernel_camera, world, key, spp, depth)


def render_per_ray_compiled(scene: Scene, samples_per_pixel: int, max_depth: int, camera=None):
    """``(run, compile_seconds)``: ``render_per_ray`` compiled ahead of time for these sizes, and
    ``run(key) -> image``, so a benchmark can time compiling and tracing apart."""
    spp = whole_at_least("samples_per_pixel", samples_per_pixel)
    depth = whole_at_least("max_depth", max_depth)
    kernel_camera, world = prepare(scene, camera)
    t0 = time.perf_counter()
    compiled = _render_per_ray.lower(kernel_camera, world, jax.random.key(0), spp, depth).compile()
    compile_seconds = time.perf_counter() - t0

    def run(key):
        return compiled(kernel_camera, world, key, depth).block_until_ready()

    return run, compile_seconds


@functools.partial(jax.jit, static_argnames=("spp",))
def _render_per_ray(camera, world, key, spp, max_depth):
    width, height = camera.image_width, camera.image_height
    pixel = jnp.arange(width * height)

    def one_sample(pixel, sample):
        k_camera, k_path = sample_keys(key, pixel, sample)
        ray = get_ray(camera, k_camera, pixel % width, pixel // width)
        return ray_color(world, k_path, ray, max_depth)

    def add_sample(total, sample):
        return total + jax.vmap(one_sample, in_axes=(0, None))(pixel, sample), None

    total, _ = jax.lax.scan(
        add_sample, jnp.zeros((width * height, 3), world.dtype), jnp.arange(spp)
    )
    return (total / spp).reshape(height, width, 3).astype(jnp.float32)


__all__ = [
    "DEFAULT_LANES",
    "LANES_BY_PLATFORM",
    "Progress",
    "RenderStats",
    "default_lanes",
    "default_shards",
    "render",
    "render_batch",
    "render_per_ray",
    "render_prepared",
    "render_with_stats",
]
