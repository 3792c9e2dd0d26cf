"""Every exercise and its questions, by name."""

from __future__ import annotations

import importlib

from .core import Question

_MODULES = tuple(
    importlib.import_module(f".{name}", __package__)
    for name in (
        "ex01_camera_basis",
        "ex02_field_of_view",
        "ex03_viewport_and_pixels",
        "ex04_get_ray",
        "ex05_practice_camera",
        "ex06_defocus_blur",
        "ex07_fit_the_camera",
    )
)
EXERCISES: dict[str, tuple[Question, ...]] = {m.EXERCISE: m.QUESTIONS for m in _MODULES}
QUESTIONS: dict[str, Question] = {q.name: q for qs in EXERCISES.values() for q in qs}


def exercise(name: str) -> tuple[Question, ...]:
    """The questions of exercise ``name`` ("01-camera-basis", or just "01" or "1")."""
    if name in EXERCISES:
        return EXERCISES[name]
    for key, questions in EXERCISES.items():
        if name.isdigit() and int(key[:2]) == int(name):
            return questions
    known = ", ".join(EXERCISES)
    raise KeyError(f"unknown exercise {name!r}; the exercises are {known}")


def question(name: str) -> Question:
    try:
        return QUESTIONS[name]
    except KeyError:
        known = ", ".join(QUESTIONS)
        raise KeyError(f"no question named {name!r}; the questions are {known}") from None
