"""One JAX CPU device per core, so a render can run a wavefront on each.

XLA runs one computation on one CPU thread; the renderer splits its samples into one shard per
device instead. JAX fixes its CPU device count when its backend starts, so this must run before
any JAX computation: importing ``raytrace`` first does it. Set ``RAYTRACE_CPU_DEVICES=1`` (or
configure ``jax_num_cpu_devices`` yourself) to opt out.
"""

from __future__ import annotations

import os

import jax


def use_all_cpu_cores() -> None:
    wanted = os.environ.get("RAYTRACE_CPU_DEVICES")
    if wanted:
        if not wanted.strip().isdigit() or int(wanted) < 1:
            raise ValueError(f"RAYTRACE_CPU_DEVICES must be a whole number >= 1, got {wanted!r}")
        count = int(wanted)
    elif hasattr(os, "sched_getaffinity"):  # the cores this process may run on (Linux)
        count = min(len(os.sched_getaffinity(0)), 8)
    else:
        count = min(os.cpu_count() or 1, 8)
    if count <= 1 or jax.config.jax_num_cpu_devices not in (-1, 1):
        return  # nothing to do, or the user chose already
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except RuntimeError:
        pass  # JAX already started: keep its devices
