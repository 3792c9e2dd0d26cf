"""This checkout against another (a baseline), side by side in one run: render seconds, rays/s,
the images themselves, and compile times cold and cached.

Each checkout runs in a process of its own (``PYTHONPATH`` its folder; JAX, NumPy and the rest
from this virtual environment), started once and then asked to render, one request at a time,
alternately: baseline, this one, baseline, ... so that load on a shared machine falls on both
alike. A render is timed by its own ``RenderStats.seconds`` (compilation excluded, both versions
report it the same way); each (scene, side) takes its fastest of ``--rounds`` and the ratio of
the medians is printed too. The two images of a scene, rendered with the same key, are
compared: bit for bit, or by how much they differ.

Compile seconds come from fresh processes with an empty persistent compilation cache (cold),
then from a second process reading that cache (cached), for each scene and side.

    git worktree add /tmp/raytrace-base <commit>        # the baseline
    .venv/bin/python benchmarks/before_after.py --baseline /tmp/raytrace-base \\
        --scenes lesson_camera lesson_wide final_cover --spp 16 --rounds 5

A scene is a built-in name or a scene file (``rt.save_scene`` writes one), which both
checkouts load.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CURRENT = HERE.parent

SERVER = r"""
import base64, json, sys
import jax
import raytrace as rt
rt.use_all_cpu_cores()
if sys.argv[1] == "cache":
    rt.enable_compilation_cache()
print(json.dumps({"ready": True, "devices": jax.device_count()}), flush=True)
for line in sys.stdin:
    req = json.loads(line)
    name = req["scene"]
    scene = rt.builtin_scene(name) if name in rt.BUILTIN_SCENES else rt.load_scene(name)
    scene = scene.with_camera(image_width=req["width"])
    image, stats = rt.render_with_stats(
        None, scene, jax.random.key(req["seed"]), req["spp"], req["depth"]
    )
    out = {"seconds": stats.seconds, "segments": stats.segments,
           "compile_seconds": stats.compile_seconds}
    if req.get("image"):
        out["image"] = base64.b64encode(jax.numpy.asarray(image).tobytes()).decode()
        out["shape"] = list(image.shape)
    print(json.dumps(out), flush=True)
"""


class Side:
    """One checkout's render server."""

    def __init__(self, label: str, root: Path, cache: str | None = None):
        self.label, self.root = label, root
        env = dict(os.environ, PYTHONPATH=str(root))
        if cache is not None:
            env["RAYTRACE_CACHE_DIR"] = cache
        self.proc = subprocess.Popen(
            [sys.executable, "-c", SERVER, "cache" if cache is not None else "nocache"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=str(root),
        )  # fmt: skip
        self.hello = json.loads(self.proc.stdout.readline())

    def render(self, **request) -> dict:
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        out = json.loads(self.proc.stdout.readline())
        if "image" in out:
            raw = base64.b64decode(out.pop("image"))
            out["image"] = np.frombuffer(raw, np.float32).reshape(out.pop("shape"))
        return out

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def compile_times(root: Path, scene: str, width: int, depth: int) -> tuple[float, float]:
    """``(cold, cached)`` compile seconds of a 1-spp render in fresh processes."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        for _ in ("cold", "cached"):
            side = Side("probe", root, cache=cache)
            try:
                out.append(side.render(scene=scene, width=width, spp=1, depth=depth, seed=0)[
                    "compile_seconds"])  # fmt: skip
            finally:
                side.close()
    return out[0], out[1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, help="the other checkout's folder")
    parser.add_argument("--scenes", nargs="+", default=["lesson_camera", "lesson_wide",
                                                        "final_cover"])  # fmt: skip
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--depth", type=int, default=50)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--no-compile", action="store_true", help="skip the compile times")
    args = parser.parse_args(argv)
    roots = {"baseline": Path(args.baseline).resolve(), "this": CURRENT}
    sides = {label: Side(label, root) for label, root in roots.items()}
    try:
        devices = {label: side.hello["devices"] for label, side in sides.items()}
        print(f"{os.cpu_count()} cores; devices {devices}; {args.width} px wide, {args.spp} spp, "
              f"depth {args.depth}; baseline {roots['baseline']}")  # fmt: skip
        results = {}
        for scene in args.scenes:
            request = {"scene": scene, "width": args.width, "depth": args.depth}
            for side in sides.values():  # compile, and one image each to compare
                side.render(**request, spp=1, seed=0)
            images = {k: s.render(**request, spp=args.spp, seed=1, image=True)["image"]
                      for k, s in sides.items()}  # fmt: skip
            diff = np.abs(images["this"].astype(np.float64) - images["baseline"])
            runs = {k: [] for k in sides}
            for r in range(args.rounds):
                for label, side in sides.items():
                    runs[label].append(side.render(**request, spp=args.spp, seed=2 + r))
            results[scene] = (runs, diff)
    finally:
        for side in sides.values():
            side.close()

    print("\n| scene | side | render s (best) | render s (median) | M rays/s (best) | "
          "this / baseline (median s) |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|")
    for scene, (runs, _) in results.items():
        med = {k: float(np.median([x["seconds"] for x in v])) for k, v in runs.items()}
        for label, rs in runs.items():
            best = min(rs, key=lambda x: x["seconds"])
            ratio = f"{med['this'] / med['baseline']:.3f}" if label == "this" else "-"
            print(f"| {scene} | {label} | {best['seconds']:.3f} | {med[label]:.3f} | "
                  f"{best['segments'] / best['seconds'] / 1e6:.2f} | {ratio} |")  # fmt: skip
    print("\n| scene | pixels bit for bit the same | max abs difference | mean abs difference |")
    print("|---|---:|---:|---:|")
    for scene, (_, diff) in results.items():
        same = float(np.mean(np.all(diff == 0, axis=-1)))
        print(f"| {scene} | {100 * same:.2f}% | {diff.max():.2e} | {diff.mean():.2e} |")
    if not args.no_compile:
        print("\n| scene | side | compile s cold | compile s cached |\n|---|---|---:|---:|")
        for scene in args.scenes:
            for label, root in roots.items():
                cold, cached = compile_times(root, scene, args.width, args.depth)
                print(f"| {scene} | {label} | {cold:.2f} | {cached:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
