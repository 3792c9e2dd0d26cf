"""The fast renderer: every pixel, every sample, as a wavefront of paths.

The readable way to render is ``vmap(ray_color)`` over pixels and samples (``trace.sample_image``,
``render(..., renderer="per_ray")``). It is slow: a vmapped ``while_loop`` runs until its
*slowest* lane ends, and in every batch a few glass or metal paths bounce to ``max_depth`` while
most end after two or three segments.

The wavefront keeps a fixed set of ``lanes`` paths in flight. Each step traces one segment of
every lane with the shared per-ray physics (``trace.bounce``, vmapped); a lane whose path ended
adds its radiance to its pixel and immediately takes the next sample in line, starting a fresh
camera ray. No lane waits for another, memory is ``lanes`` paths plus the image whatever the sample
count, and the work is proportional to the segments actually traced.

Samples are numbered ``s = sample * P + pixel`` (``P`` pixels, row 0 the top), and every sample's
random numbers come from ``trace.sample_keys(key, pixel, sample)``, so the image depends only on
the key, not on the schedule: the same key gives the same image bit for bit, and the readable
renderer computes the same samples.

**Random numbers drawn a step ahead.** A step needs, per lane, the uniforms of its bounce and, for
the lanes that take a new sample, that sample's camera uniforms and path key. They are drawn at
the end of the step before (``Draws``): each lane's next bounce, and the next ``slots`` samples in
line, ready for the lanes that will take them. Drawn there, each number is computed once and
stored in the loop's state; drawn where it is used, XLA's CPU compiler would compute the hash
again inside every kernel that reads it (it counts integer operations as free to repeat). A step
that refills more lanes than there are slots draws for every lane on the spot instead (the same
numbers). Either way every number is ``rng``'s, which is ``jax.random``'s bit for bit.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import cache, rng
from .camera import Camera, get_ray, n_draws
from .kinds import MATERIALS
from .kinds import n_draws as scatter_draws
from .progress import resolve as resolve_progress
from .trace import Path, bounce, camera_path
from .validate import samples_limit, whole_at_least
from .world import World

DEFAULT_LANES = 1024
"""Paths in flight per device on a CPU: enough to fill its vector units, few enough that a
step's arrays stay in its caches (4,096 lanes ran slower, measured)."""

LANES_BY_PLATFORM = {"cpu": DEFAULT_LANES, "gpu": 2**18, "cuda": 2**18, "rocm": 2**18}
"""A GPU hides its memory latency with many threads: it wants 10^5-10^6 paths in flight."""

SLOT_SHARE = 0.5
"""Camera samples drawn ahead per step, as a share of the lanes. Paths on the book's scenes last
2-3 segments, so about 1 lane in 2.7 ends per step, and at most half of them end in 97% of
steps on ``lesson_camera`` (89% on the cover); a step that refills more draws on the spot."""


def default_lanes(platform: str | None = None) -> int:
    """Paths in flight per device for ``platform`` (default: JAX's default backend)."""
    return LANES_BY_PLATFORM.get(platform or jax.default_backend(), DEFAULT_LANES)


def slots_for(lanes: int) -> int:
    """How many camera samples a step draws ahead for ``lanes`` lanes (``SLOT_SHARE``)."""
    return max(1, min(lanes, round(lanes * SLOT_SHARE)))


class Progress(NamedTuple):
    """What a progress callback is told between kernel calls."""

    samples_done: int
    samples_total: int
    segments: int  # ray segments traced so far
    seconds: float  # since tracing started (after compilation)


class Draws(NamedTuple):
    """Random numbers drawn ahead of their use (see the module docstring), for ``n`` lanes or
    slots: ``camera: [n, 2 or 4]``, ``get_ray``'s uniforms; ``k_path: [n, 2]``, the raw key of
    the path; ``bounce: [n, m]``, the uniforms of its next bounce (``kinds.draws``)."""

    camera: jax.Array
    k_path: jax.Array
    bounce: jax.Array


class Wavefront(NamedTuple):
    """One shard's state: ``lanes`` paths in flight and the image being accumulated.

    A shard traces the samples ``s = k * n_shards + shard`` for ``k = 0, 1, ...``; with one
    device there is one shard and ``s = k``. Sample ``s`` is pixel ``s % P`` of camera
    ``(s // P) % B``, that camera's sample number ``s // (P B)`` (``P`` pixels, ``B`` cameras).
    """

    sample: jax.Array  # [lanes] int32: k of each lane's sample (>= the shard's total: idle)
    path: Path  # [lanes] paths
    k_path: jax.Array  # [lanes, 2] uint32: raw key data of the paths' bounces
    bounces: jax.Array  # [lanes] int32: segments traced so far on this path
    u: jax.Array  # [lanes, m]: the uniforms of each lane's next bounce
    slots: Draws  # the samples next_sample, next_sample + 1, ... drawn ahead
    next_sample: jax.Array  # int32: the first k not yet started
    finished: jax.Array  # int32: samples completed
    segments: jax.Array  # float32: ray segments traced (for rays/s)
    image: jax.Array  # [B * P, 3]: the sum of finished samples' radiance


class Plan(NamedTuple):
    """What a shard's functions share: its sizes and the render's keys (one per camera)."""

    total: jax.Array  # samples in this shard
    shard: jax.Array
    n_shards: int
    max_depth: jax.Array
    key_data: jax.Array  # [B, 2]: the cameras' keys as raw data
    impl: str
    n_bounce: int  # uniforms per bounce (static: from the kinds present)

    def fold(self, key_data, data):
        """``key_data(fold_in(key, data))`` for this plan's key implementation."""
        if self.impl == rng.THREEFRY:
            return rng.fold_in_data(key_data, data)
        key = jax.random.wrap_key_data(key_data, impl=self.impl)
        return jax.random.key_data(jax.vmap(jax.random.fold_in)(key, data))

    def uniform(self, key_data, n: int, dtype):
        """``uniform(key, (n,))`` for each key: ``[..., n]``."""
        if self.impl == rng.THREEFRY:
            return rng.uniform_data(key_data, n, dtype)
        key = jax.random.wrap_key_data(key_data, impl=self.impl)
        return jax.vmap(lambda k: jax.random.uniform(k, (n,), dtype))(key)


def _n_pixels(camera: Camera) -> int:
    return camera.image_width * camera.image_height


def _where_sample(camera: Camera, plan: Plan, k):
    """``(pixel, camera index, sample number within the camera)`` of shard sample numbers k."""
    n_pixels, n_cameras = _n_pixels(camera), camera.center.shape[0]
    sample = k * plan.n_shards + plan.shard
    pixel, rest = sample % n_pixels, sample // n_pixels
    if n_cameras == 1:
        return pixel, None, rest
    return pixel, rest % n_cameras, rest // n_cameras


def _draw(camera: Camera, plan: Plan, k, dtype) -> Draws:
    """The draws of the shard's sample numbers ``k: [n]`` (``trace.sample_keys``, then each
    one's camera uniforms and its first bounce's)."""
    pixel, b, number = _where_sample(camera, plan, k)
    key_data = plan.key_data[0] if b is None else plan.key_data[b]
    k_pixel = plan.fold(jnp.broadcast_to(key_data, pixel.shape + (2,)), pixel)
    k_camera = plan.fold(k_pixel, 2 * number)
    k_path = plan.fold(k_pixel, 2 * number + 1)
    u_camera = plan.uniform(k_camera, n_draws(camera), dtype)
    u_bounce = plan.uniform(plan.fold(k_path, jnp.zeros_like(number)), plan.n_bounce, dtype)
    return Draws(u_camera, k_path, u_bounce)


def _rays(camera: Camera, plan: Plan, k, u_camera):
    """The camera rays of the shard's sample numbers ``k: [n]`` from their uniforms."""
    pixel, b, _ = _where_sample(camera, plan, k)
    i, j = pixel % camera.image_width, pixel // camera.image_width
    if b is None:  # one camera for every lane: no gathers
        one = jax.tree.map(lambda x: x[0], camera)
        return jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(one, u_camera, i, j)
    lane_camera = jax.tree.map(lambda x: x[b], camera)  # each lane's own camera
    return jax.vmap(get_ray)(lane_camera, u_camera, i, j)


def _select(mask, a, b):
    return jax.tree.map(
        lambda x, y: jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y), a, b
    )


def plan_for(
    camera: Camera, world: World, key_data, impl, spp, max_depth, shard, n_shards: int
) -> Plan:
    """The plan of shard ``shard`` of ``n_shards`` for ``spp`` samples of every pixel of every
    camera (``camera`` with a leading axis ``B``)."""
    total = spp * _n_pixels(camera) * camera.center.shape[0]
    return Plan(
        (total - shard + n_shards - 1) // n_shards,
        shard,
        n_shards,
        jnp.asarray(max_depth, jnp.int32),
        key_data,
        impl,
        scatter_draws(world.kinds),
    )


def _slot_numbers(plan: Plan, next_sample, n_slots: int):
    return jnp.minimum(next_sample + jnp.arange(n_slots, dtype=jnp.int32), plan.total)


def start(camera: Camera, world: World, plan: Plan, lanes: int, n_slots: int) -> Wavefront:
    """The state before the first step: lanes ``0 .. lanes - 1`` on the first samples."""
    k = jnp.minimum(jnp.arange(lanes, dtype=jnp.int32), plan.total)
    draws = _draw(camera, plan, k, world.dtype)
    ray = _rays(camera, plan, k, draws.camera)
    next_sample = jnp.minimum(jnp.int32(lanes), plan.total)
    return Wavefront(
        sample=k,
        path=jax.vmap(camera_path, in_axes=(0, None))(ray, plan.max_depth),
        k_path=draws.k_path,
        bounces=jnp.zeros(lanes, jnp.int32),
        u=draws.bounce,
        slots=_draw(camera, plan, _slot_numbers(plan, next_sample, n_slots), world.dtype),
        next_sample=next_sample,
        finished=jnp.int32(0),
        segments=jnp.float32(0),
        image=jnp.zeros((_n_pixels(camera) * camera.center.shape[0], 3), world.dtype),
    )


def _varying_like(tree, ref):
    """``tree`` plus a zero taken from ``ref``: inside shard_map, a cond's branches must agree
    on what varies between devices. XLA folds the zero away."""
    zero = ref.reshape(-1)[0] * 0
    return jax.tree.map(lambda x: x + zero.astype(x.dtype), tree)


def step(camera: Camera, world: World, plan: Plan, state: Wavefront) -> Wavefront:
    """One segment of every lane, then the refill (see the module docstring)."""
    n_images = state.image.shape[0]  # B * P: camera b's pixel p is row b * P + p
    n_slots = state.slots.k_path.shape[0]
    active = state.sample < plan.total
    path, radiance, done = jax.vmap(bounce, in_axes=(None, 0, 0))(world, state.u, state.path)
    row = (state.sample * plan.n_shards + plan.shard) % n_images
    target = jnp.where(active, row, n_images)  # idle lanes: out of range, dropped
    image = state.image.at[target].add(radiance, mode="drop")
    ended = done & active
    # Lanes whose path ended take the next samples in line, in lane order: the lane of rank r
    # among them takes sample next_sample + r, whose numbers were drawn last step in slot r.
    refill = done | ~active
    rank = jnp.cumsum(refill, dtype=jnp.int32) - 1
    new_sample = jnp.minimum(state.next_sample + rank, plan.total)

    def from_slots(_):
        slot = jnp.clip(rank, 0, n_slots - 1)
        return _varying_like(jax.tree.map(lambda x: x[slot], state.slots), rank)

    def on_the_spot(_):  # more lanes refill than there are slots: draw for every lane
        return _varying_like(_draw(camera, plan, new_sample, world.dtype), rank)

    fresh = jax.lax.cond(rank[-1] < n_slots, from_slots, on_the_spot, None)
    ray = _rays(camera, plan, new_sample, fresh.camera)
    fresh_path = jax.vmap(camera_path, in_axes=(0, None))(ray, plan.max_depth)
    bounces = jnp.where(refill, 0, state.bounces + 1)
    k_path = _select(refill, fresh.k_path, state.k_path)
    # The next bounce's numbers: a continuing lane folds in its bounce count.
    u_next = plan.uniform(plan.fold(state.k_path, bounces), plan.n_bounce, world.dtype)
    next_sample = jnp.minimum(state.next_sample + jnp.sum(refill, dtype=jnp.int32), plan.total)
    return Wavefront(
        sample=jnp.where(refill, new_sample, state.sample),
        path=_select(refill, fresh_path, path),
        k_path=k_path,
        bounces=bounces,
        u=_select(refill, fresh.bounce, u_next),
        slots=_draw(camera, plan, _slot_numbers(plan, next_sample, n_slots), world.dtype),
        next_sample=next_sample,
        finished=state.finished + jnp.sum(ended, dtype=jnp.int32),
        segments=state.segments + jnp.sum(active, dtype=jnp.float32),
        image=image,
    )


def advance(camera, world, plan: Plan, steps, state: Wavefront) -> Wavefront:
    """Up to ``steps`` wavefront steps, stopping early when the shard's samples are done."""

    def cond(carry):
        n, s = carry
        return (n < steps) & (s.finished < plan.total)

    def body(carry):
        n, s = carry
        return n + 1, step(camera, world, plan, s)

    _, state = jax.lax.while_loop(cond, body, (jnp.int32(0), state))
    return state


def _one_shard(run, shard, *state):
    """``run`` on this device's one shard (a leading axis of 1): indexed rather than vmapped,
    so that XLA updates the image in place instead of copying it at every step."""
    out = run(shard[0], *(jax.tree.map(lambda x: x[0], s) for s in state))
    return jax.tree.map(lambda x: x[None], out)


class Kernels(NamedTuple):
    """The jitted wavefront of ``kernels``: ``start(camera, world, key_data, spp, max_depth,
    shard)`` and ``advance(..., steps, shard, state)`` over a leading axis of shards, and the
    ``shard`` numbers to pass them."""

    start: Callable
    advance: Callable
    shard: jax.Array


@functools.cache
def kernels(n_shards: int, lanes: int, impl: str, n_slots: int | None = None) -> Kernels:
    """The wavefront for ``n_shards`` devices of ``lanes`` lanes each, jitted (and cached: a
    second render of the same shapes compiles nothing). Each device runs its own wavefront, with
    no communication until the images are summed. The camera has a leading axis ``B`` (one
    camera: ``B = 1``). ``n_slots``: camera samples drawn ahead per step (``slots_for``)."""
    n_slots = slots_for(lanes) if n_slots is None else whole_at_least("n_slots", n_slots)

    def start_all(camera, world, key_data, spp, max_depth, shard):
        def run(sh):
            plan = plan_for(camera, world, key_data, impl, spp, max_depth, sh, n_shards)
            return start(camera, world, plan, lanes, n_slots)

        return _one_shard(run, shard)

    def advance_all(camera, world, key_data, spp, max_depth, steps, shard, state):
        def run(sh, st):
            plan = plan_for(camera, world, key_data, impl, spp, max_depth, sh, n_shards)
            return advance(camera, world, plan, steps, st)

        return _one_shard(run, shard, state)

    shard = jnp.arange(n_shards, dtype=jnp.int32)
    if n_shards > 1:
        from jax.sharding import NamedSharding, PartitionSpec

        mesh = jax.make_mesh((n_shards,), ("shard",), devices=jax.devices()[:n_shards])
        rep, sh = PartitionSpec(), PartitionSpec("shard")
        start_all = jax.shard_map(start_all, mesh=mesh, in_specs=(rep,) * 5 + (sh,), out_specs=sh)
        advance_all = jax.shard_map(
            advance_all, mesh=mesh, in_specs=(rep,) * 6 + (sh, sh), out_specs=sh
        )
        shard = jax.device_put(shard, NamedSharding(mesh, sh))
    return Kernels(jax.jit(start_all), jax.jit(advance_all, donate_argnums=(7,)), shard)


def default_shards() -> int:
    """How many devices a render spreads over: every device of the default backend (on a CPU,
    ``raytrace.use_all_cpu_cores()`` asks JAX for one device per core)."""
    return jax.device_count()


class RenderStats(NamedTuple):
    """``seconds``: tracing time, compilation excluded; ``compile_seconds``: compiling (or
    fetching from a cache) the kernels; ``segments``: ray segments traced; ``samples``;
    ``frame_seconds``: a batch's seconds, frame by frame (``batch.render_batch``)."""

    seconds: float
    segments: int
    samples: int
    compile_seconds: float = 0.0
    frame_seconds: tuple[float, ...] = ()

    @property
    def rays_per_second(self) -> float:
        return self.segments / self.seconds if self.seconds > 0 else float("nan")


def _ours(world: World) -> bool:
    """Whether every piece of code ``world`` puts in a kernel is this package's own (material
    kinds, shapes, the sky): only then may a compiled kernel be kept across processes, since
    the key of a kept kernel covers this package's source and nothing else."""
    pieces = [type(world.sky), world.nearest, *(type(s) for s in world.shapes)]
    for name in world.kinds:
        kind = MATERIALS[name]
        pieces += [kind.host, kind.scatter, kind.emit]
    return all(p is None or getattr(p, "__module__", "").startswith("raytrace.") for p in pieces)


def trace_prepared(
    camera: Camera,
    world: World,
    keys: jax.Array,
    samples_per_pixel: int,
    max_depth: int,
    *,
    lanes: int | None = None,
    progress: Callable[[Progress], None] | None = None,
    shards: int | None = None,
    slots: int | None = None,
) -> tuple[jax.Array, RenderStats]:
    """The wavefront on an already prepared stack of cameras (``camera``: leading axis ``B``,
    ``world``: see ``world.prepare``): the linear images ``[B, H, W, 3]`` and the figures.
    Camera ``b`` draws from ``keys[b]`` (a ``[B]`` key array). ``slots``: camera samples drawn
    ahead per step (default ``slots_for(lanes)``); it changes the speed, never the image."""
    spp = whole_at_least("samples_per_pixel", samples_per_pixel)
    max_depth = whole_at_least("max_depth", max_depth)
    lanes = whole_at_least("lanes", default_lanes() if lanes is None else lanes)
    progress = resolve_progress(progress)  # True: a bar in a notebook, a line in a terminal
    n_shards = default_shards() if shards is None else whole_at_least("shards", shards)
    n_cameras = camera.center.shape[0]
    if jnp.shape(keys) != (n_cameras,):
        raise ValueError(
            f"expected one key per camera (shape ({n_cameras},)), got shape {jnp.shape(keys)}"
        )
    total = samples_limit(n_cameras, camera.image_width, camera.image_height, spp)
    impl = str(jax.random.key_impl(keys))
    key = jax.random.key_data(keys)
    run = kernels(n_shards, int(lanes), impl, slots)
    # Compile ahead of time, so the figures separate compiling from tracing (both are cached:
    # a second render of the same shapes compiles nothing).
    t_compile = time.perf_counter()
    start_fn, advance_fn = run.start, run.advance
    # With the persistent cache on, a kernel an earlier process compiled is loaded, not traced
    # (``cache.compiled``), unless code from outside this package is in it.
    static = ("wavefront", n_shards, int(lanes), impl, slots, tuple(MATERIALS))
    keep = _ours(world)
    start_args = (camera, world, key, spp, max_depth, run.shard)
    # A kept kernel is tried once before it is trusted: ``start`` as it is, ``advance`` for no
    # step on a state of its own (it takes its state over).
    if not jax.config.jax_disable_jit:
        start_fn = cache.compiled(
            run.start, start_args, ("start", *static), keep=keep, probe=lambda f: f(*start_args)
        )
    state = start_fn(*start_args)
    if not jax.config.jax_disable_jit:
        args = (camera, world, key, spp, max_depth, 32, run.shard, state)

        def probe(f):
            return f(*args[:5], 0, run.shard, start_fn(*start_args))

        advance_fn = cache.compiled(
            run.advance, args, ("advance", *static), keep=keep, probe=probe
        )
    compile_seconds = time.perf_counter() - t_compile
    t0 = time.perf_counter()
    steps = 32
    while True:
        t_call = time.perf_counter()
        state = advance_fn(camera, world, key, spp, max_depth, steps, run.shard, state)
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
    image = image.astype(jnp.float32)
    image.block_until_ready()
    stats = RenderStats(
        time.perf_counter() - t0, int(np.sum(np.asarray(state.segments))), total, compile_seconds
    )
    return image, stats


__all__ = [
    "DEFAULT_LANES",
    "LANES_BY_PLATFORM",
    "SLOT_SHARE",
    "Draws",
    "Kernels",
    "Plan",
    "Progress",
    "RenderStats",
    "Wavefront",
    "advance",
    "default_lanes",
    "default_shards",
    "kernels",
    "plan_for",
    "slots_for",
    "start",
    "step",
    "trace_prepared",
]
