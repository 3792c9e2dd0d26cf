"""What XLA compiled a wavefront step into: its kernels, biggest first, by operations done.

XLA's CPU compiler fuses element-wise work into loops, and it copies a cheap producer into every
loop that reads it: a value computed once per lane but read by a ``[lanes, boxes]`` loop is
computed again for every box. Time on a CPU follows the operations those loops do, so this reads
the compiled step (``wavefront.step`` in a ``fori_loop``, as ``profile_step.py`` runs it) and
lists the kernels of the loop body by *elements x operations* (the elements of the kernel's
output, times the arithmetic in its fused computation: parameters, constants, broadcasts, slices
and bitcasts not counted), then the total and the kernel count (each kernel launch costs about a
microsecond on its own, whatever its size).

    .venv/bin/python benchmarks/hlo_ops.py --scene final_cover [--lanes 1024] [--top 12]

It found, for instance, that clipping the boxes' entries at the ground's hit made XLA repeat the
ground's sphere test in the slab test of every box (83 operations per box and ray, 45 without).
"""

from __future__ import annotations

import argparse
import re

import jax

from raytrace import wavefront
from raytrace.world import prepare

_FREE = re.compile(r" (parameter|constant|bitcast|broadcast|slice|get-tuple-element|tuple)\(")
_KERNEL = re.compile(r"%([\w.\-]+) = (.*?) (fusion|gather|scatter|conditional|while|copy|sort)\(")


def _computations(text: str) -> dict[str, str]:
    out = {}
    for block in re.split(r"\n(?=\S)", text):
        m = re.match(r"(?:ENTRY )?%?([\w.\-]+)", block)
        if m:
            out[m.group(1)] = block
    return out


def _elements(shape: str) -> int:
    sizes = [1]
    for dims in re.findall(r"[a-z0-9]+\[([0-9,]*)\]", shape):
        n = 1
        for d in filter(None, dims.split(",")):
            n *= int(d)
        sizes.append(n)
    return max(sizes)


def kernels(text: str, body: str) -> list[tuple[int, str, str, int]]:
    """``(elements x operations, name, output shape, operations)`` of each kernel of ``body``."""
    comps = _computations(text)
    rows = []
    for line in comps[body].splitlines()[1:]:
        m = _KERNEL.search(line)
        if not m:
            continue
        name, shape, _ = m.groups()
        called = re.search(r"calls=%([\w.\-]+)", line)
        ops = 1
        if called:
            ops = sum(
                1
                for op in comps.get(called.group(1), "").splitlines()[1:]
                if " = " in op and not _FREE.search(op)
            )
        rows.append((_elements(shape) * ops, name, shape.split("{")[0], ops))
    return sorted(rows, reverse=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="final_cover")
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--lanes", type=int, default=wavefront.DEFAULT_LANES)
    parser.add_argument("--top", type=int, default=12)
    args = parser.parse_args(argv)
    from profile_step import scene_of  # a sibling script (its folder is on the path)

    camera, world = prepare(scene_of(args.scene, args.width))
    camera = jax.tree.map(lambda x: x[None], camera)
    key = jax.random.key(1)
    impl, key_data = str(jax.random.key_impl(key)), jax.random.key_data(key[None])
    plan = wavefront.plan_for(camera, world, key_data, impl, 10_000, 50, 0, 1)
    slots = wavefront.slots_for(args.lanes)
    state = jax.jit(lambda: wavefront.start(camera, world, plan, args.lanes, slots))()

    def steps(s):
        return jax.lax.fori_loop(0, 8, lambda i, s: wavefront.step(camera, world, plan, s), s)

    text = jax.jit(steps).lower(state).compile().as_text()
    loops = re.findall(r"while\(%[\w.\-]+\), condition=%[\w.\-]+, body=%([\w.\-]+)", text)
    entry = _computations(text)
    # The outermost loop (the fori_loop over steps) is the one in the entry computation.
    main_body = next(b for b in loops if any(
        f"body=%{b}" in block for name, block in entry.items() if block.startswith("ENTRY")
    ))  # fmt: skip
    branches = [b for group in re.findall(r"branch_computations=\{([^}]*)\}", text)
                for b in re.findall(r"%([\w.\-]+)", group)]  # fmt: skip
    labels = {main_body: "the step"}
    labels.update({b: "a loop inside it (one iteration)" for b in loops if b != main_body})
    labels.update({b: "a branch of a conditional (when taken)" for b in branches})
    for body, label in labels.items():
        rows = kernels(text, body)
        total = sum(r[0] for r in rows)
        print(f"\n{label}, {body}: {len(rows)} kernels, {total / args.lanes:,.0f} operations per lane")
        print("| elements x operations per lane | kernel | output | operations |")
        print("|---:|---|---|---:|")
        for work, name, shape, ops in rows[: args.top]:
            print(f"| {work / args.lanes:,.0f} | {name} | {shape} | {ops} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
