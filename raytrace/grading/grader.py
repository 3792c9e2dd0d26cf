"""The batch grader behind ``raytrace grade``: a folder of submissions in, scores and feedback out.

Each submission is copied alone into a fresh folder and run by ``worker`` in its own process and
kernel, under a memory limit and per-cell time limits, two or more at a time. Whatever one
notebook does (raise, hang, print megabytes, delete files, never define the function) costs it
the points of what it broke and cannot stop the batch: a worker that dies or runs past the
backstop is scored from the registry with zero for what it never reported.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from ..scene import write_atomic
from .core import feedback, run_question
from .registry import EXERCISES
from .registry import exercise as exercise_questions


@dataclasses.dataclass
class Submission:
    path: Path
    exercise: str | None
    score: int
    max_score: int
    questions: list[dict]
    cell_errors: list[dict]
    events: list[str]
    seconds: float

    def to_dict(self) -> dict:
        return {
            "path": str(self.path),
            "exercise": self.exercise,
            "score": self.score,
            "max_score": self.max_score,
            "questions": self.questions,
            "cell_errors": self.cell_errors,
            "events": self.events,
            "seconds": self.seconds,
        }


def find_notebooks(paths) -> list[Path]:
    """The ``.ipynb`` files named, and those inside named folders (checkpoints skipped)."""
    found = []
    for p in map(Path, paths):
        if p.is_dir():
            found += sorted(q for q in p.rglob("*.ipynb") if ".ipynb_checkpoints" not in q.parts)
        else:
            found.append(p)
    return found


def detect_exercise(path: Path, default: str | None = None) -> str | None:
    """The exercise a notebook answers: its metadata, else its file name, else ``default``."""
    try:
        meta = json.loads(path.read_text(encoding="utf-8")).get("metadata", {})
        name = meta.get("raytrace", {}).get("exercise")
        if name in EXERCISES:
            return name
    except (OSError, ValueError, AttributeError):
        pass
    stem = path.stem.lower()
    for name in EXERCISES:
        if name in stem:
            return name
    match = re.match(r"^(?:ex(?:ercise)?[-_ ]?)?0?([1-9])(?:\D|$)", stem)
    if match:
        for name in EXERCISES:
            if int(name[:2]) == int(match.group(1)):
                return name
    return default


def _empty_questions(exercise: str | None, note: str) -> list[dict]:
    """Zero for every question of ``exercise``, in the same shape as a graded one."""
    if exercise is None:
        return []
    return [{**run_question(q, None).to_dict(), "note": note} for q in exercise_questions(exercise)]


def grade_one(path: Path, exercise: str | None, timeout: float, memory_mb: int) -> Submission:
    t0 = time.perf_counter()
    if exercise is None:
        return Submission(
            path, None, 0, 0, [], [],
            ["cannot tell which exercise this is: pass --exercise"], 0.0,
        )  # fmt: skip
    questions_max = sum(q.max_points for q in exercise_questions(exercise))
    with tempfile.TemporaryDirectory(prefix="raytrace-grade-") as tmp:
        work = Path(tmp) / "work"
        work.mkdir()
        copy = work / "submission.ipynb"
        result_file = Path(tmp) / "result.json"
        try:
            shutil.copyfile(path, copy)
        except OSError as err:
            return Submission(path, exercise, 0, questions_max, _empty_questions(exercise, "not read"),
                              [], [f"cannot read the notebook: {err}"], 0.0)  # fmt: skip
        grade_timeout = max(120.0, 4 * timeout)
        backstop = 12 * timeout + grade_timeout + 60
        cmd = [
            sys.executable, "-m", "raytrace.grading.worker", str(copy), exercise, str(result_file),
            "--timeout", str(timeout), "--grade-timeout", str(grade_timeout),
            "--memory-mb", str(memory_mb),
        ]  # fmt: skip
        log = Path(tmp) / "worker.log"
        events = []
        # A secret only this process and the worker know (given on stdin, which the notebook
        # cannot read back): a result file the notebook forged in the scratch folder lacks it.
        token = secrets.token_hex(16)
        with open(log, "wb") as err_out:
            proc = subprocess.Popen(
                cmd, cwd=work, stdin=subprocess.PIPE, stdout=err_out, stderr=err_out,
                start_new_session=True,
            )  # fmt: skip
            try:
                proc.stdin.write(token.encode() + b"\n")
                proc.stdin.close()
            except OSError:  # the worker already died; reported below
                pass
            try:
                proc.wait(timeout=backstop)
            except subprocess.TimeoutExpired:
                _kill_group(proc)
                events.append(f"stopped after {backstop:g} s in all")
        result = None
        if result_file.exists():
            try:
                result = json.loads(result_file.read_text(encoding="utf-8"))
            except ValueError:
                result = None
            if not isinstance(result, dict) or result.get("token") != token:
                result = None
                events.append("a results file not written by the grader was ignored")
        if result is None:
            tail = log.read_text(encoding="utf-8", errors="replace")[-400:] if log.exists() else ""
            events.append(
                "the grader's worker did not finish" + (f": {tail.strip()}" if tail.strip() else "")
            )
            result = {"questions": None, "cell_errors": [], "events": [], "seconds": 0.0}
    questions = result["questions"]
    events = result["events"] + events
    if questions is None:
        questions = _empty_questions(exercise, "not graded: the notebook never reached the end")
        events.append("no scores came back from the kernel")
    score = sum(q["points"] for q in questions)
    return Submission(
        path, exercise, score, questions_max, questions, result["cell_errors"], events,
        round(time.perf_counter() - t0, 2),
    )  # fmt: skip


def _kill_group(proc: subprocess.Popen) -> None:
    import signal

    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the worker and whatever it started
    except (AttributeError, ProcessLookupError, PermissionError):  # no process groups (Windows)
        proc.kill()
    proc.wait()


def grade_all(
    paths: list[Path],
    *,
    exercise: str | None = None,
    timeout: float = 60.0,
    memory_mb: int = 3072,
    jobs: int | None = None,
    progress: Callable[[int, int, Submission], None] | None = None,
) -> list[Submission]:
    """Grade every notebook, ``jobs`` at a time; results in the order of ``paths``."""
    jobs = jobs or max(1, min(4, os.cpu_count() or 1))
    results: dict[int, Submission] = {}
    lock = threading.Lock()
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {
            pool.submit(grade_one, p, detect_exercise(p, exercise), timeout, memory_mb): n
            for n, p in enumerate(paths)
        }
        for future in as_completed(futures):
            n = futures[future]
            results[n] = future.result()
            with lock:
                if progress:
                    progress(len(results), len(paths), results[n])
    return [results[n] for n in range(len(paths))]


# --- what the instructor gets ----------------------------------------------------------------------


def feedback_text(sub: Submission) -> str:
    """What one student gets: the same feedback as the check cells, then the grader's notes."""
    title = f"{sub.path.name}: {sub.score} / {sub.max_score} points"
    lines = [f"{title} ({sub.exercise or 'exercise unknown'})", ""]
    for q in sub.questions:
        lines += [feedback(q), ""]
    if sub.cell_errors:
        lines.append("Cells that failed:")
        lines += [f"  cell {e['cell']}: {e['error']}" for e in sub.cell_errors]
    if sub.events:
        lines.append("Grader notes:")
        lines += [f"  {e}" for e in sub.events]
    return "\n".join(lines).rstrip() + "\n"


def summary_csv(subs: list[Submission]) -> str:
    names = sorted({q["question"] for s in subs for q in s.questions})
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["path", "exercise", "score", "max_score", *names, "notes"])
    for s in subs:
        points = {q["question"]: q["points"] for q in s.questions}
        writer.writerow([str(s.path), s.exercise or "", s.score, s.max_score,
                         *(points.get(n, "") for n in names), "; ".join(s.events)])  # fmt: skip
    return out.getvalue()


def summary_json(subs: list[Submission]) -> str:
    return json.dumps({"submissions": [s.to_dict() for s in subs]}, indent=1) + "\n"


def write_reports(subs: list[Submission], out_dir: Path, json_path: Path | None = None,
                  csv_path: Path | None = None) -> dict[str, Path]:  # fmt: skip
    """Feedback per student in ``out_dir/feedback``, the class in ``summary.csv``/``.json``;
    every file written atomically."""
    out_dir = Path(out_dir)
    (out_dir / "feedback").mkdir(parents=True, exist_ok=True)
    used: set[str] = set()
    for s in subs:
        name = s.path.stem
        n = 1
        while name in used:
            n += 1
            name = f"{s.path.stem}-{n}"
        used.add(name)
        write_atomic(out_dir / "feedback" / f"{name}.txt", feedback_text(s).encode())
    written = {"feedback": out_dir / "feedback"}
    for key, path, text in (
        ("csv", csv_path or out_dir / "summary.csv", summary_csv(subs)),
        ("json", json_path or out_dir / "summary.json", summary_json(subs)),
    ):
        write_atomic(Path(path), text.encode())
        written[key] = Path(path)
    return written


def class_table(subs: list[Submission]) -> str:
    width = max([len(s.path.name) for s in subs] + [10])
    lines = [f"{'submission':<{width}}  score  notes"]
    for s in subs:
        note = "; ".join(s.events)[:60]
        lines.append(f"{s.path.name:<{width}}  {s.score:>2}/{s.max_score:<2}  {note}")
    if subs:
        mean = sum(s.score / s.max_score for s in subs if s.max_score) / max(
            1, sum(1 for s in subs if s.max_score)
        )
        lines.append(f"{len(subs)} submissions, mean {mean:.0%} of the points")
    return "\n".join(lines)
