"""Nearest-hit throughput alone: brute force against the candidate acceleration structures.

A wavefront's worth of rays (1,024 per call, as ``render`` keeps in flight per device), half of
them camera rays of the book's camera and half the bounce rays those make (leaving the sphere
they hit, in a cosine-weighted direction), on the book's final scene drawn on wider grids.
Prints M rays/s per candidate and checks that each finds the same ``(t, index)`` as brute force.

    RAYTRACE_CPU_DEVICES=1 .venv/bin/python benchmarks/nearest_hit.py [--grids 3 11 22 45]

``--render`` times whole renders instead (the book's camera, 200 px wide, 2 spp, depth 50, as
``raytrace bench --scaling --quick``) with one level of boxes and with two, every scene and
variant in turn, round after round: each ratio is taken within a round and the median over
rounds is printed, so the ratios come from one run, from renders seconds apart.
``--baseline PATH`` adds the ``accel.py`` at PATH (another version's, e.g. from a
``git worktree``) as a third variant, built with its own defaults:

    .venv/bin/python benchmarks/nearest_hit.py --render --grids 11 45 \
        --baseline /tmp/accel-old/raytrace/accel.py
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import raytrace
from raytrace import accel
from raytrace.camera import get_ray
from raytrace.ray import Ray
from raytrace.sampling import random_unit_vector
from raytrace.scenes_gen import wide_cover_scene
from raytrace.sphere import hit_spheres, nearest
from raytrace.wavefront import trace_prepared
from raytrace.world import camera_from_settings, prepare

LANES = 1024
CALLS = 8


def render_prepared(camera, world, key, spp, depth):
    """A render of one prepared camera: ``(image, stats)``."""
    image, stats = trace_prepared(jax.tree.map(lambda x: x[None], camera), world, key[None],
                                  spp, depth)  # fmt: skip
    return image[0], stats


def plain(shape):
    """The plain sphere arrays of a prepared shape (clustered or not)."""
    return shape.spheres if isinstance(shape, accel.ClusteredSpheres) else shape


def rays_for(camera, spheres, key, n):
    """``n`` camera rays and the ``n`` bounce rays they make: ``(Ray, left)`` each ``[2n]``."""
    k_pix, k_ray, k_dir = jax.random.split(key, 3)
    pixel = jax.random.randint(k_pix, (n,), 0, camera.image_width * camera.image_height)
    cam = jax.vmap(get_ray, in_axes=(None, 0, 0, 0))(
        camera, jax.random.split(k_ray, n), pixel % camera.image_width, pixel // camera.image_width
    )
    rec = jax.vmap(lambda r: hit_spheres(spheres, r, jnp.int32(-1)))(cam)
    d = rec.normal + jax.vmap(random_unit_vector)(jax.random.split(k_dir, n))
    origin = jnp.where(rec.hit[:, None], rec.p, cam.origin)
    direction = jnp.where(rec.hit[:, None], d, cam.direction)
    rays = Ray(jnp.concatenate([cam.origin, origin]), jnp.concatenate([cam.direction, direction]))
    left = jnp.concatenate([jnp.full(n, -1, jnp.int32), jnp.where(rec.hit, rec.index, -1)])
    return rays, left


def timed(fn, *args, repeats=3):
    out = jax.block_until_ready(fn(*args))  # compile
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return out, best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", type=int, nargs="+", default=[3, 11, 22, 45])
    parser.add_argument("--widths", type=int, nargs="+", default=[32])
    parser.add_argument(
        "--groups", type=int, nargs="+", default=[0, 8, 16],
        help="clusters per second-level box to try; 0 is the one-level structure",
    )  # fmt: skip
    parser.add_argument("--render", action="store_true", help="time whole renders instead")
    parser.add_argument("--baseline", help="another version's accel.py, as a third variant")
    parser.add_argument("--rounds", type=int, default=9, help="renders per variant (--render)")
    args = parser.parse_args(argv)
    if args.render:
        raytrace.use_all_cpu_cores()  # as ``raytrace bench`` renders (RAYTRACE_CPU_DEVICES)
        return render_main(args)
    print(f"device: {jax.devices()[0].device_kind}, {LANES} rays per call, {CALLS} calls")
    print("| spheres | method | M rays/s | mean boxes visited | max | same as brute |")
    print("|---:|---|---:|---:|---:|---|")
    for grid in args.grids:
        scene = wide_cover_scene(grid).with_camera(image_width=400)
        camera, world = prepare(scene)
        spheres = plain(world.shapes[0])
        rays, left = rays_for(camera, spheres, jax.random.key(grid), LANES * CALLS // 2)
        rays = jax.tree.map(lambda x: x.reshape(CALLS, LANES, *x.shape[1:]), rays)
        left = left.reshape(CALLS, LANES)
        n = spheres.radius.shape[0]

        def run(method):
            per_ray = jax.vmap(method, in_axes=(0, 0))
            return jax.jit(lambda r, lf: jax.lax.map(lambda a: per_ray(*a), (r, lf)))

        brute = run(lambda r, lf, s=spheres: nearest(s, r, lf))
        (t_ref, i_ref), seconds = timed(brute, rays, left)
        print(f"| {n} | brute force | {LANES * CALLS / seconds / 1e6:.2f} | - | - | - |")
        c64 = prepare_float64(scene)
        for width, group in [(w, g) for w in args.widths for g in args.groups]:
            if group and -(-n // width) <= group:
                continue  # one group would hold every cluster: the same as one level
            clusters = accel.build(*c64, width=width, group=group)
            fn = run(lambda r, lf, c=clusters, s=spheres: accel.nearest(c, s, r, lf))
            (t, i), seconds = timed(fn, rays, left)
            visits = jax.jit(jax.vmap(jax.vmap(lambda r, bt, c=clusters: boxes_entered(c, r, bt))))(
                rays, t_ref
            )
            hit = np.asarray(t_ref) < np.inf
            # The same sphere; t within the rounding of the same test compiled elsewhere.
            same = np.array_equal(np.asarray(i)[hit], np.asarray(i_ref)[hit]) and np.allclose(
                np.asarray(t), np.asarray(t_ref), rtol=4e-7, atol=2e-6
            )
            mx = int(np.max(np.asarray(visits), axis=1).mean())
            levels = f"groups of {group} ({clusters.top_lo.shape[1]})" if group else "one level"
            print(
                f"| {n} | clusters of {width} ({clusters.lo.shape[1]}), {levels} | "
                f"{LANES * CALLS / seconds / 1e6:.2f} | {float(np.mean(visits)):.1f} | {mx} | "
                f"{same} |"
            )


def load_accel(path):
    """The ``accel`` module in the file at ``path``, imported inside the ``raytrace`` package
    (its relative imports find this checkout's other modules)."""
    spec = importlib.util.spec_from_file_location("raytrace._baseline_accel", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _level_name(group):
    return f"groups of {group}" if group else "one level"


def render_main(args):
    """Whole renders, with one level of boxes, two (each ``--groups``) and the baseline,
    interleaved."""
    width, spp, depth = 200, 2, 50
    baseline = load_accel(args.baseline) if args.baseline else None
    runs = []  # (spheres, variant, camera, world)
    for grid in args.grids:
        scene = wide_cover_scene(grid).with_camera(image_width=width)
        camera, world = prepare(scene)
        spheres = plain(world.shapes[0])
        c64 = prepare_float64(scene)
        n = spheres.radius.shape[0]
        variants = {}
        for group in args.groups:
            if group and -(-n // accel.WIDTH) <= group:
                continue  # one group would hold every cluster
            clusters = accel.build(*c64, group=group)
            variants[_level_name(group)] = accel.ClusteredSpheres(spheres, clusters)
        if baseline is not None:
            variants["baseline"] = baseline.ClusteredSpheres(spheres, baseline.build(*c64))
        for name, shape in variants.items():
            w = dataclasses.replace(world, shapes=(shape, *world.shapes[1:]))
            _, stats = render_prepared(camera, w, jax.random.key(0), 1, depth)  # compile
            runs.append((n, name, camera, w, stats.compile_seconds))
    # Each round renders every (scene, variant) once; a ratio is taken within a round, from
    # renders seconds apart, and the median over rounds is reported (the machine is shared).
    rounds = []
    for r in range(args.rounds):
        rps = {}
        for n, name, camera, w, _ in runs:
            _, stats = render_prepared(camera, w, jax.random.key(r + 1), spp, depth)
            rps[n, name] = stats.segments / stats.seconds
        rounds.append(rps)
    median = lambda xs: float(np.median(xs))
    print(
        f"{jax.device_count()} x {jax.devices()[0].platform}; {width} px, {spp} spp, depth {depth}"
        f"; median of {args.rounds} rounds"
    )
    print("| spheres | variant | compile s | M rays/s |\n|---:|---|---:|---:|")
    for n, name, _, _, compile_seconds in runs:
        m = median([rps[n, name] for rps in rounds]) / 1e6
        print(f"| {n} | {name} | {compile_seconds:.1f} | {m:.3f} |")
    sizes = sorted({n for n, *_ in runs})
    if len(sizes) < 2:
        return
    small, large = sizes[0], sizes[-1]
    chosen = lambda n: _level_name(accel.clusters_per_group(n))
    pairs = {
        f"as built now ({chosen(large)} / {chosen(small)})": (chosen(large), chosen(small)),
        "one level at both": ("one level", "one level"),
    }
    if baseline is not None:
        pairs["baseline at both"] = ("baseline", "baseline")
    print(f"\nrays/s at {large} / at {small} spheres, per round (median, [min, max]):")
    for label, (v_large, v_small) in pairs.items():
        ratios = [rps[large, v_large] / rps[small, v_small] for rps in rounds]
        print(f"  {label}: {median(ratios):.2f} [{min(ratios):.2f}, {max(ratios):.2f}]")


def prepare_float64(scene):
    """The scene's sphere centres and radii in the camera frame, in float64, and the rotation
    from the camera frame to the world's axes."""
    with jax.enable_x64(True):
        _, world = prepare(scene, dtype=jnp.float64)
        spheres = plain(world.shapes[0])
        c = camera_from_settings(scene.camera)
        to_world = np.stack([np.asarray(x, np.float64) for x in (c.u, c.v, c.w)])
        return np.asarray(spheres.center), np.asarray(spheres.radius), to_world.T


def boxes_entered(clusters, ray, t_hit):
    """How many boxes the ray enters before its nearest hit: the boxes the traversal visits."""
    box_ray = Ray(accel.turn(clusters.axes, ray.origin), accel.turn(clusters.axes, ray.direction))
    entry = accel.box_entry(clusters.lo, clusters.hi, box_ray, t_hit)
    return jnp.sum((entry < jnp.inf) & (entry <= t_hit))


if __name__ == "__main__":
    main()
