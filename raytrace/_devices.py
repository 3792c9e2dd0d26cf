"""One JAX CPU device per core, so a render can run a wavefront on each.

XLA runs one computation on one CPU thread; the renderer splits its samples into one shard per
device instead. JAX fixes its CPU device count when its backend starts, so this must be asked for
before any JAX computation. Importing ``raytrace`` changes nothing: call
``raytrace.use_all_cpu_cores()`` first thing (the CLI does). ``RAYTRACE_CPU_DEVICES=N`` chooses
the count (1 opts out); a ``jax_num_cpu_devices`` you configured yourself is left alone.
"""

from __future__ import annotations

import os

import jax

from .validate import whole_at_least


def _wanted() -> int:
    wanted = os.environ.get("RAYTRACE_CPU_DEVICES")
    if wanted:
        text = wanted.strip()
        value = int(text) if text.isdigit() else wanted  # else: refused, by name, as it is
        return whole_at_least("RAYTRACE_CPU_DEVICES", value)
    if hasattr(os, "sched_getaffinity"):  # the cores this process may run on (Linux)
        return min(len(os.sched_getaffinity(0)), 8)
    return min(os.cpu_count() or 1, 8)


def use_all_cpu_cores() -> int:
    """Ask JAX for one CPU device per core (at most 8; ``RAYTRACE_CPU_DEVICES`` overrides).
    Returns the CPU device count JAX will use.

    Call it before anything runs on JAX. If JAX has already started with another count, it
    raises ``RuntimeError`` saying so, rather than silently rendering on one core.
    """
    count = _wanted()
    configured = jax.config.jax_num_cpu_devices
    if configured not in (-1, count):  # the user chose already (or an earlier call did)
        return configured
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except RuntimeError:  # the backend is up: its device count is fixed
        have = len(jax.devices("cpu"))
        if have == count:
            return count
        raise RuntimeError(
            f"raytrace.use_all_cpu_cores() was called after JAX started with {have} CPU "
            f"device(s); call it before any JAX computation to get {count} (or set "
            "RAYTRACE_CPU_DEVICES=1 to keep one)"
        ) from None
    return count
