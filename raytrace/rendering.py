"""The render API: an image (``render``) and an image with its figures (``render_with_stats``).

A batch of cameras is ``batch.render_batch`` and the differentiable render
``differentiable.render_differentiable``; all of them trace the same samples with the same per-ray
step (``trace.bounce``). Everything a render can vary is an option of these two functions:

* ``renderer``: ``"wavefront"`` (the default: ``wavefront``, lanes refilled as paths end) or
  ``"per_ray"``, the teaching renderer: ``trace.sample_image``'s ``vmap`` of ``ray_color`` over
  every pixel, one pass per sample number. Both draw every sample's numbers from
  ``trace.sample_keys``, so they render the same image (up to float summation order); the
  readable one runs every vmapped pass as long as its longest path (lesson 07 measures it);
* ``precision`` (``"float32"``, ``"float64"``), ``naive`` (the book's float-naive tests, see
  ``world.prepare``), ``specialise=False`` (the kernel for every material kind and defocus),
  ``clusters=False`` (brute force: every ray tests every sphere, see ``accel``);
* ``lanes``, ``shards``, ``progress``: the wavefront's size, devices, and a progress callback.

The scene is moved into the camera's frame in float64 first (``world.prepare``), then traced.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp

from .accel import without_clusters
from .camera import Camera, get_ray
from .scene import Scene
from .trace import path_radiance, sample_image, sample_keys
from .validate import prng_key, render_counts, samples_limit
from .wavefront import Progress, RenderStats, trace_prepared
from .world import World, prepare

RENDERERS = ("wavefront", "per_ray")
PRECISIONS = ("float32", "float64")


def render(
    camera: Camera | None,
    scene: Scene,
    key: jax.Array,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    **options,
) -> jax.Array:
    """Render ``scene`` through ``camera`` to a linear float32 image ``[H, W, 3]`` (row 0 the top).

    ``camera`` is a :class:`Camera` from ``initialize`` (``None``: the scene's own settings,
    computed in float64); ``samples_per_pixel`` and ``max_depth`` default to the scene's. The
    same key gives the same image bit for bit. ``options``: see ``render_with_stats``.
    """
    return render_with_stats(camera, scene, key, samples_per_pixel, max_depth, **options)[0]


def render_with_stats(
    camera: Camera | None,
    scene: Scene,
    key: jax.Array,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    renderer: str = "wavefront",
    precision: str = "float32",
    naive: bool = False,
    specialise: bool = True,
    clusters: bool = True,
    lanes: int | None = None,
    shards: int | None = None,
    progress: Callable[[Progress], None] | bool | None = None,
) -> tuple[jax.Array, RenderStats]:
    """``render``, also returning a :class:`RenderStats`: seconds of tracing and of compiling
    (apart), ray segments traced, samples. The options are described in the module docstring;
    ``lanes``, ``shards`` and ``progress`` are the wavefront's."""
    spp, depth = render_counts(scene, samples_per_pixel, max_depth)
    key = prng_key(key)
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be 'float32' or 'float64', got {precision!r}")
    if renderer not in RENDERERS:
        raise ValueError(f"renderer must be 'wavefront' or 'per_ray', got {renderer!r}")
    with jax.enable_x64(precision == "float64"):
        kernel_camera, world = prepare(
            scene, camera, dtype=jnp.dtype(precision), naive=naive, specialise=specialise
        )
        if not clusters:
            world = without_clusters(world)
        if renderer == "per_ray":
            if lanes is not None or shards is not None or progress:
                raise ValueError("lanes, shards and progress are the wavefront renderer's")
            return per_ray(kernel_camera, world, key, spp, depth)
        image, stats = trace_prepared(
            jax.tree.map(lambda x: x[None], kernel_camera), world, key[None], spp, depth,
            lanes=lanes, progress=progress, shards=shards,
        )  # fmt: skip
        return image[0], stats


def per_ray(
    camera: Camera, world: World, key: jax.Array, samples_per_pixel: int, max_depth: int
) -> tuple[jax.Array, RenderStats]:
    """The teaching renderer on a prepared ``(camera, world)``: ``(image [H, W, 3], stats)``.
    It is compiled ahead of time, so that the figures keep compiling and tracing apart (a second
    render of the same sizes compiles nothing)."""
    total = samples_limit(1, camera.image_width, camera.image_height, samples_per_pixel)
    args = (camera, world, key, jnp.int32(0), jnp.int32(max_depth))
    t0 = time.perf_counter()
    run = functools.partial(per_ray_image, samples_per_pixel=samples_per_pixel)
    if not jax.config.jax_disable_jit:
        run = per_ray_image.lower(*args, samples_per_pixel=samples_per_pixel).compile()
    compile_seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    image, segments = run(*args)
    image.block_until_ready()
    stats = RenderStats(time.perf_counter() - t0, int(segments), total, compile_seconds)
    return image, stats


@functools.partial(jax.jit, static_argnames=("samples_per_pixel",))
def per_ray_image(camera, world, key, first_sample, max_depth, *, samples_per_pixel):
    """``(image [H, W, 3], segments)`` of the readable renderer: ``trace.sample_image`` of
    ``ray_color`` over every pixel, sample numbers ``first_sample, first_sample + 1, ...``
    (traced: the live camera adds one pass at a time without recompiling), jitted once per
    image size and sample count."""
    width, height = camera.image_width, camera.image_height

    def sample(pixel, s):
        k_camera, k_path = sample_keys(key, pixel, s)
        ray = get_ray(camera, k_camera, pixel % width, pixel // width)
        return path_radiance(world, k_path, ray, max_depth)

    total, segments = sample_image(
        sample, width * height, samples_per_pixel, first_sample=first_sample
    )
    image = (total / samples_per_pixel).reshape(height, width, 3).astype(jnp.float32)
    return image, jnp.sum(segments.astype(jnp.float32))


__all__ = ["PRECISIONS", "RENDERERS", "per_ray", "per_ray_image", "render", "render_with_stats"]
