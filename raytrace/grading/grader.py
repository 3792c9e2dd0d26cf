"""The batch grader behind ``raytrace grade``: a folder of submissions in, scores and feedback out.

The grader decides every point itself. Each submission's cells run in its own kernel, inside a
sandbox (``sandbox.py``), driven by ``worker``. The grader then calls the student's functions
there, on inputs it chooses (the hidden checks' fresh for every run), reads back plain values and
computes every check in this process with ``run_question``, the same code as the notebook's check
cells. Nothing a notebook prints, writes, patches or forges can earn more than its answers earn.

Failures are told apart. What the submission does (raise, hang, exit, kill its kernel, flood
output, use too much memory) costs the points of what it broke. What fails on the grader's side
(a sandbox or kernel that does not start, before any student code has run) is retried, and
reported as ``not graded: REASON`` with status ``error``, never as the student's zero.
"""

from __future__ import annotations

import dataclasses
import json
import queue
import secrets
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from . import answer, plain, sandbox, submissions
from .core import run_question, short
from .notebooks import written_answers
from .registry import exercise as exercise_questions
from .worker import WALL_FACTOR

TRIES = 3  # a submission whose sandbox or kernel fails to start is tried this many times
STARTUP_SECONDS = 180.0  # for the sandbox and kernel to come up, before any student code runs
LINE_LIMIT = 80 * 2**20  # the longest line a worker may send


class GraderFailure(Exception):
    """Something on the grader's side failed before the student's code ran: try again."""

    def __init__(self, reason: str, log: str = ""):
        super().__init__(reason)
        self.log = log  # the worker's last log line: for the instructor's JSON, not the feedback


@dataclasses.dataclass
class Options:
    exercise: str | None = None
    timeout: float = 60.0  # per cell and per call
    limits: sandbox.Limits = dataclasses.field(default_factory=sandbox.Limits)
    sandbox: str | None = "bwrap"  # "bwrap", "unshare", or None (--no-sandbox)
    submission_seconds: float = 900.0  # the most one submission may take, all in
    worker: list[str] | None = None  # the worker's command (tests swap in a hostile one)


@dataclasses.dataclass
class Submission:
    name: str  # relative to the submissions folder
    student: str
    exercise: str | None
    status: str  # "graded", "refused" (not read: a link, not a notebook) or "error" (ours)
    score: int
    max_score: int
    questions: list[dict]
    cell_errors: list[dict] = dataclasses.field(default_factory=list)  # as the worker told them
    kernel_events: list[str] = dataclasses.field(default_factory=list)  # likewise: feedback only
    notes: list[str] = dataclasses.field(default_factory=list)  # the grader's own words
    answers: dict[str, str] = dataclasses.field(default_factory=dict)  # written answers
    seconds: float = 0.0
    sha256: str = ""
    path: str = ""
    log: str = ""  # why the grader failed, from its worker's log (summary.json only)

    def to_dict(self) -> dict:
        """Everything but the absolute path: reports name a submission relative to its folder."""
        data = dataclasses.asdict(self)
        del data["path"]
        return data

    @classmethod
    def from_dict(cls, data: dict) -> Submission:
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in fields})


# --- the grader's side of the conversation --------------------------------------------------------


class Session:
    """One submission's sandboxed worker: start it, read its lines, ask it to run functions."""

    def __init__(self, notebook: Path, scratch: Path, options: Options):
        self.options = options
        self.deadline = time.monotonic() + options.submission_seconds
        inner_notebook = "/grader/submission.ipynb" if options.sandbox else str(notebook)
        folder = "/tmp/raytrace" if options.sandbox else str(scratch / "inside")
        argv = options.worker or [sys.executable, "-m", "raytrace.grading.worker"]
        argv = [*argv, inner_notebook, folder, "--timeout", str(options.timeout),
                *sandbox.limit_arguments(options.limits)]  # fmt: skip
        self.log_path = scratch / "worker.log"
        self.log = open(self.log_path, "wb")  # noqa: SIM115 - open for the sandbox's life
        self.proc = subprocess.Popen(
            sandbox.command(argv, notebook, options.sandbox),
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, cwd=scratch,
            start_new_session=True,
        )  # fmt: skip
        self.watchdog = sandbox.Watchdog(self.proc, options.limits)
        self.watchdog.start()
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.next_id = 0
        self.lost: str | None = None  # why the worker stopped answering
        self.closed = False

    def _read(self):
        try:
            while True:
                line = self.proc.stdout.readline(LINE_LIMIT)
                if not line:
                    break
                if not line.endswith(b"\n"):
                    self.lines.put(("overflow", None))
                    break
                try:
                    self.lines.put(("line", json.loads(line)))
                except ValueError:
                    continue
        finally:
            self.lines.put(("eof", None))

    def receive(self, seconds: float, want: Callable[[dict], bool]) -> dict | None:
        """The next message ``want`` accepts within ``seconds``; None when the worker went quiet
        or away (``lost`` then says which)."""
        end = min(time.monotonic() + seconds, self.deadline)
        while True:
            left = end - time.monotonic()
            if left <= 0:
                self.lost = self.lost or (
                    "the submission used up its time" if time.monotonic() >= self.deadline
                    else "the notebook's kernel stopped answering"
                )  # fmt: skip
                return None
            try:
                kind, message = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            if kind != "line":
                self.lost = self.lost or "the notebook's kernel stopped answering"
                return None
            if isinstance(message, dict) and want(message):
                return message

    def request(self, name: str, op: str, args: tuple, axes, limit: int, helpers=(),
                allowed=()) -> dict:  # fmt: skip
        if self.lost:
            return {"error": {"type": "TimedOut", "message": self.lost}}
        self.next_id += 1
        ident = self.next_id
        seconds = self.options.timeout
        message = {"id": ident, "op": op, "name": name, "args": plain.encode(args),
                   "axes": axes, "limit": limit, "seconds": seconds,
                   "helpers": list(helpers), "allowed": list(allowed)}  # fmt: skip
        try:
            self.proc.stdin.write((json.dumps(message) + "\n").encode())
            self.proc.stdin.flush()
        except OSError:
            self.lost = "the notebook's kernel stopped answering"
            return {"error": {"type": "TimedOut", "message": self.lost}}
        got = self.receive(seconds * WALL_FACTOR + 30, lambda m: m.get("id") == ident)
        if got is None:
            return {"error": {"type": "TimedOut", "message": self.lost}}
        return got.get("reply")

    def answer(self, name: str) -> answer.Answer:
        def runner(op, args, axes, limit, helpers=(), allowed=()):
            return answer.reply_value(self.request(name, op, args, axes, limit, helpers, allowed))

        return answer.Answer(name, runner)

    def close(self) -> list[str]:
        if self.closed:
            return self.watchdog.events
        self.closed = True
        try:
            self.proc.stdin.write(b'{"op": "bye"}\n')
            self.proc.stdin.close()
        except (OSError, ValueError):
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
        sandbox.kill_tree(self.proc)
        self.watchdog.stop()
        self.log.close()
        return self.watchdog.events

    def log_tail(self) -> str:
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        lines = [line for line in text.splitlines() if line.strip()]
        return short(lines[-1], 200) if lines else ""


def _cells_report(message: dict) -> tuple[list[dict], list[str]]:
    """The worker's account of the cells, kept only as far as it is well formed (it is shown to
    the student as what their cells did; no point depends on it)."""
    errors, notes = [], []
    for e in message.get("cell_errors") or []:
        if isinstance(e, dict) and isinstance(e.get("cell"), int) and isinstance(e.get("error"), str):
            errors.append({"cell": e["cell"], "error": short(e["error"])})
    for n in message.get("events") or []:
        if isinstance(n, str):
            notes.append(short(n))
    return errors[:50], notes[:20]


def _run(data: bytes, exercise: str, options: Options):
    """``(questions, cell_errors, kernel_events, notes)`` for one notebook; :class:`GraderFailure`
    when the sandbox or kernel did not come up."""
    scratch = Path(tempfile.mkdtemp(prefix="raytrace-grade-"))
    try:
        notebook = scratch / "submission.ipynb"
        notebook.write_bytes(data)
        notebook.chmod(0o644)
        session = Session(notebook, scratch, options)
        try:
            hello = session.receive(STARTUP_SECONDS, lambda m: m.get("event") == "kernel")
            if hello is None:
                raise GraderFailure("the sandbox or its kernel did not start", session.log_tail())
            cells = [c for c in json.loads(data).get("cells", []) if c.get("cell_type") == "code"]
            budget = (len(cells) + 3) * (options.timeout * WALL_FACTOR + 10) + 120
            report = session.receive(budget, lambda m: m.get("event") == "cells")
            cell_errors, kernel_events = _cells_report(report or {})
            notes = []
            if report is None:
                notes.append(f"the notebook never finished running its cells: {session.lost}")
            questions = []
            for q in exercise_questions(exercise):
                result = run_question(q, session.answer(q.name), seconds_per_check=None,
                                      seed=secrets.randbelow(2**31))  # fmt: skip
                questions.append(result.to_dict())
            if session.lost and report is not None:
                notes.append(session.lost)
        finally:
            notes_from_watchdog = session.close()
        return questions, cell_errors, kernel_events, notes + notes_from_watchdog
    finally:
        _remove(scratch)


def _remove(path: Path) -> None:
    """Delete a scratch folder however deep the notebook nested folders in it."""
    if sys.platform.startswith(("linux", "darwin")):
        subprocess.run(["rm", "-rf", "--", str(path)], check=False, capture_output=True)
    else:
        shutil.rmtree(path, ignore_errors=True)


def grade_one(entry: submissions.Entry, student: str, options: Options) -> Submission:
    """One submission, start to end; never raises for anything the submission does."""
    t0 = time.perf_counter()
    base = {"name": entry.name, "student": student, "path": str(entry.path)}
    try:
        data = submissions.read(entry.path)
        nb = submissions.parse(data)
    except submissions.Refused as err:
        return Submission(**base, exercise=options.exercise, status="refused", score=0,
                          max_score=_max(options.exercise), questions=[],
                          notes=[f"not graded: {err}"])  # fmt: skip
    exercise, notes = submissions.exercise_of(nb, entry, options.exercise)
    written = written_answers(nb)
    if exercise is None:
        return Submission(**base, exercise=None, status="error", score=0, max_score=0,
                          questions=[], answers=written, sha256=submissions.digest(data),
                          notes=["not graded: cannot tell which exercise this is; pass --exercise"])  # fmt: skip
    failures = []
    for _ in range(TRIES):
        try:
            questions, cell_errors, kernel_events, run_notes = _run(data, exercise, options)
            break
        except GraderFailure as err:
            failures.append(str(err))
            log = err.log
    else:
        return Submission(**base, exercise=exercise, status="error", score=0,
                          max_score=_max(exercise), questions=[], answers=written,
                          sha256=submissions.digest(data),
                          notes=[f"not graded: {failures[-1]} (tried {TRIES} times)"],
                          seconds=round(time.perf_counter() - t0, 2), log=log)  # fmt: skip
    if failures:
        notes.append(f"graded on try {len(failures) + 1}: {failures[0]}")
    return Submission(
        **base, exercise=exercise, status="graded",
        score=sum(q["points"] for q in questions), max_score=_max(exercise),
        questions=questions, cell_errors=cell_errors, kernel_events=kernel_events,
        notes=notes + run_notes, answers=written,
        seconds=round(time.perf_counter() - t0, 2), sha256=submissions.digest(data),
    )  # fmt: skip


def _max(exercise: str | None) -> int:
    return sum(q.max_points for q in exercise_questions(exercise)) if exercise else 0


def grade_all(
    entries: list[submissions.Entry],
    options: Options,
    *,
    students: list[str] | None = None,
    jobs: int = 2,
    done: dict[str, Submission] | None = None,
    on_result: Callable[[int, int, Submission], None] | None = None,
) -> list[Submission]:
    """Grade every submission, ``jobs`` at a time, in the order given. ``done`` maps a content
    key (see :func:`resume_key`) to a result already graded, which is kept instead of regrading.
    ``on_result`` is called (in one thread at a time) as each one finishes."""
    students = students or [submissions.student_of(e, None) for e in entries]
    results: dict[int, Submission] = {}
    lock = threading.Lock()

    def work(n: int) -> None:
        entry, student = entries[n], students[n]
        previous = _previous(entry, options, done)
        sub = previous or grade_one(entry, student, options)
        sub.name, sub.student, sub.path = entry.name, student, str(entry.path)
        with lock:
            results[n] = sub
            if on_result:
                on_result(len(results), len(entries), sub)

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        for future in [pool.submit(work, n) for n in range(len(entries))]:
            future.result()
    return [results[n] for n in range(len(entries))]


def resume_key(sha256: str, exercise: str | None) -> str:
    return f"{sha256}:{exercise}"


def _previous(entry, options, done) -> Submission | None:
    if not done:
        return None
    try:
        data = submissions.read(entry.path)
        exercise, _ = submissions.exercise_of(submissions.parse(data), entry, options.exercise)
    except submissions.Refused:
        return None
    sub = done.get(resume_key(submissions.digest(data), exercise))
    return sub if sub is not None and sub.status == "graded" else None
