"""The batch grader, fast: what it reads, whom it believes, what it writes (no real kernels).

The worker is swapped for ``hostile_worker.py`` (a compromised sandbox) where the grader's trust
is the point, and the checks run in process where the library's answer is. The same attacks
against real sandboxed kernels are in ``test_notebooks.py``.
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import os
import sys
from pathlib import Path

import nbformat
import pytest
from hypothesis import given
from hypothesis import strategies as st

import raytrace as rt
from raytrace.grading import grader, registry, reports, run_question, submissions
from raytrace.grading.kernel import plain

ROOT = Path(__file__).resolve().parents[1]
HOSTILE = [sys.executable, str(Path(__file__).with_name("hostile_worker.py"))]


def student_notebook(exercise: str = "01-camera-basis") -> bytes:
    return (ROOT / "exercises" / f"{exercise}.ipynb").read_bytes()


def options(mode: str, submission_seconds: float = 20.0, **kw) -> grader.Options:
    return grader.Options(sandbox=None, timeout=2.0, submission_seconds=submission_seconds,
                          worker=[*HOSTILE, mode], **kw)  # fmt: skip


def grade_file(tmp_path: Path, mode: str, data: bytes | None = None, **kw) -> grader.Submission:
    path = tmp_path / "01-camera-basis.ipynb"
    path.write_bytes(data if data is not None else student_notebook())
    return grader.grade_one(submissions.Entry(path, path.name), "s1", options(mode, **kw))


# --- nothing the sandbox says earns a point ------------------------------------------------------


@pytest.mark.parametrize("mode", ["forge", "junk", "honest-zero"])
def test_a_compromised_worker_earns_nothing_and_the_grade_completes(tmp_path, mode):
    sub = grade_file(tmp_path, mode)
    assert sub.status == "graded"
    assert sub.score == 0 and sub.max_score == registry.exercise("01")[0].max_points
    assert all(q["points"] == 0 for q in sub.questions)
    assert "1000" not in json.dumps(sub.questions) + reports.summary_csv([sub])


def test_a_worker_that_goes_quiet_is_stopped_within_the_submission_budget(tmp_path):
    sub = grade_file(tmp_path, "silent", submission_seconds=6.0)
    assert sub.status == "graded" and sub.score == 0
    assert sub.seconds < 20  # the 6 s budget, plus the grader's own margins
    assert any("never finished running its cells" in n for n in sub.notes)


GRADE_IN_A_PROCESS = """
import json, resource, sys, time
from pathlib import Path
from raytrace.grading import grader, submissions
path, mode, hostile = Path(sys.argv[1]), sys.argv[2], sys.argv[3:]
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
options = grader.Options(sandbox=None, timeout=5.0, submission_seconds=600.0,
                         worker=[*hostile, mode])
sub = grader.grade_one(submissions.Entry(path, path.name), "s1", options)
grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
print(json.dumps({"sub": sub.to_dict(), "grown_mb": grown / 1024}))
"""


@pytest.mark.parametrize("mode", ["flood", "chatter", "garbage"])
def test_a_flooded_or_torn_channel_ends_the_submission_at_once_with_bounded_memory(tmp_path, mode):
    """A kernel that writes into the worker's pipe (40 MB lines, a million small lines that
    answer nothing, a line that is not JSON) ends that submission at once with a note, not at
    its 600 s time-out, and the grader's memory grows by a small fixed amount."""
    import subprocess
    import time

    path = tmp_path / "01-camera-basis.ipynb"
    path.write_bytes(student_notebook())
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", GRADE_IN_A_PROCESS, str(path), mode, *HOSTILE],
                         capture_output=True, text=True, timeout=300, check=True)  # fmt: skip
    seconds = time.monotonic() - t0
    result = json.loads(out.stdout.splitlines()[-1])
    sub = result["sub"]
    assert sub["status"] == "graded" and sub["score"] == 0
    assert any("wrote into the grader's channel" in n for n in sub["notes"]), sub["notes"]
    assert seconds < 60, seconds
    assert result["grown_mb"] < 150, result["grown_mb"]  # a line limit of 9 MB, a few queued


def test_a_grader_side_failure_is_retried_then_reported_never_a_zero(tmp_path):
    sub = grade_file(tmp_path, "never-starts")
    assert sub.status == "error"
    assert sub.notes and sub.notes[0].startswith("not graded:")
    assert "tried 3 times" in sub.notes[0]
    row = next(csv.DictReader(io.StringIO(reports.summary_csv([sub]))))
    assert row["status"] == "error" and row["score"] == ""  # blank, not 0
    assert "Kernel didn't respond" not in reports.summary_csv([sub])  # no kernel log noise


def test_a_flaky_start_is_retried_and_graded(tmp_path):
    counter = tmp_path / "tries"
    sub = grade_file(tmp_path, f"flaky={counter}")
    assert sub.status == "graded" and counter.read_text() == "2"
    assert any("graded on try 2" in n for n in sub.notes)


# --- what is read, and as which exercise ------------------------------------------------------------


def test_links_fifos_devices_and_non_notebooks_are_refused_without_reading_them(tmp_path):
    folder = tmp_path / "class"
    folder.mkdir()
    secret = tmp_path / "private.txt"
    secret.write_text("the instructor's private notes")
    (folder / "link-to-private.ipynb").symlink_to(secret)
    (folder / "link-to-zero.ipynb").symlink_to("/dev/zero")
    classmate = folder / "classmate.ipynb"
    classmate.write_bytes(student_notebook())
    (folder / "link-to-classmate.ipynb").symlink_to(classmate)
    os.mkfifo(folder / "01-camera-basis.ipynb")
    (folder / "not-json.ipynb").write_text("{{{{")
    (folder / "deep.ipynb").write_text("[" * 100_000 + "]" * 100_000)
    names = {e.name: e for e in submissions.find([folder])}
    assert set(names) >= {"link-to-private.ipynb", "01-camera-basis.ipynb", "deep.ipynb"}
    for name in ("link-to-private.ipynb", "link-to-zero.ipynb", "link-to-classmate.ipynb",
                 "01-camera-basis.ipynb", "not-json.ipynb", "deep.ipynb"):  # fmt: skip
        sub = grader.grade_one(names[name], name, options("forge"))
        assert sub.status == "refused" and sub.score == 0, name
        assert sub.notes[0].startswith("not graded:")
        assert "private notes" not in reports.feedback_text(sub)


def parsed(nb: dict) -> submissions.Notebook:
    return submissions.parse(json.dumps(nb).encode())


def test_the_instructor_s_exercise_wins_and_a_mismatch_is_noted(tmp_path):
    nb = json.loads(student_notebook("01-camera-basis"))
    entry = submissions.Entry(tmp_path / "01-camera-basis.ipynb", "01-camera-basis.ipynb")
    exercise, notes = submissions.exercise_of(parsed(nb), entry, "06-defocus-blur")
    assert exercise == "06-defocus-blur" and "metadata says 01-camera-basis" in notes[0]
    nb["metadata"]["raytrace"]["exercise"] = []  # not a name: ignored, not a crash
    assert submissions.exercise_of(parsed(nb), entry, None) == ("01-camera-basis", [])
    del nb["metadata"]["raytrace"]
    entry = submissions.Entry(tmp_path / "hw.ipynb", "hw.ipynb")
    assert submissions.exercise_of(parsed(nb), entry, None) == (None, [])


def test_same_named_files_given_as_arguments_are_distinct_students(tmp_path, monkeypatch):
    """``raytrace grade subs/*/hw.ipynb``: two students, two rows, two feedback files."""
    from raytrace.grading import batch

    for folder in ("a", "b"):
        (tmp_path / "subs" / folder).mkdir(parents=True)
        (tmp_path / "subs" / folder / "hw.ipynb").write_bytes(student_notebook())
    monkeypatch.chdir(tmp_path)
    subs, written = batch.grade_folder(["subs/a/hw.ipynb", "subs/b/hw.ipynb"], tmp_path / "g",
                                       options("honest-zero", exercise="01"))  # fmt: skip
    assert [s.student for s in subs] == ["a/hw", "b/hw"]
    assert len({s.name for s in subs}) == 2
    assert sorted(p.name for p in (tmp_path / "g" / "feedback").iterdir()) == ["a__hw.txt", "b__hw.txt"]
    rows = list(csv.DictReader(io.StringIO(Path(written["csv"]).read_text())))
    assert [r["submission"] for r in rows] == ["a/hw.ipynb", "b/hw.ipynb"]


def test_same_named_submissions_get_distinct_ids_and_feedback_files(tmp_path):
    for folder in ("a", "b", "c"):
        (tmp_path / folder).mkdir()
    for rel in ("a/hw.ipynb", "b/hw.ipynb", "c/hw-2.ipynb", "a__hw.ipynb"):
        (tmp_path / rel).write_bytes(student_notebook())
    entries = submissions.find([tmp_path])
    ids = [submissions.student_of(e, None) for e in entries]
    assert sorted(ids) == ["a/hw", "a__hw", "b/hw", "c/hw-2"]
    names = submissions.file_names(ids)
    assert len({n.lower() for n in names}) == 4
    roster = tmp_path / "roster.csv"
    roster.write_text("pattern,student_id\na,jane\nb/*,joe\n")
    rows = submissions.read_roster(roster)
    by_name = {e.name: submissions.student_of(e, rows) for e in entries}
    assert by_name["a/hw.ipynb"] == "jane" and by_name["b/hw.ipynb"] == "joe"
    assert by_name["c/hw-2.ipynb"] is None  # not on the roster: said so, not guessed
    bad = tmp_path / "bad.csv"
    bad.write_text("only-one-column\n")
    with pytest.raises(submissions.RosterError, match="bad.csv:1"):
        submissions.read_roster(bad)


# --- the library's answer is not the student's ---------------------------------------------------------


def test_handing_the_step_to_the_library_scores_zero_and_says_why():
    from raytrace.grading.ex01_camera_basis import reference

    basis = registry.question("camera_basis")
    for fn in (rt.camera_basis, reference, lambda f, a, v: rt.camera_basis(f, a, v)):
        result = run_question(basis, fn)
        assert result.points == 0
        assert "library's own" in result.note
    result = run_question(registry.question("get_ray"), lambda c, k, i, j: rt.get_ray(c, k, i, j))
    assert result.points == 0 and "raytrace.camera.get_ray" in result.note
    u, _, _ = rt.camera_basis((0, 0, 0), (0, 0, -1), (0, 1, 0))  # the tripwires are gone again
    assert float(u[0]) == 1.0


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_viewer_rendering_in_the_background_is_not_the_answer_but_a_thread_it_starts_is():
    """Exercise 5's live viewer keeps calling the library on its own thread while a check cell
    runs; that must not cost the student the question. A thread the answer itself starts, to
    hand the step to the library, is still caught."""
    import threading

    import jax.numpy as jnp

    def own_basis(lookfrom, lookat, vup):  # a student's own, correct answer
        w = jnp.asarray(lookfrom, float) - jnp.asarray(lookat, float)
        w = w / jnp.linalg.norm(w)
        u = jnp.cross(jnp.asarray(vup, float), w)
        u = u / jnp.linalg.norm(u)
        return u, jnp.cross(w, u), w

    basis = registry.question("camera_basis")
    stop = threading.Event()

    def viewer():  # stands in for rt.interactive's refining thread
        while not stop.is_set():
            rt.camera_basis((0, 0, 0), (0, 0, -1), (0, 1, 0))

    background = threading.Thread(target=viewer, daemon=True)
    background.start()
    try:
        own = run_question(basis, own_basis)
        assert own.points == own.max_points, own.feedback()

        def through_a_thread(lookfrom, lookat, vup):
            out = []
            worker = threading.Thread(
                target=lambda: out.append(rt.camera_basis(lookfrom, lookat, vup))
            )
            worker.start()
            worker.join()
            return out[0]

        result = run_question(basis, through_a_thread)
        assert result.points == 0 and "library's own" in result.note
    finally:
        stop.set()
        background.join()


def test_sys_exit_or_keyboard_interrupt_in_a_function_costs_only_that_check():
    basis = registry.question("camera_basis")

    def exits_far_from_the_origin(lookfrom, lookat, vup):
        if max(abs(float(x)) for x in lookfrom) > 100:  # only the far camera
            raise SystemExit(3)
        return _solution(lookfrom, lookat, vup)

    def interrupted(lookfrom, lookat, vup):
        raise KeyboardInterrupt

    result = run_question(basis, exits_far_from_the_origin)
    assert 0 < result.points < result.max_points
    assert "sys.exit(3)" in result.feedback()  # what the hidden check saw, said
    assert run_question(basis, interrupted).points == 0  # and the test run goes on


def _solution(lookfrom, lookat, vup):
    import jax.numpy as jnp

    w = (lookfrom - lookat) / jnp.linalg.norm(lookfrom - lookat)
    u = jnp.cross(vup, w)
    u = u / jnp.linalg.norm(u)
    return u, jnp.cross(w, u), w


# --- plain data only ------------------------------------------------------------------------------


def test_plain_data_round_trips_what_answers_are_made_of():
    import jax
    import numpy as np

    value = (rt.Ray(np.ones(3, np.float32), np.arange(3.0)), {"k": [1, 2.5, True, None]},
             jax.random.key(3), np.int32(4))  # fmt: skip
    back = plain.to_plain(value)
    assert back[0].origin.dtype == np.float32 and list(back[0].direction) == [0.0, 1.0, 2.0]
    assert len(tuple(back[0])) == 2  # a NamedTuple still unpacks
    assert back[1] == {"k": [1, 2.5, True, None]}
    assert np.array_equal(jax.random.key_data(back[2]), jax.random.key_data(jax.random.key(3)))
    assert back[3] == 4 and back[3].dtype == np.int32 and back[3].shape == ()
    assert plain.to_plain(jax.numpy.float32(2.5)).shape == ()  # a JAX scalar stays a scalar


@pytest.mark.parametrize(
    "bad",
    [{"array": [2], "dtype": "float64", "data": "AAAA"}, {"array": [-1], "dtype": "int8", "data": ""},
     {"array": [1], "dtype": "object", "data": ""}, {"py": [1, 2]}, {"seq": {"a": 1}},
     {"key": "evil", "data": {"array": [2], "dtype": "uint32", "data": "AAAAAAAAAAA="}},
     {"nope": 1}, [1, 2], "text", {"array": [10**6, 10**6], "dtype": "float64", "data": ""}],
)  # fmt: skip
def test_malformed_plain_data_is_refused_by_name(bad):
    with pytest.raises(plain.PlainError):
        plain.decode(bad)


@given(st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4),
    max_leaves=30,
))  # fmt: skip
def test_decode_never_fails_other_than_by_refusing(data):
    try:
        plain.decode(data)
    except plain.PlainError:
        pass


# --- reports ------------------------------------------------------------------------------------


def _graded_sub() -> grader.Submission:
    def wrong(lookfrom, lookat, vup):
        return (lookfrom, lookat, vup)

    q = run_question(registry.question("camera_basis"), wrong).to_dict()
    return grader.Submission(name="a/hw.ipynb", student="jane", exercise="01-camera-basis",
                             status="graded", score=q["points"], max_score=q["max_points"],
                             questions=[q], answers={"why-v-is-unit": "u and w are orthonormal"})  # fmt: skip


def test_gradescope_results_follow_their_spec_with_hidden_checks_after_publishing():
    sub = _graded_sub()
    results = reports.gradescope_results(sub)
    assert results["tests"]
    for test in results["tests"]:
        assert set(test) == {"name", "score", "max_score", "output", "visibility"}
    assert results["score"] == sub.score == sum(t["score"] for t in results["tests"])
    assert results["output_format"] == results["test_output_format"] == "text"  # no HTML
    assert isinstance(results["execution_time"], float)
    hidden = [t for t in results["tests"] if "hidden" in t["name"]]
    assert hidden and all(t["visibility"] == "after_published" for t in hidden)
    assert all("on an input of this run:" in t["output"] for t in hidden)  # what they saw
    assert "u and w are orthonormal" in results["output"]
    # the visible output says nothing of the hidden checks, nor their points
    assert "hidden" not in results["output"] and "on an input of this run" not in results["output"]
    visible = sum(t["score"] for t in results["tests"] if t["visibility"] == "visible")
    assert f"{visible} / " in results["output"].splitlines()[0]


HOSTILE_TEXT = "=HYPERLINK(\"http://x\",\"y\")\x1b]0;pwned\x07\x1b[31m\r\n<script>alert(1)</script>\u202e"


def test_nothing_a_student_wrote_can_act_on_the_reader_of_a_report(tmp_path):
    """A file name that is a formula, escapes, CR/LF and HTML in a written answer and in an
    exception message: every report gets them as inert text (formulas behind a quote, no control
    character or escape sequence anywhere), and only the exercise's own answer ids are kept."""
    name = "=HYPERLINK(x)+cmd|' C calc'!A0.ipynb"
    path = tmp_path / name
    nb = json.loads(student_notebook())
    for cell in nb["cells"]:
        if cell.get("metadata", {}).get("raytrace", {}).get("answer"):
            cell["source"] = "**Your answer:** " + HOSTILE_TEXT
    for n in range(2000):  # answer ids the exercise does not ask for
        nb["cells"].append({"cell_type": "markdown", "metadata": {"raytrace": {"answer": f"x{n}"}},
                            "source": "**Your answer:** " + "z" * 5000})  # fmt: skip
    path.write_text(json.dumps(nb))
    out = tmp_path / "grades"
    from raytrace.grading import batch

    subs, written = batch.grade_folder([str(path)], out, options("honest-zero", exercise="01"))
    sub = subs[0]
    texts = {p.name: p.read_text() for p in (out / "feedback").iterdir()}
    texts.update({k: Path(written[k]).read_text() for k in ("csv", "json", "marks")})
    texts["gradescope"] = json.dumps(reports.gradescope_results(sub))
    texts["table"] = reports.class_table(subs)
    for label, text in texts.items():
        assert "\x1b" not in text and "\u202e" not in text and "\r" not in text, label
        assert "\\u001b" not in text.lower(), label  # not even JSON-escaped
    for row in csv.reader(io.StringIO(texts["csv"])):
        assert not any(cell.startswith(("=", "+", "-", "@")) for cell in row), row
    rows = list(csv.reader(io.StringIO(texts["csv"])))
    assert rows[0].count("answer:why-v-is-unit") == 1 and len(rows[0]) < 30  # no invented ids
    assert rows[1][0].startswith("'=")  # the student's file name stays text in a spreadsheet
    marks_rows = list(csv.reader(io.StringIO(texts["marks"])))
    assert marks_rows[1][0].startswith("'=") and marks_rows[1][-1].startswith("'=")
    assert len(texts["csv"]) < 50_000


def test_a_malformed_notebook_is_refused_and_the_class_summaries_are_still_written(tmp_path):
    """Valid JSON, wrong shapes: a cell that is a string, a cell's metadata a list, a source of
    numbers, outputs of any type. Each is refused with a note naming what is wrong (a zero, the
    student's), the others are graded, and every summary is written."""
    folder = tmp_path / "class"
    folder.mkdir()
    good = json.loads(student_notebook())
    shapes = {
        "cell-is-a-string": lambda nb: nb["cells"].insert(1, "print('hi')"),
        "metadata-is-a-list": lambda nb: nb["cells"][1].__setitem__("metadata", [1, 2]),
        "source-of-numbers": lambda nb: nb["cells"][1].__setitem__("source", [1, 2]),
        "unknown-cell-type": lambda nb: nb["cells"][1].__setitem__("cell_type", {"x": 1}),
        "top-metadata-list": lambda nb: nb.__setitem__("metadata", []),
    }
    for name, damage in shapes.items():
        nb = json.loads(json.dumps(good))
        damage(nb)
        (folder / f"{name}.ipynb").write_text(json.dumps(nb))
    nb = json.loads(json.dumps(good))
    nb["cells"][1]["outputs"] = "not a list"  # outputs are never read: graded as usual
    nb["cells"][1]["cell_type"] = "code"
    (folder / "odd-outputs.ipynb").write_text(json.dumps(nb))
    (folder / "fine.ipynb").write_bytes(student_notebook())
    from raytrace.grading import batch

    subs, written = batch.grade_folder([str(folder)], tmp_path / "g", options("honest-zero",
                                       exercise="01"))  # fmt: skip
    by = {s.name.removesuffix(".ipynb"): s for s in subs}
    for name in shapes:
        assert by[name].status == "refused" and by[name].score == 0, name
        assert by[name].notes[0].startswith("not graded: "), by[name].notes
    assert by["fine"].status == by["odd-outputs"].status == "graded"
    for key in ("csv", "json"):
        assert Path(written[key]).exists()
    rows = {r["submission"]: r for r in csv.DictReader(io.StringIO(Path(written["csv"]).read_text()))}
    assert rows["cell-is-a-string.ipynb"]["score"] == "0"  # the student's zero, with its note


def test_gradescope_mode_writes_a_zero_for_what_the_student_broke_and_nothing_for_a_grader_failure(
    tmp_path,
):
    from raytrace.grading import batch

    source = tmp_path / "submission"
    source.mkdir()
    (source / "hw.ipynb").write_text('{"cells": ["not a cell"]}')
    results = tmp_path / "results" / "results.json"
    sub = batch.grade_gradescope(source, results, options("honest-zero", exercise="01"))
    data = json.loads(results.read_text())
    assert sub.status == "refused" and data["score"] == 0
    assert "cell 1 is not a notebook cell" in data["output"]
    (source / "hw.ipynb").write_bytes(student_notebook())
    sub = batch.grade_gradescope(source, results, options("never-starts", exercise="01"))
    assert sub.status == "error" and not results.exists()  # a stale file is not left either


def test_results_are_written_as_each_submission_finishes_and_resume_keeps_them(tmp_path):
    folder = tmp_path / "class"
    folder.mkdir()
    for name in ("one.ipynb", "two.ipynb"):
        (folder / name).write_bytes(student_notebook())
    out = tmp_path / "grades"
    opts = options("honest-zero", exercise="01-camera-basis")
    seen = []

    def progress(count, total, sub):
        seen.append(sorted(p.name for p in (out / "feedback").iterdir()))

    _, written = grader_batch(folder, out, opts, progress)
    assert len(seen[0]) == 1 and len(seen[1]) == 2  # each file on disk as it finished
    assert len((out / "results.jsonl").read_text().splitlines()) == 2
    assert json.loads(written["json"].read_text())["versions"]["raytrace"]
    # a resumed batch keeps both without running them again (a worker that would fail)
    again, _ = grader_batch(folder, out, options("never-starts", exercise="01-camera-basis"),
                            None, resume=True)  # fmt: skip
    assert [s.status for s in again] == ["graded", "graded"]


def grader_batch(folder, out, opts, progress, resume=False):
    from raytrace.grading import batch

    return batch.grade_folder([str(folder)], out, opts, jobs=1, resume=resume, progress=progress)


def test_written_answers_are_collected_from_the_file_itself(tmp_path):
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_markdown_cell("Why?\n\n**Your answer:** because")
    cell.metadata = {"raytrace": {"answer": "why-v-is-unit"}}
    forged = nbformat.v4.new_markdown_cell("x")
    forged.metadata = {"raytrace": {"answer": ["not", "an", "id"]}}
    invented = nbformat.v4.new_markdown_cell("**Your answer:** " + "y" * 20_000)
    invented.metadata = {"raytrace": {"answer": "an-id-no-exercise-asks-for"}}
    nb.cells = [cell, forged, invented]
    from raytrace.grading.notebooks import ANSWER_LIMIT, written_answers

    cells = parsed(nb).answer_cells
    assert written_answers(cells, ("why-v-is-unit",)) == {"why-v-is-unit": "because"}
    assert written_answers(cells, ("why-v-is-unit", "other")) == {"why-v-is-unit": "because",
                                                                  "other": ""}  # fmt: skip
    long = written_answers(cells, ("an-id-no-exercise-asks-for",))["an-id-no-exercise-asks-for"]
    assert len(long) < ANSWER_LIMIT + 100 and "cut" in long


def test_gradescope_mode_grades_the_one_submission_and_writes_results_json(tmp_path):
    from raytrace.grading import batch

    source = tmp_path / "submission"
    source.mkdir()
    (source / "my-notebook.ipynb").write_bytes(student_notebook())
    results = tmp_path / "results" / "results.json"
    sub = batch.grade_gradescope(source, results, options("honest-zero", exercise="01"))
    data = json.loads(results.read_text())
    assert sub.status == "graded" and data["tests"]
    assert sum(t["score"] for t in data["tests"]) == 0
    assert sum(t["max_score"] for t in data["tests"]) == sub.max_score
    (source / "second.ipynb").write_bytes(student_notebook())
    batch.grade_gradescope(source, results, options("honest-zero", exercise="01"))
    assert "expected one notebook" in json.loads(results.read_text())["output"]
    results.unlink()
    (source / "second.ipynb").unlink()
    sub = batch.grade_gradescope(source, results, options("never-starts", exercise="01"))
    assert sub.status == "error" and not results.exists()  # an autograder failure, not a 0


# --- the sandbox itself -------------------------------------------------------------------------

PROBE = """
import importlib.util, json, os, socket, sys
import raytrace
def listing(path):
    try:
        return sorted(os.listdir(path))
    except OSError as err:
        return err.strerror
def readable(path):
    try:
        open(path, "rb").read(1)
        return True
    except OSError:
        return False
def size_mb(path):
    s = os.statvfs(path)
    return s.f_blocks * s.f_frsize / 2**20
seen = {"checkout": os.path.exists(sys.argv[1]), "class": os.path.exists(sys.argv[2]),
        "raytrace": raytrace.__file__,
        "reference": importlib.util.find_spec("raytrace.grading.ex01_camera_basis") is not None,
        "installed": listing(sys.argv[4]),
        "shadow": readable("/etc/shadow"), "etc": listing("/etc"), "root": listing("/root"),
        "home": listing("/home"), "tmp_mb": size_mb("/tmp"), "shm_mb": size_mb("/dev/shm"),
        "pids": len([p for p in os.listdir("/proc") if p.isdigit()]),
        "notebook": open("/grader/submission.ipynb").read()}
for name, path in (("package", sys.argv[3]), ("tmp", "/tmp/x")):
    try:
        open(path, "w").write("x")
        seen[name] = "written"
    except OSError:
        seen[name] = "read-only"
try:
    socket.create_connection(("1.1.1.1", 53), timeout=2)
    seen["network"] = True
except OSError:
    seen["network"] = False
print(json.dumps(seen))
"""


@pytest.mark.parametrize("kind", ["bwrap", "unshare"])
def test_the_sandbox_sees_only_what_it_needs(tmp_path, kind, monkeypatch):
    """Inside: the held-back library in place of the installed one, no reference, no other
    submission, not the checkout, a minimal /etc (no shadow), nothing of /root or /home but the
    way to Python, size-capped /tmp and /dev/shm, no network, its own processes."""
    import subprocess

    from raytrace.grading import sandbox, view

    if kind == "bwrap" and sandbox.available()[0] != "bwrap":
        pytest.fail(f"no working bwrap here: {sandbox.available()[1]}")
    notebook = tmp_path / "class" / "submission.ipynb"
    notebook.parent.mkdir()
    notebook.write_text('{"cells": []}')
    package = Path(rt.__file__).resolve().parent
    inside = f"{sandbox.INSIDE_VIEW}/raytrace"
    argv = [sys.executable, "-c", PROBE, str(ROOT / "exercises" / "source"), str(notebook.parent),
            f"{inside}/zz-written-by-a-notebook", str(package)]  # fmt: skip
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setenv("PATH", "/usr/bin:/bin")  # chroot is in /usr/sbin: found all the same
    left_before = set(Path("/tmp").glob("raytrace-root.*"))
    limits = sandbox.Limits(memory_mb=1024)
    box = sandbox.Sandbox(kind, view.build("01-camera-basis"), notebook, scratch, limits)
    proc = box.popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err[-2000:]
    seen = json.loads(out)
    python_root = Path(sys.base_prefix).resolve().parts
    on_the_way = [python_root[2]] if python_root[1] == "root" else "No such file or directory"
    tmp_mb, shm_mb = sandbox.tmpfs_mb(limits)
    assert seen == {"checkout": False, "class": False, "raytrace": f"{inside}/__init__.py",
                    "reference": False, "installed": seen["installed"], "shadow": False,
                    "etc": seen["etc"], "root": on_the_way, "home": seen["home"],
                    "tmp_mb": tmp_mb, "shm_mb": shm_mb, "pids": seen["pids"],
                    "notebook": '{"cells": []}', "package": "read-only", "tmp": "written",
                    "network": False}  # fmt: skip
    assert seen["installed"] in ([], "No such file or directory")  # hidden, or never shown
    assert set(seen["etc"]) <= {*sandbox.ETC, "passwd", "group"}
    assert seen["home"] in ([], "No such file or directory")
    assert seen["pids"] <= 3  # its own PID namespace: the grader and the rest are not there
    assert not (package / "zz-written-by-a-notebook").exists()
    assert set(Path("/tmp").glob("raytrace-root.*")) == left_before  # nothing left on the host


def test_grade_refuses_without_a_sandbox_unless_told(tmp_path, monkeypatch, capsys):
    from raytrace import cli
    from raytrace.grading import sandbox

    monkeypatch.setattr(sandbox, "available", lambda: (None, "no sandbox on testos"))
    (tmp_path / "hw.ipynb").write_bytes(student_notebook())
    code = cli.main(["grade", str(tmp_path / "hw.ipynb"), "--out", str(tmp_path / "g")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no sandbox on testos" in err[0]
    assert "--no-sandbox" in err[0] and not (tmp_path / "g").exists()


def test_a_question_may_allow_library_functions_and_what_they_call():
    from raytrace.grading.core import Check, Question

    def check(answer):
        answer((3.0, 3.0, 2.0))

    def f(lookfrom):
        return rt.initialize(image_width=4, lookfrom=lookfrom).u  # initialize calls camera_basis

    allowed = Question("x", "f", "t", (Check("c", 1, check),), allowed=("raytrace.camera.initialize",))
    assert run_question(allowed, f).points == 1
    forbidden = Question("x", "f", "t", (Check("c", 1, check),))
    assert run_question(forbidden, f).points == 0


# --- what the sandbox's library holds back ------------------------------------------------------------


def _stub_target(fn) -> str | None:
    """The name a held-back stand-in raises for, or None when ``fn`` is a real function."""
    import ast

    if len(fn.body) == 1 and isinstance(fn.body[0], ast.Raise):
        call = fn.body[0].exc
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "_held_back":
            return call.args[0].value
    return None


def _functions(tree):
    import ast

    def walk(node, scope):
        for child in getattr(node, "body", []):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield ".".join([*scope, child.name]), child
            elif isinstance(child, ast.ClassDef):
                yield from walk(child, [*scope, child.name])

    return walk(tree, [])


@pytest.mark.parametrize("exercise", list(registry.EXERCISES))
def test_the_sandbox_library_holds_no_answer_to_its_exercise(exercise):
    """In the copy the sandbox sees: each function a question names in ``holds_back`` raises,
    so does every function outside the student's toolbox, no grading module but the kernel side
    exists, and no docstring states a formula; each helper the grader sends uses only what the
    copy keeps."""
    import ast

    from raytrace.grading import answer, view

    folder = view.build(exercise) / "raytrace"
    held = registry.held_back(exercise)
    stubs, real = set(), set()
    for path in folder.rglob("*.py"):
        parts = path.relative_to(folder).with_suffix("").parts
        module = ".".join(("raytrace", *parts)).removesuffix(".__init__")
        if parts[0] == "grading":
            assert parts in {("grading", "__init__"), ("grading", "pictures")} or parts[1] == "kernel"
            continue
        if parts == ("_held_back",):  # the stand-ins' own module
            continue
        tree = ast.parse(path.read_text())
        for qualname, fn in _functions(tree):
            target = _stub_target(fn)
            (stubs if target else real).add(f"{module}.{qualname}")
            if held.function_held(module, qualname):
                assert target == f"{module}.{qualname}", (module, qualname)
        assert ast.get_docstring(tree) is None, module
    for question in registry.exercise(exercise):
        for name in question.holds_back:
            module, _, function = name.rpartition(".")
            assert callable(getattr(importlib.import_module(module), function)), name  # real
            assert name in stubs, name
    assert real and "raytrace.vec.unit" in real  # the toolbox is whole
    for question in registry.exercise(exercise):
        if question.reference is None or not any(question.name in q.helpers
                                                 for q in registry.exercise(exercise)):  # fmt: skip
            continue
        for target in answer.helper_spec(question.name)["globals"].values():
            module, _, qualname = target.partition(":")
            assert not module.startswith("raytrace.grading"), target
            if module.startswith("raytrace"):
                assert module in registry.STUDENT_LIBRARY and f"{module}.{qualname}" not in stubs
                assert not held.function_held(module, qualname) or not qualname, target


def test_the_sandbox_library_imports_and_its_stand_ins_say_what_they_hold_back():
    import subprocess

    from raytrace.grading import view

    code = (
        "import raytrace, raytrace.grading.kernel.serve, raytrace.rendering\n"
        "from raytrace.grading import check, score, grading\n"
        "from raytrace.grading.pictures import show_camera_basis\n"
        "assert grading() and show_camera_basis(None) is None and check('x', None) is None\n"
        "import raytrace._held_back as h\n"
        "for f in (raytrace.camera_basis, raytrace.render):\n"
        "    try:\n        f(None, None, None)\n    except h.HeldBack as err:\n        print(err)\n"
        "print(h.calls)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": str(view.build("01")), "JAX_PLATFORMS": "cpu"},
                         cwd="/", check=True)  # fmt: skip
    assert "raytrace.camera.camera_basis is held back while the grader runs" in out.stdout
    assert "['raytrace.camera.camera_basis', 'raytrace.rendering.render']" in out.stdout


def test_a_delegated_cgroup_caps_a_submission_and_none_is_made_where_none_is_delegated(tmp_path):
    from raytrace.grading import sandbox

    own = next(line[3:] for line in Path("/proc/self/cgroup").read_text().splitlines()
               if line.startswith("0::"))  # fmt: skip
    folder = tmp_path / own.lstrip("/")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "cgroup.subtree_control").write_text("cpu io\n")
    limits = sandbox.Limits(memory_mb=2048, processes=32)
    assert sandbox.cgroup_for(limits, tmp_path) is None  # memory is not handed down
    (folder / "cgroup.subtree_control").write_text("cpu io memory pids\n")
    group = sandbox.cgroup_for(limits, tmp_path)
    assert group is not None and group.path.parent == folder
    assert (group.path / "memory.max").read_text() == f"{2048 * 2**20}\n"
    assert (group.path / "memory.swap.max").read_text() == "0\n"
    # delegated but not yet handing memory down (systemd-run -p Delegate=yes): the grader moves
    # itself into a leaf, then turns the controllers on for its children
    (folder / "cgroup.subtree_control").write_text("")
    (folder / "cgroup.controllers").write_text("cpu memory pids\n")
    (folder / "cgroup.procs").write_text(f"{os.getpid()}\n1\n")  # shared with another process
    assert sandbox.cgroup_for(limits, tmp_path) is None
    assert not (folder / "raytrace-grader").exists()  # and left as it was
    (folder / "cgroup.procs").write_text(f"{os.getpid()}\n")
    group = sandbox.cgroup_for(limits, tmp_path)
    assert group is not None and group.path.parent == folder
    assert (folder / "raytrace-grader" / "cgroup.procs").read_text() == f"{os.getpid()}\n"
    assert (folder / "cgroup.subtree_control").read_text() == "+memory +pids\n"
    (folder / "cgroup.controllers").write_text("cpu\n")  # memory not offered: none
    (folder / "cgroup.subtree_control").write_text("")
    assert sandbox.cgroup_for(limits, tmp_path) is None
