"""What one wavefront step spends, part by part, and the whole step beside an older renderer.

``render``'s step (``render._step``) does, for every lane: derive the bounce's key, find the
nearest hit, shade and scatter, add finished paths to the image, and give lanes whose path ended
the next sample (a fresh camera ray and its keys, built in a compacted set of ``slots`` when
they fit, see ``render.REFILL_SHARES``).

Parts: each is timed alone, jitted, repeated inside one ``fori_loop`` (so a call's dispatch,
~30 us on this machine, is not counted; each repeat also sums its outputs, a few ns per lane),
on a state taken from a real render of the scene a few steps in (lanes at mixed depths), brute
force beside the clusters. The whole step is timed in the render's own loop (``_kernels``'
``advance``, ``--steps`` steps a call); see ``whole_step``. One device.

    RAYTRACE_CPU_DEVICES=1 .venv/bin/python benchmarks/profile_step.py [--grid 11] [--lanes 1024]
    git worktree add /tmp/render-old <commit>   # the renderer to compare against
    RAYTRACE_CPU_DEVICES=1 .venv/bin/python benchmarks/profile_step.py --steps-only \
        --old /tmp/render-old/raytrace/render.py --slots 'all;512' \
        --scene final_cover --scene lesson_camera
    .venv/bin/python benchmarks/profile_step.py --renders --old /tmp/render-old/raytrace/render.py

``--steps-only`` prints only the whole-step rows, one per scene and variant (``--slots``:
``render_prepared``'s ``_slots``; "all": a camera ray per lane every step); ``--old`` adds the
given ``render.py`` as the first variant, loaded in the same process and interleaved with the
others. ``--renders`` times whole renders instead (every device, as ``raytrace render``).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import inspect
import time

import jax
import jax.numpy as jnp
import numpy as np

import raytrace as rt
from raytrace import accel
from raytrace.hittable import Interval
from raytrace.scenes_gen import wide_cover_scene
from raytrace.trace import bounce
from raytrace.world import prepare

R = importlib.import_module("raytrace.render")  # the module: the package exports a function


def load_old(path):
    """An older checkout's ``raytrace/render.py``, loaded beside this one (as
    ``raytrace._render_old``, so it shares every other module), for a side-by-side run."""
    spec = importlib.util.spec_from_file_location("raytrace._render_old", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def has_slots(module):
    return "slots" in inspect.signature(module._kernels).parameters


def best_of(fn, *args, repeats=7):
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def in_loop(fn, args, perturb, n=40):
    """Seconds per call of ``fn(*perturb(args, c))``, ``n`` calls in one kernel; ``c`` is a zero
    that depends on the previous call's outputs, so no call can be hoisted or skipped."""

    def run(args):
        def body(_, c):
            out = fn(*perturb(args, c))
            total = sum(jnp.sum(x.astype(jnp.float32)) for x in jax.tree.leaves(out))
            return c + total * 0.0  # not folded away: 0 * inf is nan

        return jax.lax.fori_loop(0, n, body, jnp.float32(0))

    return best_of(jax.jit(run), args) / n


def _kernels(module, lanes, impl, slots):
    if has_slots(module):
        return module._kernels(1, lanes, impl, slots)
    return module._kernels(1, lanes, impl)


def whole_step(world, camera, lanes, variants=((R, None),), steps=64, spp=64, depth=50, calls=24):
    """The render's own loop, for each of ``variants`` (``(module, slots)``: a renderer module
    and ``slots`` for its ``_kernels``, None: the default), their calls interleaved so that load
    falls on them alike. Every variant traces the same samples in the same order, so call ``i``
    of each covers the same part of the image: per variant, ``(wall ns per lane-step of its
    fastest call, segments per lane-step, CPU ns per lane-step over all calls, the median over
    calls of its CPU time / the first variant's)``. CPU time (``time.process_time``, all
    threads) is the steadier figure on a loaded machine: waiting for a core does not count."""
    camera = jax.tree.map(lambda x: x[None], camera)
    key_data = jax.random.key_data(jax.random.key(1)[None])
    impl = str(jax.random.key_impl(jax.random.key(1)))
    runs = []
    for module, slots in variants:
        start, advance, shard = _kernels(module, lanes, impl, slots)
        state = start(camera, world, key_data, spp, depth, shard)
        state = advance(camera, world, key_data, spp, depth, 8, shard, state)  # compile, mix
        runs.append({"advance": advance, "shard": shard, "state": state, "wall": [], "cpu": []})
    segments = []
    for _ in range(calls):
        for run in runs:
            before = float(np.sum(np.asarray(run["state"].segments)))
            t0, c0 = time.perf_counter(), time.process_time()
            run["state"] = run["advance"](
                camera, world, key_data, spp, depth, steps, run["shard"], run["state"]
            )
            done = float(np.sum(np.asarray(run["state"].segments))) - before
            run["wall"].append(time.perf_counter() - t0)
            run["cpu"].append(time.process_time() - c0)
        segments.append(done)
    n = steps * lanes
    first = np.asarray(runs[0]["cpu"])
    return [
        (
            min(r["wall"]) * 1e9 / n,
            float(np.mean(segments)) / n,
            sum(r["cpu"]) * 1e9 / (n * calls),
            float(np.median(np.asarray(r["cpu"]) / first)),
        )
        for r in runs
    ]


def parts(world, one_camera, lanes, spp=4, depth=50, warm_steps=6):
    """ns per lane of each part of a step, timed alone."""
    camera = jax.tree.map(lambda x: x[None], one_camera)
    key = jax.random.key(1)
    impl = str(jax.random.key_impl(key))
    slots = R.refill_slots(lanes)
    n_slots = max(slots, default=lanes)
    plan = R._plan(camera, jax.random.key_data(key[None]), impl, spp, depth, 0, 1, slots)
    state = jax.jit(lambda c, w: R._init(c, w, plan, lanes))(camera, world)
    step = jax.jit(lambda c, w, s: R._step(c, w, plan, s))
    for _ in range(warm_steps):
        state = step(camera, world, state)
    k_path = jax.random.wrap_key_data(state.k_path, impl=impl)
    keys = jax.vmap(jax.random.fold_in)(k_path, state.bounces)
    path = state.path
    n_images = state.image.shape[0]

    def nudge_path(p, c):  # the same path, its origin moved by a data-dependent zero
        return p._replace(ray=p.ray._replace(origin=p.ray.origin + c))

    def nearest(world, path):
        return jax.vmap(
            lambda p: world.nearest(world.shapes, p.ray, Interval(), p.leaving, p.inside, False)
        )(path)

    def scatter_add(image, sample, radiance):
        def body(_, img):
            return img.at[(sample + img[0, 0].astype(jnp.int32)) % n_images].add(radiance)

        return jax.lax.fori_loop(0, 40, body, image)

    table = {
        "key derivation (fold_in per bounce)": in_loop(
            lambda kd, b: jax.random.key_data(
                jax.vmap(jax.random.fold_in)(jax.random.wrap_key_data(kd, impl=impl), b)
            ),
            (state.k_path, state.bounces),
            lambda a, c: (a[0], a[1] + c.astype(jnp.int32)),
        ),
        "intersection (nearest hit)": in_loop(
            nearest, (world, path), lambda a, c: (a[0], nudge_path(a[1], c))
        ),
        "bounce (intersection + shading + scatter)": in_loop(
            lambda w, k, p: jax.vmap(bounce, in_axes=(None, 0, 0))(w, k, p),
            (world, keys, path),
            lambda a, c: (a[0], a[1], nudge_path(a[2], c)),
        ),
        "fresh camera paths, every lane": in_loop(
            lambda s: R._start_paths(camera, plan, s),
            (state.sample,),
            lambda a, c: (a[0] + c.astype(jnp.int32),),
        ),
        f"camera rays for {n_slots} slots, gathered into the lanes": in_loop(
            lambda s, r: jax.tree.map(lambda x: x[r], R._camera_rays(camera, plan, s[:n_slots])),
            (state.sample, jnp.minimum(jnp.arange(lanes), n_slots - 1)),
            lambda a, c: (a[0] + c.astype(jnp.int32), a[1]),
        ),
        "image scatter-add": best_of(
            jax.jit(scatter_add), state.image, state.sample, path.throughput
        )
        / 40,
        "ranks for the refill (a cumsum; a matmul form took ~6 less, unseen in a step)": in_loop(
            lambda b: jnp.cumsum(b > 0, dtype=jnp.int32),
            (state.bounces,),
            lambda a, c: (a[0] + c.astype(jnp.int32),),
        ),
    }
    table = {name: seconds * 1e9 / lanes for name, seconds in table.items()}
    wall, _, cpu, _ = whole_step(world, one_camera, lanes)[0]
    table["whole step, in the render's loop (fastest call)"] = wall
    table["whole step, in the render's loop (CPU time, all calls)"] = cpu
    return table


def whole_renders(names, width, spp, variants, repeats):
    """Rays/s of whole renders (every device, as ``raytrace render``), variants interleaved;
    compile seconds are the first render's (the later ones compile nothing)."""
    print(f"whole renders, {width} px wide, {spp} spp, depth 50, {jax.device_count()} devices")
    print(f"| scene | slots | M rays/s (best of {repeats}) | compile s |")
    print("|---|---|---:|---:|")
    for name in names:
        camera, world = prepare(_scene(name, width))
        best = {}
        for _ in range(repeats):
            for i, (module, slots) in enumerate(variants):
                kw = {} if slots is None else {"_slots": slots}
                _, stats = module.render_prepared(camera, world, jax.random.key(0), spp, 50, **kw)
                old = best.get(i, (0.0, stats.compile_seconds))  # the first call compiles
                best[i] = (max(old[0], stats.rays_per_second), old[1])
        for i, (rays, compile_s) in best.items():
            label = _label(*variants[i])
            print(f"| {name} | {label} | {rays / 1e6:.3f} | {compile_s:.1f} |")


def _label(module, slots, lanes=None):
    if not has_slots(module):
        return "every lane (older checkout)"
    sizes = module.refill_slots(lanes or R.default_lanes()) if slots is None else slots
    return ",".join(map(str, sizes)) or "every lane"


def _parse_slots(text):
    """ "512" -> (512,); "128,512" -> (128, 512); "all" -> () (a ray per lane every step)."""
    return () if text == "all" else tuple(int(n) for n in text.split(","))


def _scene(name, width):
    if name.startswith("grid"):
        return wide_cover_scene(int(name[4:])).with_camera(image_width=width)
    return rt.builtin_scene(name).with_camera(image_width=width)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=11, help="11: the book's cover (487 spheres)")
    parser.add_argument("--lanes", type=int, default=R.DEFAULT_LANES)
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--steps-only", action="store_true", help="only the whole-step rows")
    parser.add_argument("--scene", action="append", help="a builtin scene, or gridN (repeatable)")
    parser.add_argument(
        "--slots", default="", help='variants to compare, ";"-separated: "all;512;128,512"'
    )
    parser.add_argument("--steps", type=int, default=64, help="steps per timed call")
    parser.add_argument("--renders", action="store_true", help="instead: whole renders' rays/s")
    parser.add_argument("--old", help="an older render.py to run beside this one, interleaved")
    parser.add_argument("--spp", type=int, default=10, help="--renders: samples per pixel")
    parser.add_argument("--repeats", type=int, default=3, help="--renders: renders per variant")
    args = parser.parse_args(argv)
    variants = [(R, None)]
    if has_slots(R) and args.slots:
        variants = [(R, _parse_slots(v)) for v in args.slots.split(";")]
    if args.old:
        variants.insert(0, (load_old(args.old), None))
    if args.steps_only:
        print(f"{args.lanes} lanes, device {jax.devices()[0].device_kind}")
        print(
            "| scene | slots | ns per lane-step, fastest call | segments per lane-step "
            "| CPU ns per lane-step | CPU time / first row's (median of calls) |"
        )
        print("|---|---|---:|---:|---:|---:|")
        for name in args.scene or ["final_cover", "lesson_camera"]:
            camera, world = prepare(_scene(name, args.width))
            rows = whole_step(world, camera, args.lanes, variants, args.steps)
            for (module, slots), (wall, used, cpu, ratio) in zip(variants, rows, strict=True):
                label = _label(module, slots, args.lanes)
                print(f"| {name} | {label} | {wall:.0f} | {used:.3f} | {cpu:.0f} | {ratio:.3f} |")
        return
    if args.renders:
        rt.use_all_cpu_cores()  # as the CLI does (RAYTRACE_CPU_DEVICES overrides)
        whole_renders(
            args.scene or ["final_cover", "lesson_camera"],
            args.width,
            args.spp,
            variants,
            args.repeats,
        )
        return
    scene = wide_cover_scene(args.grid).with_camera(image_width=args.width)
    camera, world = prepare(scene)
    worlds = {"brute force": accel.without_clusters(world), "clusters": world}
    results = {name: parts(w, camera, args.lanes) for name, w in worlds.items()}
    n = len(scene.spheres)
    print(f"{n} spheres, {args.lanes} lanes, device {jax.devices()[0].device_kind}; ns per lane")
    print("| part of a step | " + " | ".join(results) + " |")
    print("|---|" + "---:|" * len(results))
    for part in results["clusters"]:
        print(f"| {part} | " + " | ".join(f"{r[part]:.0f}" for r in results.values()) + " |")


if __name__ == "__main__":
    main()
