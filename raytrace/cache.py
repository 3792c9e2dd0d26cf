"""A persistent cache of compiled kernels, so a second run starts in about a second.

JAX can store compiled XLA executables on disk and reuse them when the same kernel (same shapes,
same static structure) is compiled again. The cache lives in a folder of this user's own
(``$RAYTRACE_CACHE_DIR``, else ``$XDG_CACHE_HOME/raytrace/jax``, else ``~/.cache/raytrace/jax``),
created readable by its owner only: whoever can write to it can make this process run code.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax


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


__all__ = ["default_cache_dir", "enable_compilation_cache"]
