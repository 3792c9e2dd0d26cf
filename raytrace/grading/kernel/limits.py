"""Resource limits of a submission's processes, and how much of a machine a process tree uses.

The worker calls :func:`apply_limits` first thing, before any student code runs, so the notebook
can lower the limits but never raise them. :func:`tree` and :func:`cpu_seconds` read ``/proc``:
the worker counts its kernel's CPU with them, the grader's watchdog its sandbox's.
"""

from __future__ import annotations

import dataclasses
import os


@dataclasses.dataclass(frozen=True)
class Limits:
    memory_mb: int = 3072  # the whole process tree, and the sandbox's /tmp and /dev/shm with it
    processes: int = 64
    file_mb: int = 256
    cpu_seconds: int = 1800


def apply_limits(limits: Limits) -> None:
    """Hard resource limits on this process and all it starts."""
    try:
        import resource
    except ImportError:  # Windows: only the time limits apply
        return
    mb = 2**20
    for which, value in (
        (resource.RLIMIT_AS, limits.memory_mb * mb),
        (resource.RLIMIT_FSIZE, limits.file_mb * mb),
        (resource.RLIMIT_CPU, limits.cpu_seconds),
        (resource.RLIMIT_NPROC, limits.processes),
        (resource.RLIMIT_CORE, 0),
    ):
        try:
            resource.setrlimit(which, (value, value))
        except (ValueError, OSError):
            pass


def limit_arguments(limits: Limits) -> list[str]:
    """The worker's flags that carry ``limits`` into the sandbox."""
    return ["--memory-mb", str(limits.memory_mb), "--processes", str(limits.processes),
            "--file-mb", str(limits.file_mb), "--cpu-seconds", str(limits.cpu_seconds)]  # fmt: skip


def not_dumpable() -> None:
    """Make this process non-dumpable (Linux): another process of the same user can then no
    longer open its ``/proc/PID/fd``, ``mem`` or ``environ``, nor attach a debugger to it."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(4, 0, 0, 0, 0)  # PR_SET_DUMPABLE = 4
    except (OSError, AttributeError):
        pass


def _stat(pid) -> list[bytes] | None:
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()
    except (OSError, IndexError):
        return None


def tree(root: int) -> list[int]:
    """``root`` and every process below it (read from /proc; empty when it is gone)."""
    children: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        stat = _stat(entry.name)
        if stat is not None:
            children.setdefault(int(stat[1]), []).append(int(entry.name))
    found, stack = [], [root]
    while stack:
        pid = stack.pop()
        found.append(pid)
        stack += children.get(pid, [])
    return found if os.path.exists(f"/proc/{root}") else []


def owned_by(uid: int) -> list[int]:
    """Every process whose real user id is ``uid``."""
    found = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/status", "rb") as f:
                for line in f:
                    if line.startswith(b"Uid:"):
                        if int(line.split()[1]) == uid:
                            found.append(int(entry.name))
                        break
        except (OSError, ValueError, IndexError):
            continue
    return found


def cpu_seconds(pids: list[int]) -> float:
    """CPU time used by ``pids`` and the children they have waited for (from /proc)."""
    total = 0
    for pid in pids:
        stat = _stat(pid)
        try:
            total += sum(int(x) for x in stat[11:15])  # utime, stime, cutime, cstime
        except (TypeError, ValueError):
            continue
    return total / os.sysconf("SC_CLK_TCK")


def resident_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/statm", "rb") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0
