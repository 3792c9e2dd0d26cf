"""Marks for the written answers: an instructor's file in, totals and feedback out.

The grader collects each written answer (a notebook's ``# %% [answer] ID`` cells) and writes
``OUT/marks.csv``, a row per submission and answer, for the instructor to fill in::

    submission,student,answer,max_points,points,comment,answer_text
    jane/hw.ipynb,jane,why-v-is-unit,2,,,"Because u and w are ..."

``points`` (a number from 0 to ``max_points``) and ``comment`` are the instructor's;
``max_points`` may be changed too. Grading again with ``--resume --marks OUT/marks.csv``
re-runs only the report step (each notebook's result is kept while its content is
unchanged): every total, the feedback files, the class summaries, a Canvas gradebook file and
Gradescope's results then count the marks, and each student reads their mark and comment
under their answer. An answer without points is shown as not marked yet and counts nothing.
The grader never overwrites a ``marks.csv`` that is there already.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from .sanitize import clean_text, spreadsheet_cell

COLUMNS = ("submission", "student", "answer", "max_points", "points", "comment", "answer_text")
DEFAULT_POINTS = 2  # a written answer's maximum until the instructor says otherwise
SHOWN = 300  # characters of each answer copied into the file, to mark from


class MarksError(ValueError):
    """A marks file that cannot be used (names the line)."""


def template(subs) -> str:
    """The marks file for ``subs``: a row per submission and written answer, points empty."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    for sub in subs:
        for answer, text in sub.answers.items():
            shown = clean_text(text)[:SHOWN]
            writer.writerow([spreadsheet_cell(v) for v in
                             (sub.name, sub.student, answer, DEFAULT_POINTS, "", "", shown)])  # fmt: skip
    return out.getvalue()


def read(path: Path) -> dict[tuple[str, str], dict]:
    """``{(submission, answer): {"points", "max_points", "comment"}}`` for every marked row
    (:class:`MarksError` naming the line of anything that is not a mark)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except OSError as err:
        raise MarksError(f"{path}: {err.strerror}") from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or [c.strip() for c in rows[0][:6]] != list(COLUMNS[:6]):
        raise MarksError(f"{path}:1: expected the columns {', '.join(COLUMNS)}")
    marks: dict[tuple[str, str], dict] = {}
    for number, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        cells = dict(zip(COLUMNS, (c.strip() for c in row)))
        submission = _unquoted(cells.get("submission", ""))
        answer = cells.get("answer", "")
        if not submission or not answer:
            raise MarksError(f"{path}:{number}: a row needs its submission and answer")
        if not cells.get("points"):
            continue  # not marked yet
        best = _number(path, number, "max_points", cells.get("max_points") or str(DEFAULT_POINTS))
        points = _number(path, number, "points", cells["points"])
        if not 0 <= points <= best:
            raise MarksError(f"{path}:{number}: points {cells['points']} is not between 0 and "
                             f"max_points {cells.get('max_points') or DEFAULT_POINTS}")  # fmt: skip
        if (submission, answer) in marks:
            raise MarksError(f"{path}:{number}: a second mark for {submission} {answer}")
        marks[(submission, answer)] = {"points": points, "max_points": best,
                                       "comment": clean_text(_unquoted(cells.get("comment", "")))}  # fmt: skip
    return marks


def apply(subs, marks: dict[tuple[str, str], dict]) -> list[str]:
    """Put each mark on its submission (``sub.marks``); returns a line for each mark that names
    no submission or answer of this batch (the caller says so: nothing is silently dropped)."""
    known = {(s.name, a) for s in subs for a in s.answers}
    for sub in subs:
        sub.marks = {a: marks[(sub.name, a)] for a in sub.answers if (sub.name, a) in marks}
    return [f"a mark for {s} {a} names no submission's written answer in this batch"
            for s, a in marks if (s, a) not in known]  # fmt: skip


def _number(path, number: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise MarksError(f"{path}:{number}: {column} {text!r} is not a number") from None
    if not math.isfinite(value) or value < 0:
        raise MarksError(f"{path}:{number}: {column} {text!r} is not a number >= 0")
    return int(value) if value.is_integer() else value


def _unquoted(text: str) -> str:
    """A cell as the instructor meant it: the ``'`` the template put before a cell that would
    start a formula is not part of it."""
    return text[1:] if text.startswith("'") and text[1:2] in ("=", "+", "-", "@") else text
