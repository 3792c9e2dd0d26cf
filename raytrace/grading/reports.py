"""What the instructor gets: feedback per student, the class summary, and files an LMS imports.

Everything is written atomically as each submission finishes (``Recorder``), so a batch that is
stopped keeps what it graded, and ``--resume`` reads ``results.jsonl`` back. Paths in every
report are relative to the submissions folder; feedback files are named by the student (the
roster's id, else the submission's path). Every string a student wrote is cleaned first
(``sanitize.py``), and every spreadsheet cell is kept text.

* ``feedback/<student>.txt``: the check cells' own text, the written answers with their marks,
  the grader's notes;
* ``summary.csv`` / ``summary.json``: per submission the status, score, each question, the
  written answers and their marks, the total;
* ``marks.csv``: the written answers to mark (``marks.py``), written once, never overwritten;
* with a Canvas gradebook export as the roster, that file back with the assignment's column
  filled (``canvas.py``);
* ``gradescope/<student>/results.json``: Gradescope's autograder results format.
"""

from __future__ import annotations

import csv
import io
import json
import os
import threading
from pathlib import Path

from ..files import write_atomic
from . import marks
from .core import feedback, hidden_symptoms
from .grader import Submission, resume_key
from .registry import ANSWERS, EXERCISES
from .sanitize import spreadsheet_cell
from .submissions import file_names


def feedback_text(sub: Submission, *, hidden: bool = True) -> str:
    """What one student gets: the same feedback as the check cells, the written answers with
    their marks, then the grader's notes. ``hidden=False`` leaves the hidden checks out
    (Gradescope's visible output)."""
    marked = sum(m["points"] for m in sub.marks.values())
    marked_max = sum(m["max_points"] for m in sub.marks.values())
    if sub.status == "graded":
        score = (sub.score if hidden else _visible_points(sub)) + marked
        best = (sub.max_score if hidden else _visible_points(sub, best=True)) + marked_max
        head = f"{sub.name}: {_num(score)} / {_num(best)} points ({sub.exercise})"
    elif sub.status == "refused":
        head = (f"{sub.name}: {_num(marked)} / {_num(sub.max_score + marked_max)} points, not "
                f"graded ({sub.exercise or 'exercise unknown'})")  # fmt: skip
    else:
        head = f"{sub.name}: not graded ({sub.exercise or 'exercise unknown'})"
    lines = [head, ""]
    for q in sub.questions:
        lines += [feedback(q, hidden=hidden), ""]
    if sub.answers:
        lines.append("Written answers (your instructor marks these by hand):")
        for key, text in sub.answers.items():
            body = (text or "(no answer)").replace("\n", "\n      ")
            lines.append(f"  [{key}] {body}")
            mark = sub.marks.get(key)
            if mark is None:
                lines.append("      mark: not marked yet")
            else:
                comment = f": {mark['comment']}" if mark["comment"] else ""
                lines.append(f"      mark: {_num(mark['points'])} / {_num(mark['max_points'])}{comment}")
        lines.append("")
    if sub.cell_errors:
        lines.append("Cells that failed:")
        lines += [f"  cell {e['cell']}: {e['error']}" for e in sub.cell_errors]
    if sub.kernel_events:
        lines.append("While the cells ran:")
        lines += [f"  {e}" for e in sub.kernel_events]
    if sub.notes:
        lines.append("Grader notes:")
        lines += [f"  {n}" for n in sub.notes]
    return "\n".join(lines).rstrip() + "\n"


def _visible_points(sub: Submission, best: bool = False) -> int:
    key = "max_points" if best else "points"
    return sum(c[key] for q in sub.questions for c in q["checks"])


def _num(x) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:.2f}"


def _shown(sub: Submission, value):
    """A score as a report shows it: the points of a graded or refused submission (a refusal is
    the student's: nothing gradable was handed in), empty for a grader failure, never a 0."""
    return value if sub.earned else ""


def _question_columns(subs: list[Submission]) -> list[tuple[str, int]]:
    seen: dict[str, int] = {}
    for s in subs:
        for q in s.questions:
            seen.setdefault(q["question"], q["max_points"])
    return list(seen.items())


def _answer_columns(subs: list[Submission]) -> list[str]:
    """The written answers the exercises ask for (no id a submission invented)."""
    exercises = dict.fromkeys(s.exercise for s in subs if s.exercise)
    return list(dict.fromkeys(a for e in exercises for a in ANSWERS.get(e, ())))


def summary_csv(subs: list[Submission]) -> str:
    questions, answers = _question_columns(subs), _answer_columns(subs)
    out = io.StringIO()
    writer = _writer(out)
    writer.writerow(["student", "submission", "exercise", "status", "score", "max_score",
                     "written", "total", "max_total", *(q for q, _ in questions),
                     *(f"answer:{a}" for a in answers), *(f"mark:{a}" for a in answers),
                     "notes"])  # fmt: skip
    for s in subs:
        points = {q["question"]: q["points"] for q in s.questions}
        refused = s.status == "refused"
        marks = {a: m["points"] for a, m in s.marks.items()}
        writer.writerow([s.student, s.name, s.exercise or "", s.status, _shown(s, s.score), s.max_score,
                         _shown(s, sum(marks.values())), _shown(s, s.total), s.total_max,
                         *(points.get(q, 0 if refused else "") for q, _ in questions),
                         *(s.answers.get(a, "") for a in answers),
                         *(marks.get(a, "") for a in answers), "; ".join(s.notes)])  # fmt: skip
    return out.getvalue()


class _writer:
    """A CSV writer whose every cell a spreadsheet keeps as text (``sanitize.spreadsheet_cell``)."""

    def __init__(self, out):
        self._csv = csv.writer(out)

    def writerow(self, row):
        self._csv.writerow([spreadsheet_cell(v) for v in row])


def summary_json(subs: list[Submission], versions: dict | None = None) -> str:
    data = {"versions": versions or {}, "submissions": [s.to_dict() for s in subs]}
    return json.dumps(data, indent=1) + "\n"


def gradescope_results(sub: Submission) -> dict:
    """Gradescope's ``results.json``: the score, one test per visible check, each question's
    hidden checks as one test shown only after the grades are published, and a visible output
    (the feedback without anything of the hidden checks), all as plain text."""
    tests = []
    for q in sub.questions:
        for c in q["checks"]:
            tests.append({
                "name": f"{q['question']}: {c['name']}",
                "score": c["points"],
                "max_score": c["max_points"],
                "output": c["message"],
                "visibility": "visible",
            })  # fmt: skip
        hidden = q["hidden_checks"]
        if hidden["total"]:
            tests.append({
                "name": f"{q['question']}: hidden checks",
                "score": hidden["points"],
                "max_score": hidden["max_points"],
                "output": "\n".join(
                    [f"{hidden['passed']} of {hidden['total']} passed", *hidden_symptoms(hidden)]
                ),
                "visibility": "after_published",
            })  # fmt: skip
    for answer, mark in sub.marks.items():
        tests.append({
            "name": f"written answer: {answer}",
            "score": mark["points"],
            "max_score": mark["max_points"],
            "output": mark["comment"],
            "visibility": "visible",
        })  # fmt: skip
    return {
        "score": sub.total if sub.earned else 0,
        "execution_time": round(sub.seconds, 2),
        "output": feedback_text(sub, hidden=False),
        "output_format": "text",
        "test_output_format": "text",
        "test_name_format": "text",
        "visibility": "visible",
        "stdout_visibility": "hidden",
        "tests": tests,
    }


class Recorder:
    """Writes each result as it comes (feedback file and a line of ``results.jsonl``), then the
    class summaries at the end."""

    def __init__(self, out_dir: Path, students: list[str], *, gradescope: bool = False):
        self.out = Path(out_dir)
        (self.out / "feedback").mkdir(parents=True, exist_ok=True)
        # One file name per submission (two submissions of one student get two files).
        self.names = file_names(students)
        self.gradescope = gradescope
        self.lock = threading.Lock()
        self.jsonl = self.out / "results.jsonl"

    def load(self) -> dict[str, Submission]:
        """Results already graded, by content (for ``--resume``)."""
        done: dict[str, Submission] = {}
        if not self.jsonl.exists():
            return done
        for line in self.jsonl.read_text(encoding="utf-8").splitlines():
            try:
                sub = Submission.from_dict(json.loads(line)).cleaned()
            except (ValueError, TypeError, AttributeError):
                continue
            if sub.sha256:
                done[resume_key(sub.sha256, sub.exercise)] = sub
        return done

    def add(self, index: int, sub: Submission) -> None:
        """Record submission number ``index`` of the batch."""
        name = self.names[index]
        with self.lock:
            write_atomic(self.out / "feedback" / f"{name}.txt", feedback_text(sub).encode())
            if self.gradescope:
                path = self.out / "gradescope" / name / "results.json"
                path.parent.mkdir(parents=True, exist_ok=True)
                write_atomic(path, json.dumps(gradescope_results(sub), indent=1).encode())
            with open(self.jsonl, "a", encoding="utf-8") as f:
                f.write(json.dumps(sub.to_dict()) + "\n")
                f.flush()
                os.fsync(f.fileno())

    def finish(self, subs: list[Submission], versions: dict, json_path=None, csv_path=None):
        written = {"feedback": self.out / "feedback"}
        for key, path, text in (
            ("csv", csv_path or self.out / "summary.csv", summary_csv(subs)),
            ("json", json_path or self.out / "summary.json", summary_json(subs, versions)),
        ):
            write_atomic(Path(path), text.encode())
            written[key] = Path(path)
        written["marks"] = self.out / "marks.csv"
        if not written["marks"].exists() and any(s.answers for s in subs):  # the instructor's
            write_atomic(written["marks"], marks.template(subs).encode())
        return written


def class_table(subs: list[Submission]) -> str:
    width = min(max([len(s.student) for s in subs] + [10]), 40)
    lines = [f"{'student':<{width}}  score  notes"]
    for s in subs:
        score = f"{_num(s.total):>2}/{_num(s.total_max):<2}" if s.status == "graded" else s.status.upper()
        lines.append(f"{s.student[:width]:<{width}}  {score:<5}  {'; '.join(s.notes)[:70]}")
    graded = [s for s in subs if s.status == "graded" and s.max_score]
    if graded:
        mean = sum(s.score / s.max_score for s in graded) / len(graded)
        lines.append(f"{len(subs)} submissions, {len(graded)} graded, mean {mean:.0%} of the points")
    errors = [s for s in subs if s.status == "error"]
    if errors:
        lines.append(f"{len(errors)} NOT GRADED (grader failures, not zeros): see their notes")
    return "\n".join(lines)


__all__ = ["EXERCISES", "Recorder", "class_table", "feedback_text", "gradescope_results",
           "summary_csv", "summary_json"]  # fmt: skip
