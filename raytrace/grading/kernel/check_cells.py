"""``raytrace.grading`` as the student's kernel sees it while the grader runs the notebook.

The grader's view of the library puts this file in place of the grading package: the check
cells (``check``, ``score``) print nothing and decide nothing, because the grader scores every
question itself, in its own process, after the cells have run. No check and no reference is
here to be called, patched or read.
"""

from __future__ import annotations

GRADING_ENV = "RAYTRACE_GRADING"


def grading() -> bool:
    """True: this is the grader's copy of the notebook."""
    return True


def check(name, answer) -> None:
    """The check cell: the grader runs the checks itself, after every cell has run."""


def score(exercise_name, namespace) -> None:
    """The score cell: the grader computes the score itself."""
