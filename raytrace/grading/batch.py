"""``raytrace grade`` as a library call: find, name, grade, record, summarise.

The CLI checks the flags and calls :func:`grade_folder`; Gradescope's ``run_autograder`` calls
:func:`grade_gradescope`. Progress goes to ``progress`` (a line per submission as it finishes);
results are on disk as each one finishes.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from . import canvas, grader, marks, reports, sandbox, submissions
from .kernel.limits import not_dumpable


def versions() -> dict:
    """The versions this grade was computed with, and where they differ from the course pin
    (written into ``summary.json``: the same key gives the same rays only on the same versions)."""
    from .. import versions as pin

    have = pin.installed(["raytrace", "jax", "jaxlib", "numpy", "nbclient", "ipykernel"])
    differ = pin.check_pinned(warn=False)
    return {
        "python": sys.version.split()[0],
        **{name: version for name, version in have.items() if version},
        "differs_from_course_pin": {k: {"pinned": a, "installed": b} for k, (a, b) in differ.items()},
    }


def grade_folder(
    paths: list[str],
    out_dir: Path,
    options: grader.Options,
    *,
    jobs: int = 2,
    roster: Path | None = None,
    resume: bool = False,
    gradescope: bool = True,
    json_path: Path | None = None,
    csv_path: Path | None = None,
    progress=None,
    marks_file: Path | None = None,
    canvas_column: str | None = None,
) -> tuple[list[grader.Submission], dict]:
    """Grade ``paths`` into ``out_dir``. ``roster`` is a Canvas gradebook export (then that file
    comes back under ``out_dir`` with the assignment's column filled: ``canvas.py``) or a
    ``pattern,student_id`` CSV; ``marks_file`` holds the written answers' marks (``marks.py``).
    Raises ``canvas.CanvasError`` or ``marks.MarksError`` before grading anything when one of
    those files cannot be used."""
    not_dumpable()  # no submission's process may read this one's memory or pipes
    entries = submissions.find(paths)
    book = canvas.read(roster) if roster and canvas.is_gradebook(roster) else None
    rows = submissions.read_roster(roster) if roster and book is None else None
    marked = marks.read(marks_file) if marks_file else {}
    if book is not None and options.exercise is not None:
        book.column_for(options.exercise, canvas_column)  # a column that cannot be chosen: now
    students, users = [], []
    known = book.ids() if book is not None else {}
    for entry in entries:
        if book is not None:
            user = canvas.user_id_of(entry.name, set(known))
            student = f"{known[user][0]} ({user})" if user else None
        else:
            user, student = None, submissions.student_of(entry, rows)
        users.append(user)
        students.append(student if student is not None else f"unknown:{entry.name}")
    recorder = reports.Recorder(out_dir, students, gradescope=gradescope)
    done = recorder.load() if resume else None

    def on_result(index, count, total, sub):
        if sub.student.startswith("unknown:") and "not on the roster" not in sub.notes:
            sub.notes.append("not on the roster")
        sub.marks = {a: marked[(sub.name, a)] for a in sub.answers if (sub.name, a) in marked}
        recorder.add(index, sub)
        if progress:
            progress(count, total, sub)

    t0 = time.perf_counter()
    subs = grader.grade_all(entries, options, students=students, jobs=jobs, done=done,
                            on_result=on_result)  # fmt: skip
    warnings = marks.apply(subs, marked)
    scores = _latest_per_student(subs, users, entries) if book is not None else {}
    written = recorder.finish(subs, versions(), json_path, csv_path)
    written["warnings"] = warnings
    if book is not None:
        exercises = {s.exercise for s in subs if s.exercise}
        exercise = options.exercise or (exercises.pop() if len(exercises) == 1 else None)
        written["canvas"] = canvas.write(book, book.column_for(exercise, canvas_column), scores,
                                         out_dir)  # fmt: skip
    written["seconds"] = time.perf_counter() - t0
    return subs, written


def _latest_per_student(subs, users, entries) -> dict[str, float | None]:
    """Each Canvas student's total for the gradebook: their latest file (the highest Canvas
    file id) counts, and the others are noted; a grader failure is empty, never a zero."""
    latest: dict[str, tuple[int, grader.Submission]] = {}
    for sub, user, entry in zip(subs, users, entries):
        if user is None:
            continue
        file_id = canvas.file_id_of(entry.name)
        if user not in latest or file_id > latest[user][0]:
            latest[user] = (file_id, sub)
    for sub, user in zip(subs, users):
        if user is not None and latest[user][1] is not sub:
            sub.notes.append("superseded by a later file of the same student (not in the Canvas file)")
    return {user: (sub.total if sub.earned else None) for user, (_, sub) in latest.items()}


def grade_gradescope(
    submission_dir: Path = Path("/autograder/submission"),
    results: Path = Path("/autograder/results/results.json"),
    options: grader.Options | None = None,
) -> grader.Submission:
    """Grade the one notebook handed in to Gradescope and write its ``results.json``, with the
    same sandbox as a batch where the container allows one (else, as root, a user of its own:
    ``sandbox.py``). A result the submission earned, a zero included (nothing gradable handed
    in, a notebook that breaks), is written; when the grader itself fails (status ``error``)
    no results are written, so Gradescope shows an autograder failure to the instructor
    instead of a zero. Every process of the submission is gone before anything is written."""
    import json

    from ..files import write_atomic

    not_dumpable()
    options = options or grader.Options(sandbox=sandbox.available()[0])
    results.parent.mkdir(parents=True, exist_ok=True)
    results.unlink(missing_ok=True)  # no file there unless this run writes it
    entries = submissions.find([submission_dir])
    if len(entries) != 1:
        sub = grader.Submission(
            name=submission_dir.name, student="submission", exercise=options.exercise,
            status="refused", score=0, max_score=grader._max(options.exercise), questions=[],
            notes=[f"expected one notebook (.ipynb) in the submission, found {len(entries)}"],
        )  # fmt: skip
    else:
        sub = grader.grade_one(entries[0], "submission", options)
    if sub.status != "error":
        write_atomic(results, json.dumps(reports.gradescope_results(sub), indent=1).encode())
    return sub
