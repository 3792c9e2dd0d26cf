"""A persistent cache of compiled kernels, so a second run starts in a fraction of a second.

JAX can store compiled XLA executables on disk and reuse them when the same kernel (same shapes,
same static structure) is compiled again. The cache lives in a folder of this user's own
(``$RAYTRACE_CACHE_DIR``, else ``$XDG_CACHE_HOME/raytrace/jax``, else ``~/.cache/raytrace/jax``),
created readable by its owner only: whoever can write to it can make this process run code.

JAX's cache still traces and lowers the Python program before it can look the kernel up: for
the renderer's kernel that is most of a second. ``compiled`` goes one step further for the
kernels raytrace itself builds: it keeps the executable with what it was compiled for (the
source of this package, the JAX and jaxlib versions, the devices, the settings that change a
trace, and the shapes, types and placement of every argument), and a later process that asks
for the same loads it without tracing anything. Anything it cannot vouch for (a checker such
as ``jax_debug_key_reuse`` or ``jax_debug_nans`` on, whose work happens while tracing; code
from outside this package in the kernel) is compiled as usual. A kept kernel is compiled in the
process that keeps it, never taken from JAX's cache (``_compile_here`` says why), and tried once
when loaded: a file that loads but does not run is compiled again, never trusted.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp


def default_cache_dir() -> Path:
    if os.environ.get("RAYTRACE_CACHE_DIR"):
        return Path(os.environ["RAYTRACE_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "raytrace" / "jax"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``path`` (default: ``default_cache_dir()``).
    Returns the folder, or None when it cannot be created (then nothing changes)."""
    folder = Path(path) if path is not None else default_cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


# --- executables kept with what they were compiled for ---------------------------------------

_CHECKERS = ("jax_debug_key_reuse", "jax_debug_nans", "jax_debug_infs", "jax_disable_jit",
             "jax_enable_checks")  # fmt: skip
"""Settings whose work happens while tracing: with any of them on, every kernel is traced."""

_TRACE_SETTINGS = ("jax_default_matmul_precision", "jax_numpy_rank_promotion",
                   "jax_threefry_partitionable", "jax_default_prng_impl",
                   "jax_numpy_dtype_promotion")  # fmt: skip
"""Settings that change what a trace produces: part of an executable's key."""


@functools.cache
def _source_digest() -> str:
    """A digest of every Python file of this package: an edit makes every kept executable
    stale."""
    digest = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _leaf_key(x) -> str:
    aval = jax.typeof(x)
    placed = str(x.sharding) if isinstance(x, jax.Array) else "host"
    return f"{aval.str_short()}|{getattr(aval, 'weak_type', False)}|{placed}"


def executable_key(args, static) -> str | None:
    """The key of the executable for ``args`` (a pytree) and ``static`` (what else fixes the
    program: a name, the static arguments; ``XLA_FLAGS`` count too: XLA compiles by them), or
    None when it cannot be kept (a checker on, no persistent cache, arguments that do not
    pickle)."""
    if not jax.config.jax_compilation_cache_dir or any(
        getattr(jax.config, name, False) for name in _CHECKERS
    ):
        return None
    try:
        import jaxlib

        leaves, treedef = jax.tree.flatten(args)
        structure = pickle.dumps(treedef)
        devices = jax.devices()
        parts = [
            "raytrace-executable-1", _source_digest(), jax.__version__, jaxlib.__version__,
            jax.default_backend(), str(len(devices)), ",".join(d.device_kind for d in devices),
            str(jnp.result_type(float)), f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}",
            *(f"{n}={getattr(jax.config, n, None)}" for n in _TRACE_SETTINGS),
            repr(static), hashlib.sha256(structure).hexdigest(), *map(_leaf_key, leaves),
        ]  # fmt: skip
    except Exception:  # noqa: BLE001 - a tree that does not pickle, an older JAX: compile as usual
        return None
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def _compile_here(jitted, args):
    """``jitted.lower(*args).compile()``, compiled in this process, never read from JAX's
    persistent cache: an executable JAX loaded from there does not serialize whole on a CPU
    (the code of its kernels is left out, and a later process that loads it fails with
    "Function ... not found"; seen with jaxlib 0.10.2). So a kernel to keep is compiled with
    JAX's cache off (``reset_cache`` makes JAX read the setting again, before and after).
    None where this JAX cannot turn its cache off so: the caller then compiles as usual and
    keeps nothing."""
    try:
        from jax.experimental.compilation_cache import compilation_cache as jax_cache

        old = jax.config.jax_enable_compilation_cache
    except (ImportError, AttributeError):  # a JAX without them: compiled as usual, not kept
        return None
    jax_cache.reset_cache()
    jax.config.update("jax_enable_compilation_cache", False)
    try:
        return jitted.lower(*args).compile()
    finally:
        jax.config.update("jax_enable_compilation_cache", old)
        jax_cache.reset_cache()


def compiled(jitted, args, static, *, keep: bool = True, probe=None):
    """``jitted.lower(*args).compile()``, or the executable an earlier process compiled for
    the same key (``executable_key``), loaded without tracing; a new one is kept for the next
    process (compiled here, not taken from JAX's cache: ``_compile_here``; written whole, then
    renamed: never half a file). ``keep=False``: compile as usual (the caller knows of code in
    the kernel that the key does not cover). ``probe(executable)``: a cheap call that must
    succeed, run on a loaded executable before it is trusted; a file that loads but does not
    run is deleted and compiled again."""
    key = executable_key(args, static) if keep else None
    try:
        from jax.experimental import serialize_executable
    except ImportError:  # a JAX without it: compile as usual
        key = None
    if key is None:
        return jitted.lower(*args).compile()
    path = Path(jax.config.jax_compilation_cache_dir) / "raytrace-executables" / f"{key}.bin"
    try:
        payload, in_tree, out_tree = pickle.loads(path.read_bytes())
        executable = serialize_executable.deserialize_and_load(payload, in_tree, out_tree)
        if probe is not None:
            jax.block_until_ready(probe(executable))
        return executable
    except FileNotFoundError:
        pass
    except Exception:  # noqa: BLE001 - unreadable, from another build, or does not run: again
        path.unlink(missing_ok=True)
    executable = _compile_here(jitted, args)
    if executable is None:
        return jitted.lower(*args).compile()
    part = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        blob = pickle.dumps(serialize_executable.serialize(executable))
        with tempfile.NamedTemporaryFile(dir=path.parent, delete=False, suffix=".part") as f:
            part = f.name
            f.write(blob)
        os.replace(part, path)
    except Exception:  # noqa: BLE001 - a cache that cannot be written changes nothing
        if part is not None:
            Path(part).unlink(missing_ok=True)
    return executable


__all__ = ["compiled", "default_cache_dir", "enable_compilation_cache", "executable_key"]
