"""Running notebooks in real Jupyter kernels (nbclient) and reading what they printed: shared by
the notebook tests and the class-grading tests."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from raytrace.grading import notebooks

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "exercises" / "source"
POINTS = re.compile(r"\((\w+)\): (\d+) / (\d+) points")
TOTAL = re.compile(r"Total: (\d+) / (\d+) points")


def build_solutions(folder: Path) -> dict[str, Path]:
    """Every exercise's solution notebook, built from its source into ``folder``."""
    built = notebooks.build(SOURCE, folder, solution=True)
    for path, text in built.items():
        path.write_text(text, encoding="utf-8")
    return {p.stem: p for p in built}


def execute(path: Path, workdir: Path) -> nbformat.NotebookNode:
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(workdir)}}
    )
    client.execute()
    return nb


def printed(nb) -> str:
    return "".join(
        out.get("text", "")
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.outputs
        if out.output_type == "stream"
    )


def errors(nb) -> list[str]:
    return [
        f"{out.ename}: {out.evalue}"
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.outputs
        if out.output_type == "error"
    ]


def check_cell_scores(nb) -> dict[str, tuple[int, int]]:
    return {m[0]: (int(m[1]), int(m[2])) for m in POINTS.findall(printed(nb))}
