"""Whole renders at several lane counts, interleaved: does a wider wavefront render faster?

A step's fixed cost is spread over more lanes when there are more of them
(``benchmarks/profile_step.py --lanes N``), but the last steps of a render, when few paths are
left, cost as much as full ones. This times whole renders (``render_with_stats``' seconds,
compilation excluded) of each scene at each lane count, round after round, and prints the best
time of each against the first lane count's, and whether the image is the same bit for bit
(the same samples summed in another order may differ in the last bit).

    .venv/bin/python benchmarks/lanes.py --spp 16 --lanes 1024 2048 4096 8192 \\
        --scenes lesson_camera lesson_wide final_cover
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

import raytrace as rt


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--lanes", type=int, nargs="+", default=[1024, 2048, 4096, 8192])
    parser.add_argument("--scenes", nargs="+", default=["lesson_camera", "final_cover"])
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    rt.use_all_cpu_cores()
    rt.enable_compilation_cache()
    key = jax.random.key(7)
    seconds: dict = {}
    images: dict = {}
    for _ in range(args.rounds):
        for name in args.scenes:
            scene = rt.builtin_scene(name).with_camera(image_width=args.width)
            for lanes in args.lanes:
                image, stats = rt.render_with_stats(None, scene, key, args.spp, 50, lanes=lanes)
                seconds.setdefault((name, lanes), []).append(stats.seconds)
                images.setdefault((name, lanes), np.asarray(image))
    print(f"{jax.device_count()} x {jax.devices()[0].device_kind}; {args.width} px wide, "
          f"{args.spp} spp, depth 50; best of {args.rounds}\n")  # fmt: skip
    print("| scene | lanes | render s | / first | same image |")
    print("|---|---:|---:|---:|---|")
    for name in args.scenes:
        first = min(seconds[name, args.lanes[0]])
        for lanes in args.lanes:
            best = min(seconds[name, lanes])
            same = np.array_equal(images[name, lanes], images[name, args.lanes[0]])
            print(f"| {name} | {lanes} | {best:.3f} | {best / first:.3f} | {same} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
