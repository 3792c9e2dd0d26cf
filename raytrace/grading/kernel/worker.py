"""Run one submission's cells in its own kernel, then run its functions for the grader.

``python -m raytrace.grading.kernel.worker NOTEBOOK FOLDER --timeout S`` runs inside the sandbox
(see ``grading/sandbox.py``), as untrusted as the notebook: the grader believes nothing it says
and only ever reads plain values from it, within a byte budget. It talks to the grader over a
channel (one end of a socket pair, ``--channel-fd``), one JSON object a line:

1. ``{"event": "kernel"}`` once the kernel is up (before any student code has run: a failure
   before this line is the grader's, and the submission is tried again);
2. every code cell runs with a time limit (a cell that raises or hangs is interrupted and the
   next one runs; a cell that kills the kernel, or does not stop within a few seconds of the
   interrupt, is skipped and the notebook runs again without it), then
   ``{"event": "cells", "cell_errors": [...], "events": [...]}``;
3. for each request line ``{"id": N, "seconds": S, ...}`` it writes the request to ``FOLDER``,
   has the kernel answer it (``serve.handle``) within ``S`` seconds, and sends back
   ``{"id": N, "reply": ...}``. A call that hangs is interrupted; a kernel that will not come
   back is restarted and the notebook's cells run again. ``{"op": "helper", ...}`` installs a
   correct version of an earlier question's function (``serve.install``), again after every
   restart.

The kernel talks to this process over local socket files (ZeroMQ's ``ipc`` transport), not TCP
ports: kernels started at once can never pick the same port.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from .limits import Limits, apply_limits, cpu_seconds, not_dumpable, tree

OUTPUT_LIMIT = 20_000  # characters of output kept per cell: a notebook that prints megabytes
RESTARTS = 3  # how many times the kernel may die before the submission is given up on
STARTUP_SECONDS = 150  # a loaded machine can take a minute to start a kernel (the grader waits 180)
WALL_FACTOR = 4  # a cell or call may use --timeout seconds of CPU, and 4 times that of the clock
GRACE_SECONDS = 5  # after an interrupt, how long a kernel has to stop before it is killed
REPLY_LIMIT = 8 * 2**20  # bytes of one reply: far above any honest answer (the grader's limit)


def short(message: str, limit: int = 300) -> str:
    message = " ".join(str(message).split())
    return message if len(message) <= limit else message[: limit - 3] + "..."


def _client_class():
    from nbclient import NotebookClient

    class CappedClient(NotebookClient):
        """Keeps at most ``OUTPUT_LIMIT`` characters of each cell's output, drops the rest."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.kept: dict[int, int] = {}  # characters kept so far, per cell

        def output(self, outs, msg, display_id, cell_index):
            if self.kept.get(cell_index, 0) > OUTPUT_LIMIT:
                return None
            out = super().output(outs, msg, display_id, cell_index)
            if out is not None:
                self.kept[cell_index] = self.kept.get(cell_index, 0) + len(json.dumps(out))
            return out

    return CappedClient


class Kernel:
    """The submission's notebook in a kernel, its cells run once; then requests, one at a time."""

    def __init__(self, notebook: Path, folder: Path, timeout: float, send):
        self.notebook, self.folder, self.timeout, self.send = notebook, folder, timeout, send
        self.skipped: dict[int, str] = {}
        self.events: list[str] = []
        self.helpers: list[str] = []  # request names of the helpers installed, in order
        self.deaths = 0
        self.client = None
        self.killed: str | None = None  # why the deadline killed the kernel, if it did

    # -- the notebook's cells ------------------------------------------------------------------

    def start(self, announce: bool = False) -> list[dict]:
        """A fresh kernel with every cell run (those that killed a kernel before are skipped)."""
        import nbformat
        from nbclient.exceptions import DeadKernelError

        while True:
            nb = nbformat.read(self.notebook, as_version=4)
            cells = [c for c in nb.cells if c.cell_type == "code"]
            for cell in cells:
                cell.outputs = []  # a submission's saved outputs are not its results
            nb.cells = cells
            for index, reason in self.skipped.items():
                nb.cells[index].source = "# skipped by the grader: " + reason
            self._new_client(nb)
            if announce:
                self.send({"event": "kernel"})
                announce = False
            current = None
            try:
                for index, cell in enumerate(nb.cells):
                    current = index
                    with self._deadline(self.timeout):
                        self.client.execute_cell(cell, index)
                current = None
                self._execute(f"import raytrace.grading.kernel.serve as _rt_serve\n"
                              f"_rt_serve.start({str(self.folder)!r})", 60)  # fmt: skip
                for name in self.helpers:
                    self._execute(f"_rt_serve.install({name!r})", 60)
                return self._cell_errors(nb)
            except (DeadKernelError, RuntimeError, TimeoutError) as err:
                self._stop()
                self.deaths += 1
                if current is None or self.deaths > RESTARTS:
                    self.events.append(f"gave up: the kernel died {self.deaths} times")
                    return self._cell_errors(nb)
                reason = self.killed or f"it stopped the kernel ({type(err).__name__}; out of memory?)"
                self.killed = None
                self.skipped[current] = reason
                self.events.append(f"cell {current + 1}: {reason}; the notebook ran again without it")

    def _new_client(self, nb):
        self.nb = nb
        self.client = _client_class()(
            nb,
            # A backstop only: the deadline interrupts at the limit and kills soon after.
            timeout=int(self.timeout * WALL_FACTOR + GRACE_SECONDS + 30),
            allow_errors=True,
            interrupt_on_timeout=True,
            error_on_timeout={
                "ename": "CellTimeoutError",
                "evalue": f"the cell ran longer than {self.timeout:g} s and was interrupted",
                "traceback": [],
            },
            kernel_name="python3",
            startup_timeout=STARTUP_SECONDS,
            resources={"metadata": {"path": str(self.notebook.parent)}},
        )
        self.client.km = self.client.create_kernel_manager()
        self.client.km.transport = "ipc"  # socket files, not TCP ports that kernels could share
        self.client.km.ip = str(self.folder / "kernel")
        self.client.start_new_kernel()
        self.client.start_new_kernel_client()

    def _stop(self):
        with contextlib.suppress(Exception):
            if self.client is not None and self.client.km is not None:
                self.client.km.shutdown_kernel(now=True)

    def _cell_errors(self, nb) -> list[dict]:
        errors = []
        for index, cell in enumerate(nb.cells):
            for out in cell.get("outputs", []):
                if out.get("output_type") == "error":
                    if out.get("ename") == "KeyboardInterrupt":  # the interrupt sent on timeout
                        text = f"CellTimeoutError: ran longer than {self.timeout:g} s"
                    else:
                        text = f"{out.get('ename')}: {out.get('evalue')}"
                    errors.append({"cell": index + 1, "error": short(text)})
        for index, reason in self.skipped.items():
            errors.append({"cell": index + 1, "error": reason})
        return sorted(errors, key=lambda e: e["cell"])

    # -- the grader's requests -----------------------------------------------------------------

    def _execute(self, source: str, seconds: float):
        import nbformat

        cell = nbformat.v4.new_code_cell(source)
        index = len(self.nb.cells)
        self.nb.cells.append(cell)
        try:
            with self._deadline(seconds):
                self.client.execute_cell(cell, index)
        finally:
            self.nb.cells.pop()
            self.client.kept.pop(index, None)
        return cell

    @contextlib.contextmanager
    def _deadline(self, seconds: float):
        """Interrupt the kernel once its processes have used ``seconds`` of CPU in the block, or
        ``WALL_FACTOR`` times that by the clock; kill it when it has not stopped
        ``GRACE_SECONDS`` after the interrupt (a cell that ignores SIGINT).

        Time limits count CPU, not the clock: on a machine busy with other work a correct
        function takes longer by the clock but not in CPU, and must not lose its points for
        that. The clock still stops a cell that sleeps."""
        km = self.client.km
        try:
            root = km.provisioner.process.pid
        except AttributeError:  # no local process to measure: nbclient's clock alone applies
            yield
            return
        start, t0 = cpu_seconds(tree(root)), time.monotonic()
        done = threading.Event()

        def watch():
            interrupted = None
            while not done.wait(0.25):
                now = time.monotonic()
                if interrupted is None:
                    over_cpu = cpu_seconds(tree(root)) - start > seconds
                    if over_cpu or now - t0 > seconds * WALL_FACTOR:
                        interrupted = now
                        self._signal(signal.SIGINT)
                elif now - interrupted > GRACE_SECONDS:
                    self.killed = (f"it did not stop within {GRACE_SECONDS} s of being "
                                   f"interrupted at its time limit, so the kernel was stopped")  # fmt: skip
                    self._signal(signal.SIGKILL)
                    return

        thread = threading.Thread(target=watch, daemon=True)
        thread.start()
        try:
            yield
        finally:
            done.set()
            thread.join()

    def _signal(self, signum: int) -> None:
        """``signum`` to the kernel's process group (as jupyter_client's own interrupt does),
        from any thread."""
        provisioner = self.client.km.provisioner
        for target in (lambda: os.killpg(provisioner.pgid, signum),
                       lambda: os.kill(provisioner.process.pid, signum)):  # fmt: skip
            try:
                target()
                return
            except (OSError, AttributeError, TypeError):
                continue

    def install(self, request: dict) -> dict:
        """Install a helper the grader sent (and remember it for restarts)."""
        name = f"h{request['id']:d}"
        (self.folder / f"{name}.json").write_text(json.dumps(request), encoding="utf-8")
        self.helpers.append(name)
        cell = self._execute(f"_rt_serve.install({name!r})", 60)
        failed = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
        if failed:
            return {"error": {"type": "GraderError", "message": short(failed[0].get("evalue"))}}
        return {"value": {"py": None}}

    def call(self, request: dict) -> dict:
        """The reply to one request (plain data; never raises for what the student did)."""
        from nbclient.exceptions import DeadKernelError

        name = f"r{request['id']:d}"
        reply_path = self.folder / f"{name}.reply"
        (self.folder / f"{name}.json").write_text(json.dumps(request), encoding="utf-8")
        seconds = float(request.get("seconds", self.timeout))
        try:
            self._execute(f"_rt_serve.handle({name!r})", seconds)
            if reply_path.exists():
                return self._read_reply(reply_path)
            if self._responsive():
                return {"error": {"type": "TimedOut", "message": f"{seconds:g} s"}}
            self.events.append("a call hung the kernel; it was restarted")
        except (DeadKernelError, RuntimeError, TimeoutError, ValueError):
            self.events.append(self.killed or "a call killed the kernel; it was restarted")
            self.killed = None
        self._stop()
        self.deaths += 1
        if self.deaths <= RESTARTS:
            self.start()
            return {"error": {"type": "KernelDied", "message": "the kernel stopped during the call"}}
        return {"error": {"type": "KernelDied", "message": "the kernel stopped for good"}}

    @staticmethod
    def _read_reply(path: Path) -> dict:
        if path.stat().st_size > REPLY_LIMIT:
            size = path.stat().st_size / 2**20
            return {"error": {"type": "TooLarge",
                              "message": f"the function returned {size:.0f} MB of data"}}  # fmt: skip
        return json.loads(path.read_text(encoding="utf-8"))

    def _responsive(self) -> bool:
        cell = self._execute("pass", 5)
        return not any(o.get("output_type") == "error" for o in cell.get("outputs", []))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m raytrace.grading.kernel.worker")
    parser.add_argument("notebook", type=Path)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--memory-mb", type=int, default=3072)
    parser.add_argument("--processes", type=int, default=64)
    parser.add_argument("--file-mb", type=int, default=256)
    parser.add_argument("--cpu-seconds", type=int, default=1800)
    parser.add_argument("--channel-fd", type=int, default=None)
    args = parser.parse_args(argv)
    apply_limits(Limits(args.memory_mb, args.processes, args.file_mb, args.cpu_seconds))
    not_dumpable()  # the kernel (same user) cannot read this process's memory through /proc
    # The grader talks to this process over one end of a socket pair: a socket cannot be
    # opened again through /proc/PID/fd, and the kernel does not inherit it, so no code the
    # kernel runs can write into the grader's channel. (Without --channel-fd: stdin/stdout.)
    if args.channel_fd is not None:
        link = socket.socket(fileno=args.channel_fd)
        channel, requests = link.makefile("w", encoding="utf-8"), link.makefile("r", encoding="utf-8")
    else:
        channel, requests = os.fdopen(os.dup(1), "w", encoding="utf-8"), sys.stdin
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)  # the kernel inherits file descriptors 1 and 2: give it somewhere to write
    os.environ.update(
        {
            "RAYTRACE_GRADING": "1",
            "RAYTRACE_CPU_DEVICES": "1",
            "MPLBACKEND": "Agg",
            "PYDEVD_DISABLE_FILE_VALIDATION": "1",
        }
    )

    def send(message: dict) -> None:
        channel.write(json.dumps(message) + "\n")
        channel.flush()

    for key in ("HOME", "JUPYTER_RUNTIME_DIR", "IPYTHONDIR", "MPLCONFIGDIR", "XDG_CACHE_HOME"):
        if os.environ.get(key):
            Path(os.environ[key]).mkdir(parents=True, exist_ok=True)
    work = args.folder / "work"  # the kernel's own folder: a copy of the notebook, writable
    work.mkdir(parents=True, exist_ok=True)
    notebook = work / "submission.ipynb"
    notebook.write_bytes(args.notebook.read_bytes())
    kernel = Kernel(notebook, args.folder.resolve(), args.timeout, send)
    t0 = time.perf_counter()
    cell_errors = kernel.start(announce=True)
    send({"event": "cells", "cell_errors": cell_errors, "events": kernel.events,
          "seconds": round(time.perf_counter() - t0, 2)})  # fmt: skip
    for line in requests:
        try:
            request = json.loads(line)
        except ValueError:
            continue
        if not isinstance(request, dict) or request.get("op") == "bye":
            break
        reply = kernel.install(request) if request.get("op") == "helper" else kernel.call(request)
        send({"id": request.get("id"), "reply": reply, "events": kernel.events[-20:]})
    kernel._stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
