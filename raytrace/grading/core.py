"""The grading model: a question is a list of checks, each worth points, plus known mistakes.

A :class:`Check` runs the student's function on chosen inputs and raises :class:`Failure` (or any
exception) when the answer is wrong. Each check measures one property, so one slip fails the
checks of what it broke and no more: a check that cannot measure its property because another
check found something it needs broken raises :class:`NotJudged` and is not charged, and a check
may ask whether an earlier one passed (:func:`passed`; a hidden check judges on fresh inputs
only the properties the visible checks found right, :func:`found_right`). A :class:`Mistake` recognises one named wrong answer by its
behaviour (what the function returns, never how its code reads) and carries the hint to show.
``run_question`` is the one place a score is computed: the check cell in the notebook and the
batch grader both call it, so they always agree. A check never holds the student's function, only
an :class:`~.answer.Answer` that returns plain values: in the grader, the function runs in the
student's sandboxed kernel and every comparison happens in the grader's own process.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import secrets
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

from .answer import Answer, DelegatedAnswer, Missing, StudentError, TimedOut, local

MESSAGE_LIMIT = 300  # characters of an error message shown to a student


class Failure(AssertionError):
    """A check failed; the message says what was expected and what came back."""


class NotJudged(Failure):
    """The check cannot measure its property: something it needs is broken, and another check of
    the question says so. It is not charged (its points are kept) when another check failed;
    raised while every other check passes, it is charged like any failure."""


class TimeLimit(Exception):
    """A check ran longer than its time limit."""


@dataclasses.dataclass(frozen=True)
class Check:
    """One graded test: ``run(answer)`` returns normally when it passes."""

    name: str
    points: int
    run: Callable[[Any], None]
    # Hidden checks are scored on inputs drawn fresh for every run and never named; when one
    # fails, the student reads what their function did on that run's input (its message).
    hidden: bool = False


@dataclasses.dataclass(frozen=True)
class Mistake:
    """A known wrong answer: ``matches(answer)`` is True when the answer behaves like it."""

    name: str
    hint: str
    matches: Callable[[Any], bool]


@dataclasses.dataclass(frozen=True)
class Question:
    """What the student writes (``name``: a function in the notebook) and how it is graded."""

    exercise: str
    name: str
    title: str
    checks: tuple[Check, ...]
    mistakes: tuple[Mistake, ...] = ()
    # The exercise's own correct version of the function (stands in for it where a later
    # question's function calls it), and the earlier questions' functions this one calls.
    reference: Callable | None = None
    helpers: tuple[str, ...] = ()
    # The library's own answers to this question ("raytrace.camera.camera_basis"): while the
    # grader runs the exercise they are held back (the student's kernel sees stand-ins that
    # raise; see ``registry.held_back``), and in a student's own check cell they are tripwires.
    holds_back: tuple[str, ...] = ()
    # Library modules or functions this question's function may call although the grader's
    # view would hold them back (they are kept whole for its exercise).
    allowed: tuple[str, ...] = ()

    @property
    def max_points(self) -> int:
        return sum(c.points for c in self.checks)


@dataclasses.dataclass(frozen=True)
class CheckResult:
    name: str
    points: int
    max_points: int
    message: str = ""
    hidden: bool = False
    judged: bool = True  # False: the check could not measure its property and was not charged

    @property
    def passed(self) -> bool:
        return self.points == self.max_points


@dataclasses.dataclass(frozen=True)
class QuestionResult:
    exercise: str
    question: str
    title: str
    checks: tuple[CheckResult, ...]
    hints: tuple[str, ...] = ()
    mistakes: tuple[str, ...] = ()  # the names of the recognised mistakes
    note: str = ""  # e.g. "camera_basis is not defined"

    @property
    def points(self) -> int:
        return sum(c.points for c in self.checks)

    @property
    def max_points(self) -> int:
        return sum(c.max_points for c in self.checks)

    def to_dict(self) -> dict:
        """What the grader's JSON holds: public checks in full, hidden ones as a count and, for
        those that failed, what the function did (``symptoms``; the inputs are new every run,
        so saying what went wrong on one gives nothing away)."""
        hidden = [c for c in self.checks if c.hidden]
        symptoms = list(dict.fromkeys(c.message for c in hidden if not c.passed and c.message))
        judged = [c for c in hidden if c.judged]
        return {
            "question": self.question,
            "title": self.title,
            "points": self.points,
            "max_points": self.max_points,
            "hints": list(self.hints),
            "mistakes": list(self.mistakes),
            "note": self.note,
            "checks": [
                {
                    "name": c.name,
                    "points": c.points,
                    "max_points": c.max_points,
                    "message": c.message,
                    "judged": c.judged,
                }
                for c in self.checks
                if not c.hidden
            ],
            "hidden_checks": {
                "passed": sum(c.passed for c in judged),
                "not_judged": len(hidden) - len(judged),
                "total": len(hidden),
                "points": sum(c.points for c in hidden),
                "max_points": sum(c.max_points for c in hidden),
                "symptoms": symptoms[:3],
            },
        }

    def feedback(self) -> str:
        """The text a student reads under the check cell."""
        return feedback(self.to_dict())

    def __str__(self) -> str:
        return self.feedback()


def feedback(result: dict, *, hidden: bool = True) -> str:
    """The feedback text of one question from its :meth:`QuestionResult.to_dict` (the check cell
    and the grader's per-student files both print this). ``hidden=False`` leaves the hidden
    checks out altogether (Gradescope shows them only once grades are published)."""
    points, best = result["points"], result["max_points"]
    if not hidden:  # what the visible checks alone scored
        points = sum(c["points"] for c in result["checks"])
        best = sum(c["max_points"] for c in result["checks"])
    lines = [f"{result['title']} ({result['question']}): {points} / {best} points"]
    if result["note"]:
        lines.append(f"  {result['note']}")
    for c in result["checks"]:
        passed = c["points"] == c["max_points"]
        if not c.get("judged", True):  # not charged: another check says what it waited for
            lines.append(f"  [ -- ] {c['name']} ({c['points']}/{c['max_points']})")
            lines.append(f"         {c['message']}")
            continue
        lines.append(
            f"  [{'PASS' if passed else 'FAIL'}] {c['name']} ({c['points']}/{c['max_points']})"
        )
        if c["message"] and not passed:
            lines.append(f"         {c['message']}")
    checks = result["hidden_checks"]
    if checks["total"] and hidden:
        waiting = checks.get("not_judged", 0)
        judged = checks["total"] - waiting
        ok = checks["passed"] == judged
        lines.append(
            f"  [{'PASS' if ok else 'FAIL'}] hidden checks: {checks['passed']} of "
            f"{checks['total']} passed" + (f", {waiting} not judged" if waiting else "")
            + f" ({checks['points']}/{checks['max_points']})"
        )
        lines += [f"         {line}" for line in hidden_symptoms(checks)]
    if hidden or points < best:  # a hint a hidden check alone set off waits for publishing
        lines += [f"  Hint: {hint}" for hint in result["hints"]]
    if points == best:
        lines.append("  All checks pass." if hidden else "  All visible checks pass.")
    return "\n".join(lines)


def hidden_symptoms(hidden: dict) -> list[str]:
    """What the failed hidden checks of ``to_dict()["hidden_checks"]`` saw, a line each."""
    return [f"on an input of this run: {symptom}" for symptom in hidden.get("symptoms", ())]


def short(message: str, limit: int = MESSAGE_LIMIT) -> str:
    """One line of at most ``limit`` characters: a student's huge repr never floods feedback."""
    message = " ".join(str(message).split())
    return message if len(message) <= limit else message[: limit - 3] + "..."


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`TimeLimit` in the block after ``seconds`` (main thread, POSIX only;
    elsewhere the grader's per-cell limit still applies)."""
    usable = (
        seconds
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def on_alarm(signum, frame):
        raise TimeLimit(f"gave up after {seconds:g} s: does the function loop forever?")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


_memo: contextvars.ContextVar[dict | None] = contextvars.ContextVar("memo", default=None)
# The verdicts of the checks run so far in this question run: {check's run function: passed}.
_verdicts: contextvars.ContextVar[dict | None] = contextvars.ContextVar("verdicts", default=None)
_seed: contextvars.ContextVar[int] = contextvars.ContextVar("seed", default=0)


def memo(key: tuple, compute: Callable[[], Any]) -> Any:
    """``compute()`` once per question run: several checks read the same batch of rays. Each run
    has its own memo (also when the grader scores several submissions at once, in threads)."""
    store = _memo.get()
    if store is None:
        return compute()
    if key not in store:
        store[key] = compute()
    return store[key]


def passed(check_run: Callable) -> bool:
    """Whether the check whose ``run`` is ``check_run`` passed earlier in this question run
    (True outside a run, or when it has not run: nothing says it failed). A check that
    depends on another's property asks this and raises :class:`NotJudged` when it failed."""
    verdicts = _verdicts.get()
    return True if verdicts is None else verdicts.get(check_run, True)


def found_right(*checks: Callable | bool) -> tuple[bool, ...]:
    """For a hidden check: which of these visible checks (their ``run``, or a verdict already
    combined from several) passed, the properties it judges again on fresh inputs (one that
    failed is not charged twice). When none passed there is nothing right to hold on to, and
    it judges them all."""
    verdicts = tuple(c if isinstance(c, bool) else passed(c) for c in checks)
    return verdicts if any(verdicts) else (True,) * len(checks)


def needs(check_run: Callable, what: str) -> None:
    """Raise :class:`NotJudged` ("not judged: it needs WHAT") unless ``check_run`` passed."""
    if not passed(check_run):
        raise NotJudged(f"not judged: it needs {what}")


def run_seed() -> int:
    """This run's seed for the hidden checks' inputs: fresh for every run of the grader, so no
    table of answers read out of the installed package can match them."""
    return _seed.get()


def _error_message(err: BaseException) -> str:
    if isinstance(err, Failure):
        return short(str(err))
    if isinstance(err, TimeLimit):
        return short(str(err))
    if isinstance(err, TimedOut):
        return "gave up: the function did not return in time (does it loop forever?)"
    if isinstance(err, StudentError):
        if err.type_name == "KeyReuseError":
            return (
                "a PRNG key was consumed twice (jax_debug_key_reuse caught it): split the key, "
                "one for each random draw"
            )
        if err.type_name == "NotImplementedError":
            return "not implemented yet (the function still raises NotImplementedError)"
        if err.type_name == "SystemExit":
            return short(f"{err.message}: a function must return its answer, not stop Python")
        return short(f"{err.type_name}: {err.message}" if err.message else err.type_name)
    return short(f"{type(err).__name__}: {err}")


def run_question(
    question: Question,
    answer: Any,
    *,
    seconds_per_check: float | None = 60.0,
    seed: int | None = None,
) -> QuestionResult:
    """Score ``answer`` on ``question``: an :class:`~.answer.Answer` (the grader's remote one), or
    the student's function itself (run here, as the notebook's check cell does), or None when it
    is missing. ``seed`` picks the hidden checks' inputs (default: fresh each run).

    Key reuse is judged by behaviour (samples that repeat), so the checks run with JAX's
    ``jax_debug_key_reuse`` off: the score is the same whatever the notebook configured.
    """
    import jax

    if seed is None:
        seed = secrets.randbelow(2**31)
    if answer is None or (not callable(answer)):
        return _not_run(question, _missing_note(question, answer))
    if not isinstance(answer, Answer):
        answer = local(answer, question.name, question.exercise)
    answer = answer.with_helpers(question.helpers, question.allowed)
    memo_token, seed_token, verdicts_token = _memo.set({}), _seed.set(seed), _verdicts.set({})
    try:
        with jax.debug_key_reuse(False):
            return _run_question(question, answer, seconds_per_check)
    finally:
        _memo.reset(memo_token)
        _seed.reset(seed_token)
        _verdicts.reset(verdicts_token)


def _missing_note(question: Question, answer: Any) -> str:
    if answer is None:
        return f"{question.name} is not defined: run the cell that defines it"
    return f"{question.name} should be a function, got {short(type(answer).__name__, 80)}"


def _not_run(question: Question, note: str, message: str = "not run") -> QuestionResult:
    checks = tuple(CheckResult(c.name, 0, c.points, message, c.hidden) for c in question.checks)
    return QuestionResult(question.exercise, question.name, question.title, checks, note=note)


def _run_question(question: Question, answer: Answer, seconds_per_check: float | None):
    results = []
    timed_out = False
    verdicts = _verdicts.get()
    for check in question.checks:
        if timed_out:  # a function that hung once is not waited for again
            message = "not run: the function did not return in an earlier check"
            results.append(CheckResult(check.name, 0, check.points, message, check.hidden))
            continue
        try:
            with time_limit(seconds_per_check):
                check.run(answer)
        except Missing as err:
            return _not_run(question, short(str(err)))
        except DelegatedAnswer as err:
            note = (
                f"0 points: {question.name} hands its work to the library's own {err.where}. "
                "The exercise is to write that step yourself."
            )
            return _not_run(question, short(note), "not scored: the library's answer was used")
        except NotJudged as err:
            results.append(
                CheckResult(check.name, 0, check.points, short(str(err)), check.hidden, False)
            )
        except Exception as err:  # noqa: BLE001 - any failure of student code is a failed check
            timed_out = isinstance(err, (TimeLimit, TimedOut))
            results.append(
                CheckResult(check.name, 0, check.points, _error_message(err), check.hidden)
            )
        else:
            results.append(CheckResult(check.name, check.points, check.points, "", check.hidden))
        verdicts[check.run] = results[-1].judged and results[-1].passed
    unwritten = all(r.message.startswith(("not implemented", "not judged")) for r in results)
    results = _settle_not_judged(results)

    hints, names = [], []
    if any(not r.passed for r in results) and not timed_out:
        for mistake in question.mistakes:
            try:
                with time_limit(seconds_per_check):
                    matched = bool(mistake.matches(answer))
            except Exception:  # noqa: BLE001 - a mistake that cannot be tested did not match
                matched = False
            if matched:
                hints.append(mistake.hint)
                names.append(mistake.name)
    note = ""
    if unwritten:
        note = f"{question.name} is not written yet: replace `raise NotImplementedError()`"
    elif question.helpers and not timed_out:
        note = _own_helpers_note(question, answer, results, seconds_per_check)
    return QuestionResult(
        question.exercise, question.name, question.title, tuple(results), tuple(hints),
        tuple(names), note,
    )  # fmt: skip


def _settle_not_judged(results: list[CheckResult]) -> list[CheckResult]:
    """A check that could not judge keeps its points when another check failed (that one says
    what is broken) and the function did pass some check (one that fails or raises everywhere
    earns nothing it was not judged on); otherwise it is charged like any failure."""
    if not any(not r.judged for r in results):
        return results
    judged = [r for r in results if r.judged]
    keep = any(not r.passed for r in judged) and any(r.passed for r in judged)
    return [
        r if r.judged else dataclasses.replace(r, points=r.max_points) if keep
        else dataclasses.replace(r, judged=True)
        for r in results
    ]  # fmt: skip


def _own_helpers_note(question: Question, answer: Answer, results, seconds: float | None) -> str:
    """The question was graded with correct versions of its helpers; say whether the student's
    own helpers would have changed that (the first public check that would then fail). The
    score stands: a helper's mistake is charged to the helper's own question."""
    own = answer.own_helpers()
    helpers = " and ".join(question.helpers)
    for check, result in zip(question.checks, results):
        if check.hidden or not result.passed:
            continue
        try:
            with time_limit(seconds):
                check.run(own)
        except NotJudged:
            continue  # what it needs broke: the check that broke says so first
        except (Missing, DelegatedAnswer, TimeLimit, TimedOut):
            return ""  # the helper's own question says so
        except Exception as err:  # noqa: BLE001 - the student's helper failed this check
            return short(
                f"{question.name} was checked with a correct {helpers}. With your own {helpers} "
                f"it would fail '{check.name}': {_error_message(err)}"
            )
    return ""
