"""raytrace against Mitsuba 3 LLVM on the book's cover, side by side, with checks first.

Both render the same scene file with the book's rules: raytrace's wavefront, and
``benchmarks/mitsuba_peer.py`` (the book's integrator as one Mitsuba ``SamplingIntegrator``
kernel). Before a ratio is printed, the two must agree on what they computed:

* **segments per sample** (raytrace counts them; the peer counts them in an AOV) within 2%:
  otherwise one of them traces work the book does not (or skips some);
* **the mean colour** of the image, channel by channel, within 1%: otherwise they do not render
  the same picture (a missing bounce, a wrong material, a darker sky...).

Then, in rounds that alternate the two renderers (so that load on a shared machine falls on both
alike), each renders two independent images at each ``--spp``; efficiency is
``1 / (variance x seconds)``, the variance of a pixel estimated from the pair
(``mean((a - b)²) / 2``, no reference needed), seconds without compilation for both (raytrace's
``RenderStats.seconds``; the peer's renders after a warm-up that compiles). The table gives, per
spp, the median over rounds of each one's efficiency and rays/s, and of the efficiency ratio
taken within each round. A failed check exits with status 1 and prints no ratio.

    python3 -m venv /tmp/mitsuba-venv          # its own environment: never raytrace's
    /tmp/mitsuba-venv/bin/pip install mitsuba==3.9.1 numpy
    apt-get install libllvm19                  # Debian's LLVM 14 and 15 cannot compile Dr.Jit's
    .venv/bin/python benchmarks/peer_compare.py --mitsuba /tmp/mitsuba-venv/bin/python \\
        --llvm /usr/lib/x86_64-linux-gnu/libLLVM.so.19.1 --spp 8 32 --rounds 3

``--scene`` takes any scene file or built-in name (default ``final_cover``, 400x225, depth 50);
``--width`` changes its width. Both use the cores this process may run on (raytrace one device
per core, Mitsuba as many threads): ``taskset -c 0 .venv/bin/python benchmarks/peer_compare.py
...`` compares one core with the same one.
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
from raytrace.scene import load_scene, save_scene

HERE = Path(__file__).resolve().parent
SEGMENTS_TOLERANCE = 0.02
COLOR_TOLERANCE = 0.01


def raytrace_pair(scene, spp, depth, seed):
    """Two independent renders: ``(seconds, segments per sample, rays/s, mean colour,
    variance)``."""
    images, seconds, segments, samples = [], 0.0, 0, 0
    for k in (seed, seed + 1):
        image, stats = rt.render_with_stats(None, scene, jax.random.key(k), spp, depth)
        images.append(np.asarray(image, np.float64))
        seconds += stats.seconds / 2
        segments += stats.segments
        samples += stats.samples
    a, b = images
    return {
        "seconds": seconds,
        "segments_per_sample": segments / samples,
        "rays_per_second": segments / 2 / seconds,
        "mean_color": (0.5 * (a + b)).mean(axis=(0, 1)).tolist(),
        "variance": float(np.mean((a - b) ** 2) / 2),
    }


def mitsuba_pair(python, llvm, scene_path, spp, depth, threads):
    env = dict(os.environ)
    if llvm:
        env["DRJIT_LIBLLVM_PATH"] = llvm
    out = subprocess.run(
        [python, str(HERE / "mitsuba_peer.py"), str(scene_path), "--spp", str(spp),
         "--depth", str(depth), "--repeats", "1", "--threads", str(threads)],
        env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if out.returncode:  # say what the peer said (a missing module, a missing LLVM), not a trace
        sys.exit(f"peer_compare: the Mitsuba peer failed ({python}, exit {out.returncode}):\n"
                 f"{out.stderr.strip()[-2000:]}")  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def check(ours, peer) -> list[str]:
    """What disagrees between the two renders (empty: they computed the same thing)."""
    problems = []
    a, b = ours["segments_per_sample"], peer["segments_per_sample"]
    if abs(a - b) > SEGMENTS_TOLERANCE * a:
        problems.append(f"segments per sample: raytrace {a:.4f}, peer {b:.4f}")
    for channel, x, y in zip("RGB", ours["mean_color"], peer["mean_color"], strict=True):
        if abs(x - y) > COLOR_TOLERANCE * x:
            problems.append(f"mean {channel}: raytrace {x:.5f}, peer {y:.5f}")
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mitsuba", metavar="PYTHON", required=True, help="a Python with mitsuba")
    parser.add_argument("--llvm", help="DRJIT_LIBLLVM_PATH for Mitsuba (LLVM 19 works)")
    parser.add_argument("--scene", default="final_cover", help="a built-in name or scene file")
    parser.add_argument("--width", type=int, help="image width (default: the scene's)")
    parser.add_argument("--spp", type=int, nargs="+", default=[8, 32])
    parser.add_argument("--depth", type=int, default=50)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    # The same cores for both: raytrace a device per core this process may use, Mitsuba as many
    # threads (``taskset -c 0 ...`` compares one core with one core).
    rt.use_all_cpu_cores()
    threads = jax.device_count()
    name = args.scene
    scene = rt.builtin_scene(name) if name in rt.BUILTIN_SCENES else load_scene(name)
    if args.width:
        scene = scene.with_camera(image_width=args.width)
    c = scene.camera
    device = f"{jax.device_count()} x {jax.devices()[0].device_kind}"
    print(f"{name}, {c.image_width}x{c.image_height}, depth {args.depth}; raytrace on {device}, "
          f"Mitsuba on {threads} threads; {args.rounds} rounds\n")  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.json"
        save_scene(scene, path)
        rt.render_with_stats(None, scene, jax.random.key(0), 1, args.depth)  # compiles
        rounds = {spp: [] for spp in args.spp}
        for r in range(args.rounds):
            for spp in args.spp:  # alternately: load falls on both alike
                ours = raytrace_pair(scene, spp, args.depth, 2 * r + 1)
                peer = mitsuba_pair(args.mitsuba, args.llvm, path, spp, args.depth, threads)
                problems = check(ours, peer)
                if problems:
                    print(f"{spp} spp: the two disagree, no ratio:", "; ".join(problems))
                    return 1
                ours["efficiency"] = 1.0 / (ours["variance"] * ours["seconds"])
                rounds[spp].append((ours, peer))
                print(f"round {r + 1}, {spp} spp: raytrace {ours['rays_per_second'] / 1e6:.2f} "
                      f"M rays/s, peer {peer['rays_per_second'] / 1e6:.2f}; efficiency ratio "
                      f"{ours['efficiency'] / peer['efficiency']:.3f}", flush=True)  # fmt: skip
    med = lambda xs: float(np.median(xs))
    print("\n| spp | renderer | segments / sample | mean colour | M rays/s | efficiency | "
          "efficiency / Mitsuba's |")  # fmt: skip
    print("|---:|---|---:|---|---:|---:|---:|")
    for spp, pairs in rounds.items():
        ratio = med([o["efficiency"] / p["efficiency"] for o, p in pairs])
        for label, k in (("raytrace", 0), ("Mitsuba 3 llvm_ad_rgb", 1)):
            runs = [pair[k] for pair in pairs]
            colour = ", ".join(f"{x:.4f}" for x in np.mean([x["mean_color"] for x in runs], 0))
            print(f"| {spp} | {label} | {med([x['segments_per_sample'] for x in runs]):.4f} | "
                  f"{colour} | {med([x['rays_per_second'] for x in runs]) / 1e6:.2f} | "
                  f"{med([x['efficiency'] for x in runs]):.0f} | "
                  f"{ratio if k == 0 else 1.0:.3f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
