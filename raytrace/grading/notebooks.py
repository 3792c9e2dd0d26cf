"""Exercise notebooks from one source each: a percent script with the solutions marked.

``exercises/source/NN-name.py`` is the only copy an instructor edits. Cells start at ``# %%``
(``# %% [markdown]`` for text, each line behind ``# ``). Inside a code cell the lines between
``### BEGIN SOLUTION`` and ``### END SOLUTION`` are the answer: the student notebook gets
``raise NotImplementedError()`` in their place, the solution notebook keeps them (markers removed).
A ``# %% [answer] ID`` cell is a written answer: a markdown cell (its text the prompt) that the
student writes in and the grader collects, by ``ID``, for the instructor to mark by hand.
Both are written with cleared outputs and stable cell ids, so building twice gives the same bytes
and a test can tell when a committed student notebook is stale.
"""

from __future__ import annotations

import re
from pathlib import Path

BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
# The setup cell, the first code cell of every notebook. It must not import JAX (nor raytrace,
# which imports JAX) before the course's versions are installed: a module imported at one
# version stays in memory at that version until the kernel restarts.
SETUP = """\
# Setup: run this cell first. Where raytrace is missing (Colab, a fresh Jupyter) it installs the
# course's raytrace and the versions the course pins (a minute, once), and makes sure this
# running kernel uses them: if it had other versions loaded, it restarts once.
import importlib.metadata, importlib.util, os, pathlib, subprocess, sys

INSTALL = {install!r}  # where the course installs raytrace from (raytrace exercises --install-source)
MODULES = {{"pillow": "PIL"}}  # pinned packages imported under another name


def course_pin():
    spec = importlib.util.find_spec("raytrace")  # found, not imported: importing loads JAX
    path = pathlib.Path(spec.origin).parent / "constraints" / "course.txt"
    pairs = (line.split("#")[0].strip().split("==") for line in path.read_text().splitlines())
    return {{p[0].strip().lower(): p[1].strip() for p in pairs if len(p) == 2}}


def on_disk(name):
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def pip_install(*what):
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", *what], check=True)
    importlib.invalidate_caches()


colab = "google.colab" in sys.modules
fresh = importlib.util.find_spec("raytrace") is None
if fresh:
    here = pathlib.Path.cwd()
    checkout = next((p for p in (here, *here.parents) if (p / "pyproject.toml").exists()
                     and (p / "raytrace" / "__init__.py").exists()), None)
    source = str(checkout) if checkout else INSTALL
    if not source:
        raise RuntimeError("raytrace is not installed, and this notebook names nowhere to install it "
                           "from: ask your instructor for the course's copy of the notebooks")
    if "://" not in source and not source.startswith("git+"):
        source = pathlib.Path(source).resolve().as_uri()
    pip_install(f"raytrace[notebook] @ {{source}}")
pin = course_pin()
if any(on_disk(name) != version for name, version in pin.items()) and (fresh or colab):
    pip_install(*(f"{{name}}=={{version}}" for name, version in pin.items()))
stale = {{name: getattr(sys.modules[MODULES.get(name, name)], "__version__", "?")
         for name in pin if MODULES.get(name, name) in sys.modules}}
stale = {{name: v for name, v in stale.items() if v != pin[name]}}
if stale:
    print("Restarting the kernel: it has " + ", ".join(f"{{n}} {{v}}" for n, v in stale.items())
          + " loaded, the course uses " + ", ".join(f"{{n}} {{pin[n]}}" for n in stale)
          + ". When it is back, run this cell again.", flush=True)
    try:
        get_ipython().kernel.do_shutdown(True)  # noqa: F821 - Jupyter's: a restart, not a crash
    except (NameError, AttributeError):
        pass
    import time

    time.sleep(1)  # the line above reaches the notebook before the kernel goes
    os._exit(0)  # Jupyter and Colab start a fresh kernel at once
else:
    if colab:  # rt.interactive's sliders are widgets: Colab draws them only when asked to
        from google.colab import output

        output.enable_custom_widget_manager()
    import raytrace.versions

    raytrace.versions.check_pinned()  # warns, naming each package not at the course's version"""
CELL = re.compile(r"^# %%(.*)$")
ANSWER = re.compile(r"^\[answer\] ([a-z0-9]+(?:-[a-z0-9]+)*)$")  # a written answer's header
STUB = ("# YOUR CODE HERE", "raise NotImplementedError()")
ANSWER_PLACEHOLDER = "**Your answer:** _write it here (double-click this cell)._"


class SourceError(ValueError):
    """An exercise source that cannot be turned into notebooks (names the file and line)."""


def parse(text: str, source: str = "<source>") -> list[tuple[str, str]]:
    """``[(cell_type, text), ...]`` of a percent script; a written answer's type is
    ``"answer:ID"``."""
    cells: list[tuple[str, list[str]]] = []
    seen: set[str] = set()
    for number, line in enumerate(text.splitlines(), start=1):
        match = CELL.match(line)
        if match:
            header = match.group(1).strip()
            answer = ANSWER.match(header)
            if answer:
                if answer.group(1) in seen:
                    raise SourceError(f"{source}:{number}: a second answer {answer.group(1)!r}")
                seen.add(answer.group(1))
                cells.append((f"answer:{answer.group(1)}", []))
            elif header in ("", "[markdown]"):
                cells.append(("markdown" if header else "code", []))
            else:
                raise SourceError(f"{source}:{number}: unknown cell header {line!r}")
        elif not cells:
            if line.strip():
                raise SourceError(f"{source}:{number}: text before the first '# %%'")
        elif cells[-1][0] != "code":
            if line and not line.startswith("#"):
                raise SourceError(f"{source}:{number}: a markdown line must start with '#'")
            cells[-1][1].append(line[2:] if line.startswith("# ") else line[1:])
        else:
            cells[-1][1].append(line)
    return [(kind, "\n".join(lines).strip("\n")) for kind, lines in cells]


def _solution_blocks(code: str, source: str):
    """Yield ``(line, in_solution, indent)``; marker lines themselves are yielded as None."""
    inside, indent = False, ""
    for line in code.split("\n"):
        stripped = line.strip()
        if stripped == BEGIN:
            if inside:
                raise SourceError(f"{source}: nested {BEGIN}")
            inside, indent = True, line[: len(line) - len(line.lstrip())]
            yield None, True, indent
        elif stripped == END:
            if not inside:
                raise SourceError(f"{source}: {END} without {BEGIN}")
            inside = False
            yield None, False, indent
        else:
            yield line, inside, indent
    if inside:
        raise SourceError(f"{source}: {BEGIN} without {END}")


def student_code(code: str, source: str = "<source>") -> str:
    out = []
    for line, inside, indent in _solution_blocks(code, source):
        if line is None and inside:
            out.extend(indent + s for s in STUB)
        elif line is not None and not inside:
            out.append(line)
    return "\n".join(out)


def solution_code(code: str, source: str = "<source>") -> str:
    return "\n".join(line for line, _, _ in _solution_blocks(code, source) if line is not None)


def has_solution(code: str) -> bool:
    return BEGIN in code


def setup_cell(install: str | None) -> str:
    """The setup cell's code: ``install`` is what pip installs raytrace from where it is missing
    (the course's repository, a wheel's URL or path); None names nothing (a notebook that is
    opened where raytrace is installed, or in a checkout)."""
    return SETUP.format(install=install)


def notebook(cells, exercise: str, solution: bool, source: str = "<source>",
             install: str | None = None):  # fmt: skip
    """An nbformat v4 notebook of ``cells`` (student or solution version), its setup cell
    installing raytrace from ``install`` where it is missing."""
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
        "raytrace": {"exercise": exercise, "version": "solution" if solution else "student"},
    }
    cells = [cells[0], ("code", setup_cell(install)), *cells[1:]]  # right after the title
    for index, (kind, text) in enumerate(cells):
        cell_id = f"{exercise}-{index:02d}"
        if kind == "markdown":
            nb.cells.append(nbformat.v4.new_markdown_cell(text, id=cell_id))
        elif kind.startswith("answer:"):
            answer_id = kind.removeprefix("answer:")
            body = f"{text}\n\n{ANSWER_PLACEHOLDER}" if not solution else text
            cell = nbformat.v4.new_markdown_cell(body, id=cell_id)
            cell.metadata = {"raytrace": {"answer": answer_id}}
            nb.cells.append(cell)
        else:
            code = solution_code(text, source) if solution else student_code(text, source)
            nb.cells.append(nbformat.v4.new_code_cell(code, id=cell_id))
    return nb


ANSWER_LIMIT = 5_000  # characters of one written answer the grader keeps


def written_answers(cells, declared) -> dict[str, str]:
    """``{id: text}`` for each written answer ``declared`` (the exercise's own ids, in order),
    from ``cells``, the ``(id, text)`` of a submission's written-answer cells: what the student
    wrote after the prompt, ``""`` where the placeholder is untouched or the cell is gone. Ids
    the exercise does not ask for are not collected, and an answer is cut at
    ``ANSWER_LIMIT`` characters. Collected by the grader from the submitted file itself, so
    nothing the kernel does can change them."""
    declared = tuple(declared)
    found: dict[str, str] = {}
    head = ANSWER_PLACEHOLDER.split("_", 1)[0].strip()  # "**Your answer:**"
    untouched = ANSWER_PLACEHOLDER.split("**", 2)[2].strip()
    for answer_id, text in cells:
        if answer_id not in declared or answer_id in found:
            continue
        if head in text:
            text = text.split(head, 1)[1]
        text = text.strip()
        if text == untouched:
            text = ""
        if len(text) > ANSWER_LIMIT:
            size = len(text)
            text = f"{text[:ANSWER_LIMIT]} [cut: the answer is {size} characters long; the " \
                   f"first {ANSWER_LIMIT} are kept]"
        found[answer_id] = text
    return {answer_id: found.get(answer_id, "") for answer_id in declared}


def notebook_text(nb) -> str:
    import nbformat

    return nbformat.writes(nb) + "\n"


def build(source_dir: Path, out_dir: Path, solution: bool = False,
          install: str | None = None) -> dict[Path, str]:  # fmt: skip
    """``{path: text}`` of every notebook built from ``source_dir/*.py`` (nothing written)."""
    sources = sorted(Path(source_dir).glob("*.py"))
    if not sources:
        raise SourceError(f"{source_dir}: no exercise sources (*.py)")
    out = {}
    for path in sources:
        cells = parse(path.read_text(encoding="utf-8"), str(path))
        if not any(kind == "code" and has_solution(text) for kind, text in cells):
            raise SourceError(f"{path}: no {BEGIN} ... {END} block")
        nb = notebook(cells, path.stem, solution, str(path), install)
        out[Path(out_dir) / f"{path.stem}.ipynb"] = notebook_text(nb)
    return out


def stale(source_dir: Path, out_dir: Path, install: str | None = None) -> list[Path]:
    """The student notebooks in ``out_dir`` that differ from what ``source_dir`` builds."""
    return [
        path
        for path, text in build(source_dir, out_dir, install=install).items()
        if not path.exists() or path.read_text(encoding="utf-8") != text
    ]


__all__ = [
    "SourceError",
    "build",
    "notebook",
    "parse",
    "setup_cell",
    "solution_code",
    "stale",
    "student_code",
    "written_answers",
]
