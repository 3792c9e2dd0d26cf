"""What one wavefront step spends, part by part.

``render``'s step (``render._step``) does, for every lane: derive the bounce's key, find the
nearest hit, shade and scatter, add finished paths to the image, and give lanes whose path ended
the next sample (a fresh camera ray and its keys). This times each part alone, jitted, on a
state taken from a real render of the scene (a few steps in, so lanes are at mixed depths), and
the whole step, brute force beside the clusters. One device; best of several runs.

    RAYTRACE_CPU_DEVICES=1 .venv/bin/python benchmarks/profile_step.py [--grid 11] [--lanes 1024]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from raytrace import accel
from raytrace.hittable import Interval
from raytrace.scenes_gen import wide_cover_scene
from raytrace.trace import bounce
from raytrace.world import prepare

R = importlib.import_module("raytrace.render")  # the module: the package exports a function


def best_of(fn, *args, repeats=15):
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def profile(world, camera, lanes, spp=4, depth=50, warm_steps=6):
    camera = jax.tree.map(lambda x: x[None], camera)
    key = jax.random.key(1)
    impl = str(jax.random.key_impl(key))
    plan = R._plan(camera, jax.random.key_data(key[None]), impl, spp, depth, 0, 1)
    state = jax.jit(lambda c, w: R._init(c, w, plan, lanes))(camera, world)
    step = jax.jit(lambda c, w, s: R._step(c, w, plan, s))
    for _ in range(warm_steps):
        state = step(camera, world, state)
    k_path = jax.random.wrap_key_data(state.k_path, impl=impl)
    keys = jax.vmap(jax.random.fold_in)(k_path, state.bounces)
    path = state.path
    per_lane = 1e9 / lanes  # seconds per call -> ns per lane

    def nearest(world, path):
        return jax.vmap(
            lambda p: world.nearest(world.shapes, p.ray, Interval(), p.leaving, p.inside, False)
        )(path)

    parts = {
        "key derivation (fold_in per bounce)": (
            jax.jit(
                lambda kd, b: jax.random.key_data(
                    jax.vmap(jax.random.fold_in)(jax.random.wrap_key_data(kd, impl=impl), b)
                )
            ),
            (state.k_path, state.bounces),
        ),
        "intersection (nearest hit)": (jax.jit(nearest), (world, path)),
        "bounce (intersection + shading + scatter)": (
            jax.jit(lambda w, k, p: jax.vmap(bounce, in_axes=(None, 0, 0))(w, k, p)),
            (world, keys, path),
        ),
        "fresh camera paths (every lane)": (
            jax.jit(lambda s: R._start_paths(camera, plan, s)),
            (state.sample,),
        ),
        "image scatter-add": (
            jax.jit(lambda img, s, r: img.at[s % img.shape[0]].add(r, mode="drop")),
            (state.image, state.sample, path.throughput),
        ),
        "compaction (refill order)": (
            jax.jit(lambda s: jnp.cumsum(s > 0, dtype=jnp.int32)),
            (state.bounces,),
        ),
        "whole step": (step, (camera, world, state)),
    }
    return {name: best_of(fn, *args) * per_lane for name, (fn, args) in parts.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=11, help="11: the book's cover (487 spheres)")
    parser.add_argument("--lanes", type=int, default=R.DEFAULT_LANES)
    parser.add_argument("--width", type=int, default=400)
    args = parser.parse_args(argv)
    scene = wide_cover_scene(args.grid).with_camera(image_width=args.width)
    camera, world = prepare(scene)
    if not any(isinstance(s, accel.ClusteredSpheres) for s in world.shapes):  # TEMP
        import raytrace.world as W

        with jax.enable_x64(True):
            _, w64 = prepare(scene, dtype=jnp.float64)
            s64 = jax.tree.map(np.asarray, w64.shapes[0])
        wc = W.camera_from_settings(scene.camera)
        rot = np.stack([wc.u, wc.v, wc.w])
        c = accel.accelerate(s64, rot, lambda x: jnp.asarray(x, jnp.float32))
        world = dataclasses.replace(world, shapes=(c,))
    worlds = {"brute force": accel.without_clusters(world), "clusters": world}
    results = {name: profile(w, camera, args.lanes) for name, w in worlds.items()}
    n = len(scene.spheres)
    print(f"{n} spheres, {args.lanes} lanes, device {jax.devices()[0].device_kind}; ns per lane")
    print("| part of a step | " + " | ".join(results) + " |")
    print("|---|" + "---:|" * len(results))
    for part in results["clusters"]:
        print(f"| {part} | " + " | ".join(f"{r[part]:.0f}" for r in results.values()) + " |")


if __name__ == "__main__":
    main()
