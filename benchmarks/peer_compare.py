"""The issue's two tables from one run: the book's cover against a peer, and cost against
sphere count, raytrace (clusters and brute force) beside Mitsuba 3 LLVM.

Efficiency is ``1 / (variance x seconds)``, the variance of a pixel estimated from two
independent renders (``mean((a - b)²) / 2``) for every renderer alike, so no reference image
is needed and renderers with different random streams compare fairly.

    .venv/bin/python benchmarks/peer_compare.py --spp 4 \\
        --mitsuba /tmp/mitsuba-venv/bin/python [--llvm /usr/lib/x86_64-linux-gnu/libLLVM.so.19.1]

Without ``--mitsuba`` the peer's columns are left out. Mitsuba needs an LLVM of its own liking
(``DRJIT_LIBLLVM_PATH``, ``--llvm``): Debian's LLVM 14 and 15 fail to compile its kernels.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

import raytrace as rt
from raytrace import accel
from raytrace.render import render_prepared
from raytrace.scene import save_scene
from raytrace.scenes_gen import SCALING_GRIDS, wide_cover_scene
from raytrace.world import prepare

HERE = Path(__file__).resolve().parent


def measure(scene, spp, depth, clusters=True):
    """``(rays/s, efficiency)`` of raytrace on ``scene``: two independent renders after one that
    compiles."""
    camera, world = prepare(scene)
    if not clusters:
        world = accel.without_clusters(world)
    render_prepared(camera, world, jax.random.key(0), 1, depth)
    images, seconds, segments = [], 0.0, 0
    for seed in (1, 2):
        image, stats = render_prepared(camera, world, jax.random.key(seed), spp, depth)
        images.append(np.asarray(image, np.float64))
        seconds += stats.seconds / 2
        segments += stats.segments / 2
    variance = float(np.mean((images[0] - images[1]) ** 2) / 2)
    return segments / seconds, 1.0 / (variance * seconds)


def mitsuba(python, llvm, scene, spp, depth):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.json"
        save_scene(scene, path)
        env = dict(os.environ)
        if llvm:
            env["DRJIT_LIBLLVM_PATH"] = llvm
        out = subprocess.run(
            [python, str(HERE / "mitsuba_peer.py"), str(path), "--spp", str(spp),
             "--depth", str(depth), "--repeats", "1"],
            env=env, capture_output=True, text=True, check=True,
        )  # fmt: skip
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["rays_per_second"], result["efficiency"]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=4)
    parser.add_argument("--depth", type=int, default=50)
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--grids", type=int, nargs="+", default=list(SCALING_GRIDS))
    parser.add_argument("--mitsuba", metavar="PYTHON", help="a Python that has mitsuba")
    parser.add_argument("--llvm", help="DRJIT_LIBLLVM_PATH for Mitsuba")
    parser.add_argument("--no-brute", action="store_true", help="skip brute force (slow)")
    args = parser.parse_args(argv)
    rt.use_all_cpu_cores()
    device = f"{jax.device_count()} x {jax.devices()[0].device_kind}"
    print(f"raytrace on {device}; {args.width} px wide, {args.spp} spp, depth {args.depth}\n")

    cover = rt.builtin_scene("final_cover").with_camera(image_width=args.width)
    rows = [("raytrace, clusters", *measure(cover, args.spp, args.depth))]
    if not args.no_brute:
        rows.append(("raytrace, brute force", *measure(cover, args.spp, args.depth, False)))
    if args.mitsuba:
        rows.append(("Mitsuba 3 llvm_ad_rgb", *mitsuba(args.mitsuba, args.llvm, cover,
                                                      args.spp, args.depth)))  # fmt: skip
    peer = rows[-1][2] if args.mitsuba else None
    print("| book cover | M rays/s | efficiency | efficiency / Mitsuba's |")
    print("|---|---:|---:|---:|")
    for name, rps, eff in rows:
        ratio = f"{eff / peer:.2f}" if peer else "-"
        print(f"| {name} | {rps / 1e6:.2f} | {eff:.0f} | {ratio} |")

    print("\n| spheres | raytrace clusters M rays/s | raytrace brute force | Mitsuba 3 LLVM |")
    print("|---:|---:|---:|---:|")
    for grid in args.grids:
        scene = wide_cover_scene(grid).with_camera(image_width=args.width)
        fast = measure(scene, args.spp, args.depth)[0]
        brute = (
            "-" if args.no_brute else f"{measure(scene, args.spp, args.depth, False)[0] / 1e6:.3f}"
        )
        peer_rps = (
            f"{mitsuba(args.mitsuba, args.llvm, scene, args.spp, args.depth)[0] / 1e6:.3f}"
            if args.mitsuba
            else "-"
        )
        print(f"| {len(scene.spheres)} | {fast / 1e6:.3f} | {brute} | {peer_rps} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
