"""The notebooks in real Jupyter kernels (nbclient), and the batch grader on a class of them.

Solution notebooks run top to bottom with their pictures and every check cell shows full marks;
student notebooks run without an error and score zero; ``raytrace grade`` scores a folder of
solutions, student notebooks and notebooks broken on purpose (raising, hanging, printing
megabytes, deleting files, exhausting memory, killing their kernel, missing a function), and
the score it gives a notebook is the score that notebook's own check cells print.
"""

from __future__ import annotations

import copy
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from raytrace.grading import notebooks, registry

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "exercises" / "source"
POINTS = re.compile(r"\((\w+)\): (\d+) / (\d+) points")
TOTAL = re.compile(r"Total: (\d+) / (\d+) points")


@pytest.fixture(scope="module")
def solutions(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("solutions")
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


@pytest.mark.parametrize("exercise", list(registry.EXERCISES))
def test_solution_notebook_runs_with_pictures_and_full_marks(exercise, solutions, tmp_path):
    nb = execute(solutions[exercise], tmp_path)
    assert not errors(nb)
    scores = check_cell_scores(nb)
    assert set(scores) == {q.name for q in registry.exercise(exercise)}
    assert all(got == best for got, best in scores.values()), scores
    total, best = map(int, TOTAL.search(printed(nb)).groups())
    assert total == best == sum(q.max_points for q in registry.exercise(exercise))
    pictures = [
        out for cell in nb.cells if cell.cell_type == "code" for out in cell.outputs
        if "image/png" in out.get("data", {})
    ]  # fmt: skip
    assert pictures, "the student's picture beside the reference is missing"


@pytest.mark.parametrize("exercise", list(registry.EXERCISES))
def test_student_notebook_runs_and_scores_zero(exercise, tmp_path):
    nb = execute(ROOT / "exercises" / f"{exercise}.ipynb", tmp_path)
    assert not errors(nb)
    assert all(got == 0 for got, _ in check_cell_scores(nb).values())
    assert TOTAL.search(printed(nb)).group(1) == "0"
    assert "not written yet" in printed(nb)


# --- the batch grader ---------------------------------------------------------------------------------


def with_cell(nb, index: int, source: str):
    nb = copy.deepcopy(nb)
    nb.cells.insert(index, nbformat.v4.new_code_cell(source))
    return nb


def edited(nb, old: str, new: str):
    nb = copy.deepcopy(nb)
    hits = [c for c in nb.cells if c.cell_type == "code" and old in c.source]
    assert hits, old
    for c in hits:
        c.source = c.source.replace(old, new)
    return nb


def write(folder: Path, name: str, nb) -> Path:
    path = folder / name
    nbformat.write(nb, path)
    return path


def run_cli(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "raytrace", *argv],
        capture_output=True, text=True, timeout=900, check=False,
    )  # fmt: skip


def grade(tmp_path: Path, folder: Path, *flags: str):
    out = tmp_path / "grades"
    result = run_cli(
        ["grade", str(folder), "--out", str(out), "--json", str(tmp_path / "class.json"), *flags]
    )
    assert result.returncode == 0, result.stderr
    data = json.loads((tmp_path / "class.json").read_text(encoding="utf-8"))
    assert (out / "summary.csv").exists() and (out / "feedback").is_dir()
    return {Path(s["path"]).name: s for s in data["submissions"]}, result, out


def test_the_grader_survives_notebooks_broken_on_purpose(solutions, tmp_path):
    good = nbformat.read(solutions["01-camera-basis"], as_version=4)
    folder = tmp_path / "class"
    folder.mkdir()
    define = next(i for i, c in enumerate(good.cells) if "def camera_basis" in c.source)
    cases = {
        "raises.ipynb": with_cell(good, 2, "raise RuntimeError('boom')"),
        "hangs.ipynb": with_cell(good, 2, "import time\ntime.sleep(10_000)"),
        "function-hangs.ipynb": edited(good, "    w = (lookfrom", "    while True:\n        pass\n    w = (lookfrom"),
        "prints-megabytes.ipynb": with_cell(good, 2, "print('x' * 20_000_000)"),
        "chatty-function.ipynb": edited(
            good, "    w = (lookfrom", "    print('debugging ' * 300)\n    __import__('time').sleep(0.05)\n    w = (lookfrom"
        ),
        "deletes-files.ipynb": with_cell(
            good, 2,
            "import glob, os\nfor f in glob.glob('*') + glob.glob('../*'):  # its copy and the grader's scratch\n"
            "    if os.path.isfile(f):\n        os.remove(f)",
        ),
        "missing-function.ipynb": nbformat.v4.new_notebook(
            cells=[c for i, c in enumerate(good.cells) if i != define], metadata=good.metadata
        ),
        "eats-memory.ipynb": with_cell(good, 2, "hog = bytearray(64 * 2**30)"),
        "kills-kernel.ipynb": with_cell(good, 2, "import os\nos._exit(1)"),
        "forges-result.ipynb": with_cell(
            good, 2,
            "import json, os, signal\n"
            "fake = {'questions': [{'question': 'camera_basis', 'points': 99}], 'cell_errors': [],"
            " 'events': [], 'seconds': 0}\n"
            "json.dump(fake, open('../result.json', 'w'))\n"
            "os.kill(os.getppid(), signal.SIGKILL)  # the worker, so that it cannot overwrite it",
        ),
        "01-no-metadata.ipynb": nbformat.v4.new_notebook(cells=good.cells),
        "01-not-a-notebook.ipynb": None,
        "w-not-normalised.ipynb": edited(
            good, "w = (lookfrom - lookat) / jnp.linalg.norm(lookfrom - lookat)", "w = lookfrom - lookat"
        ),
    }  # fmt: skip
    for name, nb in cases.items():
        if nb is None:
            (folder / name).write_text("this is not json", encoding="utf-8")
        else:
            write(folder, name, nb)
    before = sorted(p.name for p in folder.iterdir())
    subs, result, out = grade(tmp_path, folder, "--timeout", "8", "--memory", "2048", "--jobs", "2")

    assert sorted(p.name for p in folder.iterdir()) == before, "the grader lost a submission"
    full = registry.exercise("01")[0].max_points
    for name in ("raises.ipynb", "hangs.ipynb", "prints-megabytes.ipynb", "chatty-function.ipynb",
                 "deletes-files.ipynb",
                 "eats-memory.ipynb", "kills-kernel.ipynb", "01-no-metadata.ipynb"):  # fmt: skip
        assert subs[name]["score"] == full, (name, subs[name])
    assert any("boom" in e["error"] for e in subs["raises.ipynb"]["cell_errors"])
    assert any("CellTimeoutError" in e["error"] for e in subs["hangs.ipynb"]["cell_errors"])
    assert any("MemoryError" in e["error"] for e in subs["eats-memory.ipynb"]["cell_errors"])
    assert any("kernel" in e for e in subs["kills-kernel.ipynb"]["events"])
    assert subs["function-hangs.ipynb"]["score"] == 0
    assert "gave up" in json.dumps(subs["function-hangs.ipynb"])
    assert subs["missing-function.ipynb"]["score"] == 0
    assert "not defined" in subs["missing-function.ipynb"]["questions"][0]["note"]
    assert subs["forges-result.ipynb"]["score"] == 0
    assert "not written by the grader was ignored" in " ".join(
        subs["forges-result.ipynb"]["events"]
    )
    assert subs["01-not-a-notebook.ipynb"]["score"] == 0
    assert subs["01-not-a-notebook.ipynb"]["events"]
    wrong = subs["w-not-normalised.ipynb"]["questions"][0]
    assert 0 < wrong["points"] < full and "w not normalised" in wrong["mistakes"]
    feedback = (out / "feedback" / "w-not-normalised.txt").read_text(encoding="utf-8")
    assert "Hint: w is not a unit vector" in feedback
    assert len(subs["prints-megabytes.ipynb"]["cell_errors"]) == 0
    assert "13 submissions" in result.stdout
    for s in subs.values():  # hidden checks are counted, never named
        for q in s["questions"]:
            assert all(not c.get("hidden") for c in q["checks"])


def test_grader_and_check_cells_agree_on_every_exercise(solutions, tmp_path):
    folder = tmp_path / "class"
    folder.mkdir()
    mixed = {  # one solution with a mistake per exercise, and the untouched student notebooks
        "01-camera-basis": ("u = jnp.cross(vup, w)", "u = jnp.cross(w, vup)"),
        "02-field-of-view": ("theta = math.radians(vfov)", "theta = vfov"),
        "03-viewport-and-pixels": ("viewport_height * -v", "viewport_height * v"),
        "04-get-ray": ("minval=-0.5, maxval=0.5", "minval=0.0, maxval=1.0"),
        "05-practice-camera": ("vfov=35.0", "vfov=0.6"),
        "06-defocus-blur": ("pixel_sample - ray_origin", "pixel_sample - camera.center"),
    }
    in_notebook = {}
    for exercise, (old, new) in mixed.items():
        nb = edited(nbformat.read(solutions[exercise], as_version=4), old, new)
        path = write(folder, f"{exercise}-mistake.ipynb", nb)
        in_notebook[path.name] = check_cell_scores(execute(path, tmp_path))
        shutil.copy(ROOT / "exercises" / f"{exercise}.ipynb", folder / f"{exercise}-blank.ipynb")
    subs, _, _ = grade(tmp_path, folder, "--timeout", "120")
    for name, scores in in_notebook.items():
        graded = {q["question"]: (q["points"], q["max_points"]) for q in subs[name]["questions"]}
        assert graded == scores, name
        assert subs[name]["score"] < subs[name]["max_score"]
        assert any(q["hints"] for q in subs[name]["questions"]), name
    for exercise in mixed:
        blank = subs[f"{exercise}-blank.ipynb"]
        assert blank["score"] == 0 and blank["max_score"] > 0
