"""Where the time of a wavefront step goes: the walk through the boxes, the rest of the bounce
(shading, the big spheres), and the step around the bounce (the refill, the numbers drawn ahead,
the image).

One device, the render's own step (``wavefront.step``) on a state taken far into a render (lanes
at every depth, a steady mix of camera rays and bounces): ``--steps`` steps in one jitted loop,
CPU time (``time.process_time``: waiting for a core does not count), the median of ``--calls``
calls, every variant interleaved call by call so that load falls on them alike. Four variants
of the same step split it:

* **the step**, as the renderer runs it;
* **without the boxes**: the same world with its clustered spheres taken out (the big ones, the
  ground, stay): what is left of the bounce is shading and the big spheres' test;
* **around a trivial bounce**: ``trace.bounce`` replaced by one that returns its path, ends
  about one lane in three (as the book's scenes do) and traces nothing: the refill, the draws,
  the image;
* **with a trivial hash**: the whole step, with Threefry's twenty rounds replaced by two
  multiply-xorshift rounds (``_trivial_hash``): as many numbers, drawn in the same places.

So *the walk through the boxes* = step - without the boxes; *the rest of the bounce* = without
the boxes - around; *around the bounce* = around; and, across all three, what JAX's random
numbers cost beyond the cheapest hash = step - with a trivial hash. (XLA's own profiler was tried for this and
dropped: it adds about as much per kernel as a small kernel costs, so its shares follow the
number of kernels, not their time.)

    RAYTRACE_CPU_DEVICES=1 .venv/bin/python benchmarks/profile_step.py [--scene final_cover]
        [--scene lesson_camera] [--scene grid45]   # gridN: scenes_gen.wide_cover_scene(N)
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

import raytrace as rt
from raytrace import accel, rng, wavefront
from raytrace.scenes_gen import wide_cover_scene
from raytrace.world import prepare


def scene_of(name: str, width: int):
    """A built-in scene, or ``gridN`` for ``scenes_gen.wide_cover_scene(N)``, this wide."""
    scene = wide_cover_scene(int(name[4:])) if name.startswith("grid") else rt.builtin_scene(name)
    return scene.with_camera(image_width=width)


def _trivial_bounce(world, u, path):
    """A bounce that traces nothing: the same path, ended by its first random number (about
    one lane in three, as paths on the book's scenes last about three segments)."""
    done = u[..., 0] < 1 / 3 if u.shape[-1] else path.depth <= 1
    return path, path.throughput * 0.5, done


def _trivial_hash(k1, k2, x1, x2):
    """Two multiply-xorshift rounds in place of Threefry's twenty: other numbers, as many of
    them, drawn in the same places (only to measure what the real hash costs)."""
    k1, k2, x1, x2 = (jnp.asarray(v, jnp.uint32) for v in (k1, k2, x1, x2))
    a = (x1 ^ k1) * np.uint32(0x9E3779B1) + x2
    b = (x2 ^ k2) * np.uint32(0x85EBCA77) + a
    return a ^ (b >> np.uint32(15)), b ^ (a >> np.uint32(13))


def steady_state(camera, world, lanes: int, warm: int, steps: int, trivial: bool = False,
                 cheap_hash: bool = False):  # fmt: skip
    """``(advance, state)``: ``steps`` wavefront steps as one jitted call, and a state ``warm``
    steps into a long render. ``cheap_hash``: ``rng.threefry2x32`` replaced by
    ``_trivial_hash`` while tracing."""
    camera = jax.tree.map(lambda x: x[None], camera)
    key = jax.random.key(1)
    impl, key_data = str(jax.random.key_impl(key)), jax.random.key_data(key[None])
    plan = wavefront.plan_for(camera, world, key_data, impl, 10_000, 50, 0, 1)

    def run(state, n):
        real, real_hash = wavefront.bounce, rng.threefry2x32
        wavefront.bounce = _trivial_bounce if trivial else real  # while tracing only
        rng.threefry2x32 = _trivial_hash if cheap_hash else real_hash
        try:
            return jax.lax.fori_loop(
                0, n, lambda i, s: wavefront.step(camera, world, plan, s), state
            )
        finally:
            wavefront.bounce, rng.threefry2x32 = real, real_hash

    slots = wavefront.slots_for(lanes)
    state = jax.jit(lambda: wavefront.start(camera, world, plan, lanes, slots))()
    state = jax.jit(lambda s: run(s, warm))(state)
    advance = jax.jit(lambda s: run(s, steps))
    jax.block_until_ready(advance(state))  # compiles
    return advance, state


def without_boxes(world):
    """``world`` with its clustered spheres taken out (the big ones they leave to every ray
    stay), everything else as it was."""
    shapes = []
    for shape in world.shapes:
        if isinstance(shape, accel.ClusteredSpheres):
            big = shape.clusters.big
            shape = dataclasses.replace(
                shape.spheres, center=shape.spheres.center[big], radius=shape.spheres.radius[big]
            )
        shapes.append(shape)
    return dataclasses.replace(world, shapes=tuple(shapes))


VARIANTS = ("the step", "without the boxes", "around a trivial bounce", "with a trivial hash")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", action="append", help="a builtin scene or gridN (repeatable)")
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--lanes", type=int, default=wavefront.DEFAULT_LANES)
    parser.add_argument("--steps", type=int, default=64)
    parser.add_argument("--calls", type=int, default=15)
    args = parser.parse_args(argv)
    names = args.scene or ["final_cover"]
    runs = {}
    for name in names:
        camera, world = prepare(scene_of(name, args.width))
        worlds = {"the step": (world, False, False),
                  "without the boxes": (without_boxes(world), False, False),
                  "around a trivial bounce": (world, True, False),
                  "with a trivial hash": (world, False, True)}  # fmt: skip
        for variant, (w, trivial, cheap) in worlds.items():
            runs[name, variant] = list(steady_state(camera, w, args.lanes, 200, args.steps,
                                                    trivial, cheap))  # fmt: skip
    cpu = {k: [] for k in runs}
    for _ in range(args.calls):
        for k, run in runs.items():
            c0 = time.process_time()
            run[1] = jax.block_until_ready(run[0](run[1]))
            cpu[k].append(time.process_time() - c0)
    ns = {k: float(np.median(v)) * 1e9 / (args.steps * args.lanes) for k, v in cpu.items()}
    device = f"{jax.device_count()} x {jax.devices()[0].device_kind}"
    print(f"{device}; {args.lanes} lanes, {args.steps} steps a call, median of {args.calls} calls;"
          " CPU ns per lane-step\n")  # fmt: skip
    print("| scene | the step | the walk through the boxes | the rest of the bounce "
          "(shading, big spheres) | around the bounce (refill, draws, image) | of the step: "
          "Threefry beyond a trivial hash |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|")
    for name in names:
        step, flat, around, cheap = (ns[name, v] for v in VARIANTS)
        print(f"| {name} | {step:.0f} | {step - flat:.0f} | {flat - around:.0f} | {around:.0f} "
              f"| {step - cheap:.0f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
