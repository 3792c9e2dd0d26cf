"""``raytrace.grading.pictures`` while the grader runs the notebook: nothing is drawn.

Every ``show_*`` a notebook imports is a function that returns at once (the pictures are for
the student's own runs; the grader scores from values, not images).
"""

from __future__ import annotations


def _not_drawn(*args, **kwargs) -> None:
    return None


def __getattr__(name: str):
    if name.startswith("show_"):
        return _not_drawn
    raise AttributeError(f"module 'raytrace.grading.pictures' has no attribute {name!r}")
