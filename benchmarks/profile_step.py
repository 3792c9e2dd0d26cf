"""Where the time of a wavefront step goes: intersection, shading, random numbers, the refill.

One device, the render's own step (``wavefront.step``) on a state taken far into a render (lanes
at every depth, a steady mix of camera rays and bounces). Two measurements:

* **ns per lane-step**: ``--steps`` steps in one jitted loop, CPU time (``time.process_time``;
  waiting for a core does not count), the median of ``--calls`` calls. Scenes given together are
  measured interleaved, call by call, so that load falls on them alike.
* **the split**: XLA's own profile of the same loop (``jax.profiler``, each compiled kernel
  timed), every kernel put in the part of the step its code comes from (the source locations
  XLA keeps): *random numbers* (code called from ``rng``), *camera rays* (``camera`` and the
  wavefront's drawing ahead), *intersection* (``accel``, ``sphere``, ``hittable``), *shading*
  (``kinds``, ``material``, ``sky``), *the step's bookkeeping* (the rest of ``wavefront.step``:
  the image, the refill's ranks and selects). The profiler adds a little to every kernel, so the split is a share, not
  a time; the first measurement is the time.

    RAYTRACE_CPU_DEVICES=1 .venv/bin/python benchmarks/profile_step.py [--scene final_cover]
        [--scene lesson_camera] [--scene grid45]   # gridN: scenes_gen.wide_cover_scene(N)
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import tempfile
import time

os.environ.setdefault("JAX_TRACEBACK_IN_LOCATIONS_LIMIT", "64")  # whole call stacks in the HLO

import jax
import numpy as np

import raytrace as rt
from raytrace import wavefront
from raytrace.scenes_gen import wide_cover_scene
from raytrace.world import prepare

PARTS = (  # (part, source files and functions): a kernel whose code calls any of them, in order
    ("random numbers", ("rng.py",)),
    ("camera rays", ("camera.py", "_draw", "_rays", "camera_path", "_slot_numbers")),
    ("intersection", ("accel.py", "sphere.py", "hittable.py")),
    ("shading", ("kinds.py", "material.py", "sky.py", "sampling.py")),
)
BOOKKEEPING = "the step's bookkeeping"


def scene_of(name: str, width: int):
    scene = wide_cover_scene(int(name[4:])) if name.startswith("grid") else rt.builtin_scene(name)
    return scene.with_camera(image_width=width)


def steady_state(scene, lanes: int, warm: int, steps: int):
    """``(advance, state)``: ``steps`` wavefront steps as one jitted call, and a state ``warm``
    steps into a long render."""
    camera, world = prepare(scene)
    camera = jax.tree.map(lambda x: x[None], camera)
    key = jax.random.key(1)
    impl, key_data = str(jax.random.key_impl(key)), jax.random.key_data(key[None])
    plan = wavefront.plan_for(camera, world, key_data, impl, 10_000, 50, 0, 1)

    def run(state, n):
        return jax.lax.fori_loop(0, n, lambda i, s: wavefront.step(camera, world, plan, s), state)

    start = jax.jit(lambda: wavefront.start(camera, world, plan, lanes, wavefront.slots_for(lanes)))
    state = jax.jit(lambda s: run(s, warm))(start())
    advance = jax.jit(lambda s: run(s, steps))
    jax.block_until_ready(advance(state))  # compiles
    return advance, state


def _frames(hlo: str):
    """``frame id -> [(file, function), ...]`` innermost first, from the HLO's stack frames."""
    part = lambda a, b: hlo.split(b)[0].split(a)[1]
    files = dict(re.findall(r'^(\d+) "(.*)"$', part("FileNames", "FunctionNames"), re.MULTILINE))
    funcs = dict(re.findall(r'^(\d+) "(.*)"$', part("FunctionNames", "FileLocations"), re.MULTILINE))
    locs = {
        m[0]: (files[m[1]].rsplit("/", 1)[-1], funcs[m[2]])
        for m in re.findall(
            r"^(\d+) \{file_name_id=(\d+) function_name_id=(\d+)", part("FileLocations",
                                                                           "StackFrames"), re.MULTILINE)
    }  # fmt: skip
    parents = {
        m[0]: (m[1], m[2])
        for m in re.findall(r"^(\d+) \{file_location_id=(\d+) parent_frame_id=(\d+)",
                            hlo.split("StackFrames")[1], re.MULTILINE)
    }  # fmt: skip

    def chain(fid):
        out, seen = [], set()
        while fid in parents and fid not in seen:
            seen.add(fid)
            loc, fid = parents[fid]
            out.append(locs[loc])
        return out

    return chain


def _part_of(stack) -> str:
    for part, names in PARTS:
        if any(file in names or function.split(".")[0] in names for file, function in stack):
            return part
    return BOOKKEEPING


def kernel_parts(hlo: str) -> dict[str, str]:
    """Each kernel's (fusion's) part of the step: the majority over its operations."""
    chain = _frames(hlo)
    out = {}
    for m in re.finditer(r"%([\w.\-]+) = [^\n]*?\b(fusion|while|conditional|copy|scatter|"
                         r"gather|reduce-window)\(([^\n]*)", hlo):  # fmt: skip
        name, rest = m.group(1), m.group(3)
        ids = re.findall(r"stack_frame_id=(\d+)", rest)
        called = re.search(r"calls=(%[\w.\-]+)", rest)
        if called and m.group(2) == "fusion":
            start = hlo.find(called.group(1) + " (")
            if start >= 0:
                ids += re.findall(r"stack_frame_id=(\d+)", hlo[start : hlo.find("\n}\n", start)])
        votes = collections.Counter(_part_of(chain(i)) for i in ids)
        out[name] = votes.most_common(1)[0][0] if votes else BOOKKEEPING
    return out


def split(advance, state, reps: int = 3) -> dict[str, float]:
    """Each part's share of the profiled kernels' time (self time: a loop's own overhead, not
    its body's kernels)."""
    parts = kernel_parts(advance.lower(state).compile().as_text())
    with tempfile.TemporaryDirectory() as folder:
        with jax.profiler.trace(folder, create_perfetto_trace=True):
            for _ in range(reps):
                state = advance(state)
            jax.block_until_ready(state)
        (path,) = glob.glob(f"{folder}/**/*.trace.json.gz", recursive=True)
        with gzip.open(path) as f:
            events = [e for e in json.load(f)["traceEvents"] if e.get("ph") == "X"]
    by_thread = collections.defaultdict(list)
    for e in events:
        by_thread[e.get("pid"), e.get("tid")].append(e)
    for thread in by_thread.values():  # self time: minus the events nested inside
        thread.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack = []
        for e in thread:
            while stack and stack[-1]["ts"] + stack[-1]["dur"] <= e["ts"]:
                stack.pop()
            e["self"] = e["dur"]
            if stack:
                stack[-1]["self"] -= e["dur"]
            stack.append(e)
    total = collections.Counter()
    for e in events:
        if e["name"] in parts:
            total[parts[e["name"]]] += e["self"]
    whole = sum(total.values())
    return {part: total[part] / whole for part in [*(p for p, _ in PARTS), BOOKKEEPING]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", action="append", help="a builtin scene or gridN (repeatable)")
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--lanes", type=int, default=wavefront.DEFAULT_LANES)
    parser.add_argument("--steps", type=int, default=64)
    parser.add_argument("--calls", type=int, default=15)
    parser.add_argument("--no-split", action="store_true", help="only the ns per lane-step")
    args = parser.parse_args(argv)
    names = args.scene or ["final_cover"]
    runs = {name: steady_state(scene_of(name, args.width), args.lanes, 200, args.steps)
            for name in names}  # fmt: skip
    cpu = {name: [] for name in names}
    for _ in range(args.calls):
        for name, (advance, state) in runs.items():
            c0 = time.process_time()
            state = jax.block_until_ready(advance(state))
            cpu[name].append(time.process_time() - c0)
            runs[name] = (advance, state)
    device = f"{jax.device_count()} x {jax.devices()[0].device_kind}"
    print(f"{device}; {args.lanes} lanes, {args.steps} steps a call, {args.calls} calls\n")
    header = "| scene | ns per lane-step (median CPU) |"
    if not args.no_split:
        header += "".join(f" {part} |" for part, _ in PARTS) + f" {BOOKKEEPING} |"
    print(header)
    print("|---|---:|" + "---:|" * (0 if args.no_split else len(PARTS) + 1))
    for name, (advance, state) in runs.items():
        ns = float(np.median(cpu[name])) * 1e9 / (args.steps * args.lanes)
        row = f"| {name} | {ns:.0f} |"
        if not args.no_split:
            row += "".join(f" {100 * share:.0f}% |" for share in split(advance, state).values())
        print(row, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
