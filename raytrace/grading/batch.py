"""``raytrace grade`` as a library call: find, name, grade, record, summarise.

The CLI checks the flags and calls :func:`grade_folder`; Gradescope's ``run_autograder`` calls
:func:`grade_gradescope`. Progress goes to ``progress`` (a line per submission as it finishes);
results are on disk as each one finishes.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from . import grader, reports, sandbox, submissions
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
) -> tuple[list[grader.Submission], dict]:
    not_dumpable()  # no submission's process may read this one's memory or pipes
    entries = submissions.find(paths)
    rows = submissions.read_roster(roster) if roster else None
    students = []
    for entry in entries:
        student = submissions.student_of(entry, rows)
        students.append(student if student is not None else f"unknown:{entry.name}")
    recorder = reports.Recorder(out_dir, students, gradescope=gradescope)
    done = recorder.load() if resume else None

    def on_result(index, count, total, sub):
        recorder.add(index, sub)
        if progress:
            progress(count, total, sub)

    t0 = time.perf_counter()
    subs = grader.grade_all(entries, options, students=students, jobs=jobs, done=done,
                            on_result=on_result)  # fmt: skip
    for sub in subs:
        if sub.student.startswith("unknown:"):
            sub.notes.append("not on the roster")
    written = recorder.finish(subs, versions(), json_path, csv_path)
    written["seconds"] = time.perf_counter() - t0
    return subs, written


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
