"""Graded exercises: the check cells of the notebooks and the instructor's batch grader.

In a notebook, after the cell that defines ``camera_basis``::

    from raytrace.grading import check
    check("camera_basis", camera_basis)

prints every check, passed or failed, the points, and a hint when the answer behaves like a known
mistake. ``raytrace grade`` runs the same checks (``run_question``) on a whole folder of
submissions, so a student's notebook and the instructor's table show the same score; there the
student's functions run in a sandboxed kernel and every check is computed by the grader.
"""

from __future__ import annotations

import os
from typing import Any

from . import registry
from .core import Check, Failure, Mistake, Question, QuestionResult, run_question
from .registry import EXERCISES, QUESTIONS, exercise, question

GRADING_ENV = "RAYTRACE_GRADING"  # set by the grader's kernels: no pictures, only scores
SECONDS_ENV = "RAYTRACE_CHECK_SECONDS"


def grading() -> bool:
    """True inside the batch grader's kernel."""
    return os.environ.get(GRADING_ENV) == "1"


def _seconds() -> float:
    return float(os.environ.get(SECONDS_ENV, "60"))


def _found(lookup, name: str):
    """``lookup(name)``; for a name no exercise registers yet, after looking for the course's
    exercise folder (``registry.discover``: ``RAYTRACE_EXERCISES``, the notebook's folder and
    those above it)."""
    try:
        return lookup(name)
    except KeyError:
        registry.discover()
    try:
        return lookup(name)
    except KeyError as err:
        raise KeyError(f"{err.args[0]}. A course's own exercise is found from its folder (the one "
                       f"holding checks/): open the notebook there, or name the folder in "
                       f"{registry.EXERCISES_ENV}") from None  # fmt: skip


def check(name: str, answer: Any) -> None:
    """Run question ``name``'s checks on ``answer`` and print the feedback (the check cell).
    Prints rather than returns, so the feedback shows wherever the call sits in its cell."""
    if grading():  # the grader scores the whole notebook once, at its end
        return
    print(run_question(_found(question, name), answer, seconds_per_check=_seconds()).feedback())


def run_exercise(exercise_name: str, namespace: dict) -> list[QuestionResult]:
    """Every question of an exercise, scored on the functions of a notebook's namespace."""
    return [
        run_question(q, namespace.get(q.name), seconds_per_check=_seconds())
        for q in _found(exercise, exercise_name)
    ]


def score(exercise_name: str, namespace: dict) -> None:
    """Print the exercise's score so far (every question, as the grader will count it)."""
    if grading():
        return
    results = run_exercise(exercise_name, namespace)
    total, best = sum(r.points for r in results), sum(r.max_points for r in results)
    for r in results:
        print(f"  {r.points:>2} / {r.max_points:<2}  {r.title} ({r.question})")
    print(f"Total: {total} / {best} points")


__all__ = [
    "EXERCISES",
    "QUESTIONS",
    "Check",
    "Failure",
    "Mistake",
    "Question",
    "QuestionResult",
    "check",
    "exercise",
    "grading",
    "question",
    "run_exercise",
    "run_question",
    "score",
]
