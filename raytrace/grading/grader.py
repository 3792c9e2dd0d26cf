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

import copy
import dataclasses
import json
import queue
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from . import answer, sandbox, sanitize, submissions, view
from .core import run_question, short
from .kernel import plain
from .kernel.limits import Limits
from .kernel.worker import GRACE_SECONDS, REPLY_LIMIT, WALL_FACTOR
from .notebooks import written_answers
from .registry import ANSWERS
from .registry import exercise as exercise_questions

TRIES = 3  # a submission whose sandbox or kernel fails to start is tried this many times
STARTUP_SECONDS = 180.0  # for the sandbox and kernel to come up, before any student code runs


class GraderFailure(Exception):
    """Something on the grader's side failed before the student's code ran: try again."""

    def __init__(self, reason: str, log: str = ""):
        super().__init__(reason)
        self.log = log  # the worker's last log line: for the instructor's JSON, not the feedback


@dataclasses.dataclass
class Options:
    exercise: str | None = None
    timeout: float = 60.0  # per cell and per call
    limits: Limits = dataclasses.field(default_factory=Limits)
    sandbox: str | None = "bwrap"  # "bwrap", "unshare", "uid", or None (--no-sandbox)
    submission_seconds: float = 900.0  # the most one submission may take, all in
    worker: list[str] | None = None  # the worker's command (tests swap in a hostile one)

    def __post_init__(self):
        if self.exercise is not None:  # "01" or "1" names exercise 01 by its full name
            self.exercise = exercise_questions(self.exercise)[0].exercise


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
    marks: dict[str, dict] = dataclasses.field(default_factory=dict)  # written answers' marks

    @property
    def earned(self) -> bool:
        """True when the score is the student's to have: graded, or refused (nothing gradable
        was handed in). A grader failure has no score at all."""
        return self.status in ("graded", "refused")

    @property
    def total(self) -> float:
        """The checks' points and the written answers' marks."""
        return self.score + sum(m["points"] for m in self.marks.values())

    @property
    def total_max(self) -> float:
        return self.max_score + sum(m["max_points"] for m in self.marks.values())

    def to_dict(self) -> dict:
        """Everything but the absolute path: reports name a submission relative to its folder."""
        data = dataclasses.asdict(self)
        del data["path"]
        return data

    @classmethod
    def from_dict(cls, data: dict) -> Submission:
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in fields})

    def cleaned(self) -> Submission:
        """The same result with every string made harmless to a report's reader
        (``sanitize.py``): a file name, a message or an answer the student wrote included."""
        return Submission(**sanitize.cleaned(dataclasses.asdict(self), lines_in=("answers",)))


# --- the grader's side of the conversation --------------------------------------------------------

LINE_LIMIT = REPLY_LIMIT + 2**20  # the longest line a worker may send: a reply, and its envelope
CHANNEL_LIMIT = 128 * 2**20  # all a submission's worker may send, together
QUEUED = 8  # lines read ahead of the grader: a worker that floods waits on its full pipe


class Session:
    """One submission's sandboxed worker: start it, read its lines, ask it to run functions.

    What the worker sends is read within a byte budget, checked before it is decoded: a line
    longer than a reply can be, more bytes than a submission can honestly send, anything that
    is not one JSON object a line, or a message that is not the one awaited tears the channel,
    and the submission ends at once with a note (only code inside the sandbox can write
    there). The grader holds at most ``QUEUED`` lines at a time, whatever the kernel writes.
    """

    def __init__(self, box: sandbox.Sandbox, options: Options):
        self.options, self.box = options, box
        self.deadline = time.monotonic() + options.submission_seconds
        self.log_path = box.scratch / "worker.log"
        self.log = open(self.log_path, "wb")  # noqa: SIM115 - open for the sandbox's life
        # The channel is a socket pair: nothing inside the sandbox can open it through /proc.
        self.link, theirs = socket.socketpair()
        argv = [*box.worker_argv(options.timeout, options.worker), "--channel-fd", str(theirs.fileno())]
        try:
            self.proc = box.popen(argv, stdin=subprocess.DEVNULL, stdout=self.log, stderr=self.log,
                                  pass_fds=(theirs.fileno(),))  # fmt: skip
        finally:
            theirs.close()
        self.inbox, self.outbox = self.link.makefile("rb"), self.link.makefile("wb")
        self.watchdog = sandbox.Watchdog(self.proc, box)
        self.watchdog.start()
        self.lines: queue.Queue = queue.Queue(maxsize=QUEUED)
        self.ended = threading.Event()
        self.received = 0  # bytes read from the worker
        self.next_id = 0
        self.lost: str | None = None  # why the worker stopped answering
        self.closed = False
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        try:
            while not self.closed:
                line = self.inbox.readline(LINE_LIMIT + 1)
                if not line:
                    break
                self.received += len(line)
                if len(line) > LINE_LIMIT or not line.endswith(b"\n"):
                    self._tear(f"a line of over {LINE_LIMIT >> 20} MB")
                    break
                if self.received > CHANNEL_LIMIT:
                    self._tear(f"over {CHANNEL_LIMIT >> 20} MB in all")
                    break
                try:
                    message = json.loads(line)
                except (ValueError, RecursionError):
                    message = None
                if not isinstance(message, dict):
                    self._tear("a line that is not the worker's")
                    break
                while not self.closed:
                    try:
                        self.lines.put(("line", message), timeout=0.5)
                        break
                    except queue.Full:
                        continue
        except (OSError, ValueError):
            pass
        finally:
            self.ended.set()

    def _tear(self, what: str) -> None:
        self.lost = self.lost or (
            f"the notebook's kernel wrote into the grader's channel ({what}): the submission "
            "was stopped there"
        )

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
                _, message = self.lines.get(timeout=min(left, 0.25))
            except queue.Empty:
                if self.ended.is_set() and self.lines.empty():
                    self.lost = self.lost or "the notebook's kernel stopped answering"
                    return None
                continue
            if want(message):
                return message
            # The worker sends exactly what is asked for, one message at a time: anything else
            # was written by the code it runs.
            self._tear("a message the worker never sends")
            return None

    def _send(self, message: dict) -> bool:
        try:
            self.outbox.write((json.dumps(message) + "\n").encode())
            self.outbox.flush()
            return True
        except (OSError, ValueError):
            self.lost = self.lost or "the notebook's kernel stopped answering"
            return False

    def request(self, name: str, op: str, args: tuple, axes, limit: int, helpers=(),
                allowed=()) -> dict:  # fmt: skip
        if self.lost:
            return {"error": {"type": "TimedOut", "message": self.lost}}
        self.next_id += 1
        ident = self.next_id
        seconds = self.options.timeout
        message = {"id": ident, "op": op, "name": name, "args": plain.encode(args),
                   "axes": axes, "limit": limit, "seconds": seconds,
                   "helpers": list(helpers)}  # fmt: skip
        if not self._send(message):
            return {"error": {"type": "TimedOut", "message": self.lost}}
        got = self.receive(seconds * WALL_FACTOR + 30, lambda m: m.get("id") == ident)
        if got is None:
            return {"error": {"type": "TimedOut", "message": self.lost}}
        return got.get("reply")

    def install(self, spec: dict) -> bool:
        """Send a helper (a correct version of a question already scored) into the kernel."""
        if self.lost:
            return False
        self.next_id += 1
        ident = self.next_id
        if not self._send({"id": ident, "op": "helper", **spec}):
            return False
        got = self.receive(60 * WALL_FACTOR + 30, lambda m: m.get("id") == ident)
        return got is not None and got.get("reply") == {"value": {"py": None}}

    def answer(self, name: str) -> answer.Answer:
        def runner(op, args, axes, limit, helpers=(), allowed=()):
            return answer.reply_value(self.request(name, op, args, axes, limit, helpers, allowed))

        return answer.Answer(name, runner)

    def close(self) -> list[str]:
        if self.closed:
            return self.watchdog.events
        self._send({"op": "bye"})
        for end in (self.outbox, self.link):
            try:
                end.close()
            except OSError:
                pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
        self.closed = True
        self.box.kill(self.proc)
        self.watchdog.stop()
        self.reader.join(timeout=5)
        for end in (self.inbox, self.log):
            try:
                end.close()
            except OSError:
                pass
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


def _run(notebook: bytes, cells: int, exercise: str, options: Options, slot: int = 0):
    """``(questions, cell_errors, kernel_events, notes)`` for one clean notebook of ``cells``
    code cells; :class:`GraderFailure` when the sandbox or kernel did not come up."""
    scratch = Path(tempfile.mkdtemp(prefix="raytrace-grade-"))
    try:
        path = scratch / "submission.ipynb"
        path.write_bytes(notebook)
        path.chmod(0o644)
        box = sandbox.Sandbox(options.sandbox, view.build(exercise), path, scratch,
                              options.limits, slot)  # fmt: skip
        session = Session(box, options)
        try:
            hello = session.receive(STARTUP_SECONDS, lambda m: m.get("event") == "kernel")
            if hello is None:
                raise GraderFailure("the sandbox or its kernel did not start", session.log_tail())
            budget = (cells + 3) * (options.timeout * WALL_FACTOR + GRACE_SECONDS + 10) + 120
            report = session.receive(budget, lambda m: m.get("event") == "cells")
            cell_errors, kernel_events = _cells_report(report or {})
            notes = []
            if report is None:
                notes.append(f"the notebook never finished running its cells: {session.lost}")
            questions, needed = [], {h for q in exercise_questions(exercise) for h in q.helpers}
            installed: set[str] = set()
            for q in exercise_questions(exercise):
                question = q
                missing = [h for h in q.helpers if h not in installed]
                if missing and not session.lost:
                    question = dataclasses.replace(q, helpers=())
                    notes.append(f"{q.name} was graded with your own {' and '.join(missing)}: "
                                 "the grader could not put in the correct one")  # fmt: skip
                result = run_question(question, session.answer(q.name), seconds_per_check=None,
                                      seed=secrets.randbelow(2**31))  # fmt: skip
                questions.append(result.to_dict())
                # Only now, with this question scored for good, may its correct version enter
                # the kernel, for the later questions that call it.
                if q.name in needed and session.install(answer.helper_spec(q.name)):
                    installed.add(q.name)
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


def grade_one(entry: submissions.Entry, student: str, options: Options, slot: int = 0) -> Submission:
    """One submission, start to end; never raises. What the submission does costs it the points
    of what it broke; a failure of the grader's own (a sandbox that does not start, a bug) is
    status ``error``, never a zero."""
    t0 = time.perf_counter()
    base = {"name": entry.name, "student": student, "path": str(entry.path)}
    try:
        return _grade_one(entry, options, slot, t0, base).cleaned()
    except Exception as err:  # noqa: BLE001 - the grader's own failure: reported, not a zero
        reason = f"the grader failed ({type(err).__name__}: {short(str(err), 200)})"
        return Submission(**base, exercise=options.exercise, status="error", score=0,
                          max_score=_max(options.exercise), questions=[],
                          notes=[f"not graded: {reason}"],
                          seconds=round(time.perf_counter() - t0, 2)).cleaned()  # fmt: skip


def _grade_one(entry, options: Options, slot: int, t0: float, base: dict) -> Submission:
    try:
        data = submissions.read(entry.path)
        nb = submissions.parse(data)
    except submissions.Refused as err:
        return Submission(**base, exercise=options.exercise, status="refused", score=0,
                          max_score=_max(options.exercise), questions=[],
                          notes=[f"not graded: {err}"])  # fmt: skip
    except submissions.GraderError as err:
        return Submission(**base, exercise=options.exercise, status="error", score=0,
                          max_score=_max(options.exercise), questions=[],
                          notes=[f"not graded: {err}"])  # fmt: skip
    exercise, notes = submissions.exercise_of(nb, entry, options.exercise)
    if exercise is None:
        return Submission(**base, exercise=None, status="error", score=0, max_score=0,
                          questions=[], sha256=submissions.digest(data),
                          notes=["not graded: cannot tell which exercise this is; pass --exercise"])  # fmt: skip
    written = written_answers(nb.answer_cells, ANSWERS.get(exercise, ()))
    failures, log = [], ""
    for _ in range(TRIES):
        try:
            questions, cell_errors, kernel_events, run_notes = _run(
                nb.clean(), len(nb.code), exercise, options, slot)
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
    on_result: Callable[[int, int, int, Submission], None] | None = None,
) -> list[Submission]:
    """Grade every submission, ``jobs`` at a time, in the order given. ``done`` maps a content
    key (see :func:`resume_key`) to a result already graded, which is kept instead of regrading.
    ``on_result(index, done, total, sub)`` is called (in one thread at a time) as each one
    finishes."""
    students = students or [submissions.student_of(e, None) for e in entries]
    results: dict[int, Submission] = {}
    lock = threading.Lock()
    slots: queue.Queue = queue.Queue()
    for slot in range(max(1, jobs)):
        slots.put(slot)

    def work(n: int) -> None:
        entry, student = entries[n], students[n]
        previous = _previous(entry, options, done)
        slot = slots.get()  # each job its own slot (in uid mode: its own user)
        try:
            sub = previous or grade_one(entry, student, options, slot)
        finally:
            slots.put(slot)
        sub.name, sub.student, sub.path = entry.name, student, str(entry.path)
        with lock:
            results[n] = sub
            if on_result:
                on_result(n, len(results), len(entries), sub)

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
    except (submissions.Refused, submissions.GraderError):
        return None
    sub = done.get(resume_key(submissions.digest(data), exercise))
    if sub is None or sub.status != "graded":
        return None
    # A copy: two students may hand in the same bytes, and each gets a result of their own.
    return Submission.from_dict(copy.deepcopy(sub.to_dict()))
