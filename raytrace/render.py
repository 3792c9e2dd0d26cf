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
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .camera import Camera, get_ray
from .progress import resolve as resolve_progress
from .scene import Scene
from .trace import Path, bounce, camera_path, ray_color, sample_keys
from .validate import render_counts, whole_at_least
from .world import World, prepare

DEFAULT_LANES = 1024
"""Paths in flight per device on a CPU: enough to fill its vector units, few enough that a
step's arrays stay in its caches (4,096 lanes ran slower, measured)."""

LANES_BY_PLATFORM = {"cpu": DEFAULT_LANES, "gpu": 2**18, "cuda": 2**18, "rocm": 2**18}
"""A GPU hides its memory latency with many threads: it wants 10^5-10^6 paths in flight."""

REFILL_SHARES = (0.5,)
"""How many camera rays a step may build, as shares of its lanes (see ``_step``). Paths on the
book's scenes last 2-3 segments, so about 1 lane in 2.7 ends per step, and at most half of
them end in 97% of steps on ``lesson_camera`` (89% on the cover). Measured with
``benchmarks/profile_step.py --steps-only``: half the lanes takes 12-17% off a step of
``lesson_camera`` (a quarter and a half: no better); with defocus (the cover) the compacted
build was 2-8% slower than one per lane, so a defocus camera keeps one per lane."""


def default_lanes(platform: str | None = None) -> int:
    """Paths in flight per device for ``platform`` (default: JAX's default backend)."""
    return LANES_BY_PLATFORM.get(platform or jax.default_backend(), DEFAULT_LANES)


class Progress(NamedTuple):
    """What a progress callback is told between kernel calls."""

    samples_done: int
    samples_total: int
    segments: int  # ray segments traced so far
    seconds: float  # since tracing started (after compilation)


class Wavefront(NamedTuple):
    """One shard's state: ``lanes`` paths in flight and the image being accumulated.

    A shard traces the samples ``s = k * n_shards + shard`` for ``k = 0, 1, ...``; with one
    device there is one shard and ``s = k``. Sample ``s`` is pixel ``s % P`` of camera
    ``(s // P) % B``, that camera's sample number ``s // (P B)`` (``P`` pixels, ``B`` cameras).
    """

    sample: jax.Array  # [lanes] int32: k of each lane's sample (>= the shard's total: idle)
    path: Path  # [lanes] paths
    k_path: jax.Array  # [lanes, ...] raw key data of the paths' bounces (see _start_paths)
    bounces: jax.Array  # [lanes] int32: segments traced so far on this path
    next_sample: jax.Array  # int32: the first k not yet started
    finished: jax.Array  # int32: samples completed
    segments: jax.Array  # float32: ray segments traced (for rays/s)
    image: jax.Array  # [B * P, 3]: the sum of finished samples' radiance


class _Plan(NamedTuple):
    """What a shard's functions share: its sizes and the render's keys (one per camera)."""

    total: jax.Array  # samples in this shard
    shard: jax.Array
    n_shards: int
    max_depth: jax.Array
    key_data: jax.Array  # [B, ...]: the cameras' keys as raw data (see keys())
    impl: str
    slots: tuple[int, ...]  # how many camera rays a step may build (see _step), ascending

    def keys(self) -> jax.Array:
        # Rewrapped where they are used: a key array that crosses into shard_map or a loop is
        # taken by the key-reuse checker as consumed, though it is only ever folded.
        return jax.random.wrap_key_data(self.key_data, impl=self.impl)


def _n_pixels(camera: Camera) -> int:
    return camera.image_width * camera.image_height


def _camera_rays(camera: Camera, plan: _Plan, k):
    """The camera rays and path keys of the shard's sample numbers ``k: [n]``."""
    n_pixels, n_cameras = _n_pixels(camera), camera.center.shape[0]
    sample = k * plan.n_shards + plan.shard
    pixel, rest = sample % n_pixels, sample // n_pixels
    i, j = pixel % camera.image_width, pixel // camera.image_width
    if n_cameras == 1:  # one camera for every lane: no gathers
        one = jax.tree.map(lambda x: x[0], camera)
        k_camera, k_path = jax.vmap(sample_keys, in_axes=(None, 0, 0))(plan.keys()[0], pixel, rest)
        ray = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(one, k_camera, i, j)
    else:
        b = rest % n_cameras
        k_camera, k_path = jax.vmap(sample_keys)(plan.keys()[b], pixel, rest // n_cameras)
        lane_camera = jax.tree.map(lambda x: x[b], camera)  # each lane's own camera
        ray = jax.vmap(get_ray)(lane_camera, k_camera, i, j)
    return ray, jax.random.key_data(k_path)


def _start_paths(camera: Camera, plan: _Plan, k):
    """Camera paths for the shard's sample numbers ``k: [n]``, and their keys' raw data."""
    ray, k_path = _camera_rays(camera, plan, k)
    return jax.vmap(camera_path, in_axes=(0, None))(ray, plan.max_depth), k_path


def _select(mask, a, b):
    return jax.tree.map(
        lambda x, y: jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y), a, b
    )


def _plan(
    camera: Camera, key_data, impl, spp, max_depth, shard, n_shards: int, slots: tuple
) -> _Plan:
    total = spp * _n_pixels(camera) * camera.center.shape[0]
    return _Plan(
        (total - shard + n_shards - 1) // n_shards,
        shard,
        n_shards,
        jnp.asarray(max_depth, jnp.int32),
        key_data,
        impl,
        slots,
    )


def _init(camera: Camera, world: World, plan: _Plan, lanes: int) -> Wavefront:
    k = jnp.minimum(jnp.arange(lanes, dtype=jnp.int32), plan.total)
    path, k_path = _start_paths(camera, plan, k)
    return Wavefront(
        sample=k,
        path=path,
        k_path=k_path,
        bounces=jnp.zeros(lanes, jnp.int32),
        next_sample=jnp.minimum(jnp.int32(lanes), plan.total),
        finished=jnp.int32(0),
        segments=jnp.float32(0),
        image=jnp.zeros((_n_pixels(camera) * camera.center.shape[0], 3), world.dtype),
    )


def _varying_like(tree, ref):
    """``tree`` plus a zero taken from ``ref``: inside shard_map, a switch's branches must agree
    on what varies between devices, and a pinhole camera's origin varies in one branch (picked
    by rank) but not in the other. XLA folds the zero away."""
    zero = ref.reshape(-1)[0] * 0
    return jax.tree.map(lambda x: x + zero.astype(x.dtype), tree)


def _step(camera: Camera, world: World, plan: _Plan, state: Wavefront) -> Wavefront:
    n_images = state.image.shape[0]  # B * P: camera b's pixel p is row b * P + p
    lanes = state.sample.shape[0]
    active = state.sample < plan.total
    k_path = jax.random.wrap_key_data(state.k_path, impl=plan.impl)
    keys = jax.vmap(jax.random.fold_in)(k_path, state.bounces)
    path, radiance, done = jax.vmap(bounce, in_axes=(None, 0, 0))(world, keys, state.path)
    row = (state.sample * plan.n_shards + plan.shard) % n_images
    target = jnp.where(active, row, n_images)  # idle lanes: out of range, dropped
    image = state.image.at[target].add(radiance, mode="drop")
    ended = done & active
    # Lanes whose path ended take the next samples in line, in lane order. Their camera rays
    # are built for a compacted few: the refilling lanes are ranked, the smallest of
    # ``plan.slots`` that holds them all builds rays for its first slots, and each lane takes
    # the one of its rank. Most steps refill far fewer lanes than there are (about 1 in 2.7),
    # so half the building is saved; a step that refills more (the sky, where paths end at
    # once) builds one for every lane. No lane waits, so the schedule is the same either way.
    refill = done | ~active
    rank = jnp.cumsum(refill, dtype=jnp.int32) - 1
    new_sample = jnp.minimum(state.next_sample + rank, plan.total)

    def build(n):
        def rays(_):
            if n >= lanes:
                return _varying_like(_camera_rays(camera, plan, new_sample), rank)
            first = jnp.minimum(state.next_sample + jnp.arange(n, dtype=jnp.int32), plan.total)
            slot = jnp.clip(rank, 0, n - 1)
            return jax.tree.map(lambda x: x[slot], _camera_rays(camera, plan, first))

        return rays

    # Measured: with defocus the compaction costs more than it saves (see REFILL_SHARES).
    sizes = [] if camera.defocus else [n for n in plan.slots if n < lanes]
    sizes.append(lanes)
    if len(sizes) == 1:
        ray, fresh_keys = _camera_rays(camera, plan, new_sample)
    else:
        wanted = rank[-1] + 1
        which = jnp.sum(wanted > jnp.asarray(sizes[:-1], jnp.int32), dtype=jnp.int32)
        ray, fresh_keys = jax.lax.switch(which, [build(n) for n in sizes], None)
    fresh = jax.vmap(camera_path, in_axes=(0, None))(ray, plan.max_depth)
    return Wavefront(
        sample=jnp.where(refill, new_sample, state.sample),
        path=_select(refill, fresh, path),
        k_path=_select(refill, fresh_keys, state.k_path),
        bounces=jnp.where(refill, 0, state.bounces + 1),
        next_sample=jnp.minimum(state.next_sample + jnp.sum(refill, dtype=jnp.int32), plan.total),
        finished=state.finished + jnp.sum(ended, dtype=jnp.int32),
        segments=state.segments + jnp.sum(active, dtype=jnp.float32),
        image=image,
    )


def _advance(camera, world, plan: _Plan, steps, state: Wavefront) -> Wavefront:
    """Up to ``steps`` wavefront steps, stopping early when the shard's samples are done."""

    def cond(carry):
        n, s = carry
        return (n < steps) & (s.finished < plan.total)

    def body(carry):
        n, s = carry
        return n + 1, _step(camera, world, plan, s)

    _, state = jax.lax.while_loop(cond, body, (jnp.int32(0), state))
    return state


def _one_shard(run, shard, *state):
    """``run`` on this device's one shard (a leading axis of 1): indexed rather than vmapped,
    so that XLA updates the image in place instead of copying it at every step."""
    out = run(shard[0], *(jax.tree.map(lambda x: x[0], s) for s in state))
    return jax.tree.map(lambda x: x[None], out)


def refill_slots(lanes: int) -> tuple[int, ...]:
    """The numbers of camera rays a step may build: ``REFILL_SHARES`` of ``lanes``, ascending."""
    return _slot_sizes(lanes, [round(lanes * share) for share in REFILL_SHARES])


def _slot_sizes(lanes: int, sizes) -> tuple[int, ...]:
    return tuple(sorted({int(n) for n in sizes if 1 <= int(n) < lanes}))


@functools.cache
def _kernels(n_shards: int, lanes: int, impl: str, slots: tuple | None = None):
    """``(start, advance, shard_ids)``, jitted, over a leading axis of shards (one per device):
    each device runs its own wavefront loop, with no communication until the images are summed.
    The camera has a leading axis ``B`` (one camera: ``B = 1``). ``slots``: see
    ``refill_slots`` (the default)."""
    slots = refill_slots(lanes) if slots is None else _slot_sizes(lanes, slots)

    def start(camera, world, key_data, spp, max_depth, shard):
        def run(sh):
            return _init(
                camera,
                world,
                _plan(camera, key_data, impl, spp, max_depth, sh, n_shards, slots),
                lanes,
            )

        return _one_shard(run, shard)

    def advance(camera, world, key_data, spp, max_depth, steps, shard, state):
        def run(sh, st):
            plan = _plan(camera, key_data, impl, spp, max_depth, sh, n_shards, slots)
            return _advance(camera, world, plan, steps, st)

        return _one_shard(run, shard, state)

    shard = jnp.arange(n_shards, dtype=jnp.int32)
    if n_shards > 1:
        from jax.sharding import NamedSharding, PartitionSpec

        mesh = jax.make_mesh((n_shards,), ("shard",), devices=jax.devices()[:n_shards])
        rep, sh = PartitionSpec(), PartitionSpec("shard")
        start = jax.shard_map(start, mesh=mesh, in_specs=(rep,) * 5 + (sh,), out_specs=sh)
        advance = jax.shard_map(advance, mesh=mesh, in_specs=(rep,) * 6 + (sh, sh), out_specs=sh)
        shard = jax.device_put(shard, NamedSharding(mesh, sh))
    return jax.jit(start), jax.jit(advance, donate_argnums=(7,)), shard


def default_shards() -> int:
    """How many devices a render spreads over: every device of the default backend (on a CPU,
    ``raytrace`` asks JAX for one device per core when it is imported first)."""
    return jax.device_count()


class RenderStats(NamedTuple):
    """``seconds``: tracing time, compilation excluded; ``compile_seconds``: compiling (or
    fetching from a cache) the kernels; ``segments``: ray segments traced; ``samples``."""

    seconds: float
    segments: int
    samples: int
    compile_seconds: float = 0.0

    @property
    def rays_per_second(self) -> float:
        return self.segments / self.seconds if self.seconds > 0 else float("nan")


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
    _slots: tuple[int, ...] | None = None,
) -> tuple[jax.Array, RenderStats]:
    """Render an already prepared ``(camera, world)``; see ``render``. Returns the linear image
    ``[H, W, 3]`` (``[B, H, W, 3]`` when ``batched``) and timing figures. When ``batched``,
    camera ``b`` draws from ``fold_in(key, b)``, or from ``keys[b]`` if ``keys`` (a ``[B]`` key
    array) is given; ``key`` is then unused. ``_slots`` (for benchmarks and tests): the
    numbers of camera rays a step may build (default ``refill_slots(lanes)``; ``()``: one per
    lane at every step, as before they were compacted)."""
    spp = whole_at_least("samples_per_pixel", samples_per_pixel)
    max_depth = whole_at_least("max_depth", max_depth)
    lanes = whole_at_least("lanes", default_lanes() if lanes is None else lanes)
    progress = resolve_progress(progress)  # True: a bar in a notebook, a line in a terminal
    n_shards = default_shards() if shards is None else int(shards)
    if not batched:  # one camera is a batch of one
        camera = jax.tree.map(lambda x: x[None], camera)
    n_cameras = camera.center.shape[0]
    total = spp * _n_pixels(camera) * n_cameras
    if total >= 2**31 - 2 * lanes * n_shards:
        raise ValueError(
            f"{n_cameras} x {camera.image_width}x{camera.image_height} at {spp} samples per "
            "pixel is more than 2^31 samples in one render: use fewer samples and average "
            "several renders"
        )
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
    impl = str(jax.random.key_impl(keys))
    key = jax.random.key_data(keys)
    slots = None if _slots is None else tuple(_slots)  # _kernels turns it into slot sizes
    start, advance, shard = _kernels(n_shards, int(lanes), impl, slots)
    # Compile ahead of time, so the figures separate compiling from tracing (both are cached:
    # a second render of the same shapes compiles nothing).
    t_compile = time.perf_counter()
    if not jax.config.jax_disable_jit:
        start = start.lower(camera, world, key, spp, max_depth, shard).compile()
    state = start(camera, world, key, spp, max_depth, shard)
    if not jax.config.jax_disable_jit:
        advance = advance.lower(camera, world, key, spp, max_depth, 32, shard, state).compile()
    compile_seconds = time.perf_counter() - t_compile
    t0 = time.perf_counter()
    steps = 32
    while True:
        t_call = time.perf_counter()
        state = advance(camera, world, key, spp, max_depth, steps, shard, state)
        done = int(np.sum(np.asarray(state.finished)))
        call_seconds = time.perf_counter() - t_call
        if progress is not None:
            segments = int(np.sum(np.asarray(state.segments)))
            progress(Progress(done, total, segments, time.perf_counter() - t0))
        if done >= total:
            break
        # Aim for about a quarter of a second per call: responsive progress, negligible overhead.
        steps = int(np.clip(steps * 0.25 / max(call_seconds, 1e-3), 1, 4096))
    image = jnp.sum(state.image, axis=0) / spp  # the shards' partial sums
    image = image.reshape(n_cameras, camera.image_height, camera.image_width, 3)
    image = (image if batched else image[0]).astype(jnp.float32)
    image.block_until_ready()
    stats = RenderStats(
        time.perf_counter() - t0, int(np.sum(np.asarray(state.segments))), total, compile_seconds
    )
    return image, stats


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
