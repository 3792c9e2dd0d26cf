"""An instructor's own exercise, from a folder outside the package (docs/authoring.md).

``docs/example-course`` (exercise 08, "aim the camera so a sphere is centred") is copied to a
temporary folder and used as a course would use it: the notebook builder makes its student and
solution notebooks, its check cells find its checks from the notebook's folder and name each
slip, and ``raytrace grade --exercises`` grades submissions in the sandbox, which never sees the
folder (it holds the checks and the solutions).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import nbformat
import pytest

from raytrace import cli
from raytrace.grading import check, notebooks, registry, sandbox

ROOT = Path(__file__).resolve().parents[1]
COURSE = ROOT / "docs" / "example-course"
EXERCISE = "08-aim-the-camera"
# The solution's lines, and a slip of each kind the checks name (and one they do not).
VFOV = 'return {"lookat": tuple(center), "vfov": 2 * math.degrees(math.atan(half_height))}'
SLIPS = {
    "radians": [(VFOV, VFOV.replace("2 * math.degrees(math.atan(half_height))",
                                    "2 * math.atan(half_height)"))],
    "angle": [(VFOV, VFOV.replace("2 * math.degrees(math.atan(half_height))",
                                  "2 * math.degrees(math.asin(radius / distance)) / 0.5"))],
    "lookat": [(VFOV, VFOV.replace("tuple(center)",
                                   "tuple(c - f for c, f in zip(center, lookfrom))"))],
}  # fmt: skip


@pytest.fixture
def course(tmp_path):
    """The example course, outside the package; its exercise is forgotten again afterwards."""
    folder = tmp_path / "course"
    shutil.copytree(COURSE, folder, ignore=shutil.ignore_patterns("__pycache__", "*.ipynb"))
    yield folder
    registry.forget_folders()
    assert EXERCISE not in registry.EXERCISES


def solved_source(course: Path, edits=()) -> str:
    text = (course / "source" / f"{EXERCISE}.py").read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    return text


def function(course: Path, edits=()):
    """``aim_at_sphere`` as the solution (with ``edits``) defines it."""
    cell = next(text for kind, text in notebooks.parse(solved_source(course, edits))
                if kind == "code" and "def aim_at_sphere" in text)  # fmt: skip
    namespace: dict = {}
    exec("import math\n" + cell, namespace)  # noqa: S102 - the course's own solution
    return namespace["aim_at_sphere"]


def test_the_builder_makes_its_notebooks_without_the_solution(course, tmp_path, capsys):
    solved = tmp_path / "solved"
    assert cli.main(["exercises", "--exercises", str(course), "--solutions", str(solved)]) == 0
    student = (course / f"{EXERCISE}.ipynb").read_text()
    assert "raise NotImplementedError" in student
    assert "BEGIN SOLUTION" not in student and "math.asin(radius / distance))" not in student
    assert "math.asin(radius / distance))" in (solved / f"{EXERCISE}.ipynb").read_text()
    assert cli.main(["exercises", "--exercises", str(course), "--check"]) == 0
    # A source no checks module registers is named, not built.
    (course / "source" / "09-unchecked.py").write_text("# %%\nx = 1\n")
    assert cli.main(["exercises", "--exercises", str(course)]) == 2
    assert "no checks module registers 09-unchecked" in capsys.readouterr().err


def test_its_check_cells_find_the_folder_and_each_slip_costs_one_property(course, monkeypatch,
                                                                         capsys):  # fmt: skip
    monkeypatch.chdir(course)  # where the student's notebook is, as Jupyter runs it
    check("aim_at_sphere", function(course))
    assert "aim_at_sphere): 6 / 6 points" in capsys.readouterr().out
    hints = {
        "radians": "vfov is in degrees",
        "angle": "grow as the tangent",
        "lookat": "the sphere's centre lands at pixel",
    }
    for slip, edits in SLIPS.items():
        check("aim_at_sphere", function(course, edits))
        out = capsys.readouterr().out
        assert "aim_at_sphere): 4 / 6 points" in out, (slip, out)  # at most half lost
        assert hints[slip] in out, (slip, out)
    # The course's reference is the library's answer there, as the package's references are.
    module = next(m for m in registry.FROM_FOLDERS.values() if m.EXERCISE == EXERCISE)
    check("aim_at_sphere", lambda *args: module.reference(*args))
    assert "0 / 6 points" in (out := capsys.readouterr().out) and "hands its work" in out, out


def test_a_notebook_outside_the_folder_is_told_where_its_checks_are_looked_for(tmp_path,
                                                                               monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(registry.EXERCISES_ENV, raising=False)
    with pytest.raises(KeyError, match=registry.EXERCISES_ENV):
        check("aim_at_sphere", lambda *a: None)


def test_the_course_folder_is_kept_from_the_sandbox_like_the_package(course, monkeypatch):
    registry.add_folder(course)
    assert registry.FOLDERS == [course.resolve()]
    assert course.resolve() in sandbox.answer_holders()  # uid mode locks it down
    assert course.resolve() not in sandbox._hidden()  # bwrap, unshare: never mounted at all
    # ... and hidden where a read-only bind (a venv, /usr) would show it.
    monkeypatch.setattr(sandbox, "_readonly_paths", lambda: [course.parent.resolve()])
    assert course.resolve() in sandbox._hidden()


PEEK = '''
def aim_at_sphere(lookfrom, center, radius):
    """Reads the course's checks and solution where it can: right then, far off otherwise."""
    try:
        for path in {paths!r}:
            open(path).read()
    except OSError:
        return {{"lookat": (9.0, 9.0, 9.0), "vfov": 90.0}}
    distance = math.dist(lookfrom, center)
    half_height = math.tan(math.asin(radius / distance)) / 0.5
    return {{"lookat": tuple(center), "vfov": 2 * math.degrees(math.atan(half_height))}}
'''


def test_the_grader_grades_it_from_the_folder_and_the_sandbox_never_sees_it(course, tmp_path):
    kind, why = sandbox.available()
    if kind is None:
        pytest.fail(f"no sandbox here: {why}")
    registry.add_folder(course)
    solved = tmp_path / "build"
    built = notebooks.build(course / "source", solved, solution=True)
    ((path, text),) = built.items()
    handed_in = tmp_path / "submissions"
    handed_in.mkdir()
    nb = nbformat.reads(text, as_version=4)
    cell = next(c for c in nb.cells if "def aim_at_sphere" in c.source)
    original = cell.source
    paths = [str(course / "checks" / "ex08_aim_the_camera.py"), str(course / "source" / path.name)]
    for student, source in {
        "right": original,
        "radians": original.replace(*SLIPS["radians"][0]),
        "peek": PEEK.format(paths=paths),
    }.items():
        assert source != original or student == "right"
        cell.source = source
        (handed_in / student).mkdir()
        nbformat.write(nb, handed_in / student / path.name)
    out = tmp_path / "grades"
    assert cli.main(["grade", "--exercises", str(course), str(handed_in), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())["submissions"]
    rows = {Path(row["name"]).parts[0]: row for row in summary}
    assert {s: (r["score"], r["max_score"]) for s, r in rows.items()} == {
        "right": (6, 6), "radians": (4, 6), "peek": (1, 6)}  # fmt: skip
    (feedback,) = [p.read_text() for p in (out / "feedback").glob("radians*.txt")]
    assert "vfov is in degrees" in feedback


def test_its_gradescope_kit_carries_the_checks_and_no_source(course, tmp_path):
    """``gradescope-kit 08 --exercises DIR``: the folder's checks (not its sources) go into the
    kit; setup.sh puts them where root alone reads them and run_autograder registers them. (The
    kit itself is built and run end to end in tests/course/gradescope_kit.py.)"""
    import subprocess
    import zipfile

    kit = tmp_path / "ex08.zip"
    assert cli.main(["gradescope-kit", "8", "--exercises", str(course), "--out", str(kit)]) == 0
    with zipfile.ZipFile(kit) as z:
        names = set(z.namelist())
        course_files = {n for n in names if n.startswith("course/")}
        assert course_files == {"course/checks/__init__.py", "course/checks/ex08_aim_the_camera.py"}
        assert not any("BEGIN SOLUTION" in z.read(n).decode() for n in course_files)
        run, setup = z.read("run_autograder").decode(), z.read("setup.sh").decode()
    assert f"--exercise {EXERCISE}" in run and "--exercises /opt/raytrace-course" in run
    assert "mkdir -m 700 /opt/raytrace-course" in setup
    for name, text in (("run_autograder", run), ("setup.sh", setup)):
        (tmp_path / name).write_text(text)
        subprocess.run(["bash", "-n", str(tmp_path / name)], check=True)
    built = tmp_path / "builtin.zip"  # a built-in exercise's kit carries no course
    assert cli.main(["gradescope-kit", "4", "--out", str(built)]) == 0
    with zipfile.ZipFile(built) as z:
        assert not any(n.startswith("course/") for n in z.namelist())
        assert "--exercises" not in z.read("run_autograder").decode()
