"""Run one submission in its own Jupyter kernel and score it: ``python -m raytrace.grading.worker``.

The batch grader starts one of these per notebook, in a fresh folder holding only a copy of the
notebook, with a memory limit that the kernel inherits. Every code cell runs with a time limit;
a cell that raises or runs too long is interrupted and the next cell runs. A cell that kills the
kernel (out of memory, ``os._exit``) is skipped and the notebook is run again without it. The
last cell, added here, scores every question with the same ``run_question`` as the notebook's
check cells and prints the scores after a marker the notebook cannot know.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
import time
from pathlib import Path

from .core import short

OUTPUT_LIMIT = 20_000  # characters of output kept per cell: a notebook that prints megabytes
RESTARTS = 3  # how many cells may kill the kernel before the submission is given up on


def _client_class():
    from nbclient import NotebookClient

    class CappedClient(NotebookClient):
        """Keeps at most ``OUTPUT_LIMIT`` characters of each cell's output, drops the rest."""

        def __init__(self, *args, marker: str, **kwargs):
            super().__init__(*args, **kwargs)
            self.marker = marker  # the scores' line is kept whatever was printed before it
            self.kept: dict[int, int] = {}  # characters kept so far, per cell

        def output(self, outs, msg, display_id, cell_index):
            scores = self.marker in msg["content"].get("text", "")
            if self.kept.get(cell_index, 0) > OUTPUT_LIMIT and not scores:
                return None
            out = super().output(outs, msg, display_id, cell_index)
            if out is not None:
                self.kept[cell_index] = self.kept.get(cell_index, 0) + len(json.dumps(out))
            return out

    return CappedClient


def limit_memory(megabytes: int) -> bool:
    """Cap this process's address space (the kernel it starts inherits the cap). False where the
    platform has no ``resource`` module (Windows): there only the time limits apply."""
    try:
        import resource
    except ImportError:
        return False
    if megabytes > 0:
        limit = megabytes * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return True


def grade_cell_source(exercise: str, marker: str) -> str:
    return (
        "import raytrace.grading as _raytrace_grading\n"
        f"_raytrace_grading.report({exercise!r}, globals(), {marker!r})"
    )


def run(notebook_path: Path, exercise: str, timeout: float, grade_timeout: float) -> dict:
    import nbformat
    from nbclient.exceptions import DeadKernelError

    t0 = time.perf_counter()
    marker = f"RAYTRACE-GRADE-{secrets.token_hex(16)}:"
    skipped: dict[int, str] = {}
    events: list[str] = []
    for _ in range(RESTARTS + 1):
        nb = nbformat.read(notebook_path, as_version=4)
        for cell in nb.cells:  # a submission's saved outputs are not its results
            if cell.cell_type == "code":
                cell.outputs = []
        nb.cells.append(nbformat.v4.new_code_cell(grade_cell_source(exercise, marker)))
        grade_index = len(nb.cells) - 1
        for index, reason in skipped.items():
            nb.cells[index].source = "# skipped by the grader: " + reason
        client = _client_class()(
            nb,
            timeout=int(timeout),
            timeout_func=lambda cell: grade_timeout if marker in cell.source else int(timeout),
            allow_errors=True,
            interrupt_on_timeout=True,
            error_on_timeout={
                "ename": "CellTimeoutError",
                "evalue": f"the cell ran longer than {timeout:g} s and was interrupted",
                "traceback": [],
            },
            kernel_name="python3",
            resources={"metadata": {"path": str(notebook_path.parent)}},
            marker=marker,
        )
        current = None
        try:
            with client.setup_kernel():
                for index, cell in enumerate(nb.cells):
                    if cell.cell_type == "code":
                        current = index
                        client.execute_cell(cell, index)
            break
        except (DeadKernelError, RuntimeError, TimeoutError) as err:
            if current is None or current == grade_index:
                events.append(f"the kernel died while grading: {short(err)}")
                break
            reason = f"it stopped the kernel ({type(err).__name__}; out of memory?)"
            skipped[current] = reason
            events.append(f"cell {current + 1}: {reason}; the notebook ran again without it")
    else:
        events.append(f"gave up after {RESTARTS} cells stopped the kernel")

    errors = []
    for index, cell in enumerate(nb.cells[:grade_index]):
        if cell.cell_type != "code":
            continue
        for out in cell.get("outputs", []):
            if out.get("output_type") == "error":
                if out.get("ename") == "KeyboardInterrupt":  # the interrupt sent on timeout
                    text = f"CellTimeoutError: ran longer than {timeout:g} s and was interrupted"
                else:
                    text = f"{out.get('ename')}: {out.get('evalue')}"
                errors.append({"cell": index + 1, "error": short(text)})
    for index, reason in skipped.items():
        errors.append({"cell": index + 1, "error": reason})

    questions = None
    for out in nb.cells[grade_index].get("outputs", []):
        text = out.get("text", "") if out.get("output_type") == "stream" else ""
        for line in text.splitlines():
            if line.startswith(marker):
                questions = json.loads(line[len(marker) :])
        if out.get("output_type") == "error":
            events.append(
                f"grading failed: {short(out.get('ename', '') + ': ' + out.get('evalue', ''))}"
            )
    return {
        "questions": questions,
        "cell_errors": sorted(errors, key=lambda e: e["cell"]),
        "events": events,
        "seconds": round(time.perf_counter() - t0, 2),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m raytrace.grading.worker")
    parser.add_argument("notebook", type=Path)
    parser.add_argument("exercise")
    parser.add_argument("result", type=Path)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--grade-timeout", type=float, default=300.0)
    parser.add_argument("--memory-mb", type=int, default=3072)
    args = parser.parse_args(argv)
    token = sys.stdin.readline().strip()  # the grader's secret: it vouches for the result file
    limit_memory(args.memory_mb)
    os.environ.update(
        {
            "RAYTRACE_GRADING": "1",
            "RAYTRACE_CHECK_SECONDS": str(args.timeout),
            "RAYTRACE_CPU_DEVICES": "1",
            "MPLBACKEND": "Agg",
            "PYDEVD_DISABLE_FILE_VALIDATION": "1",
        }
    )
    result = run(args.notebook.resolve(), args.exercise, args.timeout, args.grade_timeout)
    result["token"] = token
    tmp = args.result.with_name(args.result.name + ".tmp")
    tmp.write_text(json.dumps(result), encoding="utf-8")
    os.replace(tmp, args.result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
