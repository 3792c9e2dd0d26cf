"""Nearest-hit throughput alone: brute force against the candidate acceleration structures.

A wavefront's worth of rays (1,024 per call, as ``render`` keeps in flight per device), half of
them camera rays of the book's camera and half the bounce rays those make (leaving the sphere
they hit, in a cosine-weighted direction), on the book's final scene drawn on wider grids.
Prints M rays/s per candidate and checks that each finds the same ``(t, index)`` as brute force.

    RAYTRACE_CPU_DEVICES=1 .venv/bin/python benchmarks/nearest_hit.py [--grids 3 11 22 45]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from raytrace import accel
from raytrace.camera import get_ray
from raytrace.ray import Ray
from raytrace.sampling import random_unit_vector
from raytrace.scenes_gen import wide_cover_scene
from raytrace.sphere import hit_spheres, nearest
from raytrace.world import camera_from_settings, prepare

LANES = 1024
CALLS = 8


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
    parser.add_argument("--widths", type=int, nargs="+", default=[16, 32, 64])
    args = parser.parse_args(argv)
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
        for width in args.widths:
            clusters = accel.build(*c64, width=width)
            fn = run(lambda r, lf, c=clusters, s=spheres: accel.nearest(c, s, r, lf))
            (t, i), seconds = timed(fn, rays, left)
            visits = jax.jit(jax.vmap(jax.vmap(lambda r, bt, c=clusters: boxes_entered(c, r, bt))))(
                rays, t_ref
            )
            hit = np.asarray(t_ref) < np.inf
            same = np.array_equal(np.asarray(t), np.asarray(t_ref)) and np.array_equal(
                np.asarray(i)[hit], np.asarray(i_ref)[hit]
            )
            mx = int(np.max(np.asarray(visits), axis=1).mean())
            print(
                f"| {n} | clusters of {width} ({clusters.lo.shape[0]}) | "
                f"{LANES * CALLS / seconds / 1e6:.2f} | {float(np.mean(visits)):.1f} | {mx} | "
                f"{same} |"
            )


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
    box_ray = Ray(accel._turn(clusters.axes, ray.origin), accel._turn(clusters.axes, ray.direction))
    entry = accel.box_entry(clusters.lo, clusters.hi, box_ray, t_hit)
    return jnp.sum((entry < jnp.inf) & (entry <= t_hit))


if __name__ == "__main__":
    main()
