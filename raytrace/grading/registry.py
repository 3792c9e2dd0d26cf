"""Every exercise and its questions, by name, and what the grader holds back while it runs one.

What a student's kernel may use while the grader runs an exercise is derived from here, once:

* the modules of :data:`STUDENT_LIBRARY` (vectors, rays, samplers, shapes, materials, scenes,
  images: the toolbox the exercises build on), except each function a question of the exercise
  names in its ``holds_back`` (the library's own ``camera_basis`` while exercise 01 runs);
* nothing else of the library: every other module (the renderers, the fitting code, the stress
  suite, the command line) keeps its names, but each of its functions is a stand-in that raises;
* of ``raytrace.grading``, only the kernel side (``grading/kernel``) and check cells that print
  nothing: the references and the checks are never inside the sandbox.

A question's ``allowed`` keeps a module or function whole for its exercise.
"""

from __future__ import annotations

import dataclasses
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
# The written answers each exercise asks for (``# %% [answer] ID`` cells): the grader collects
# these ids and no others.
ANSWERS: dict[str, tuple[str, ...]] = {m.EXERCISE: tuple(getattr(m, "ANSWERS", ())) for m in _MODULES}

# The modules a student's function may use while the grader runs it (less what ``holds_back``
# names). Every other module of the package is held back whole.
STUDENT_LIBRARY = (
    "raytrace",
    "raytrace._devices",
    "raytrace.cache",
    "raytrace.camera",
    "raytrace.files",
    "raytrace.frames",
    "raytrace.hittable",
    "raytrace.image",
    "raytrace.kinds",
    "raytrace.material",
    "raytrace.progress",
    "raytrace.ray",
    "raytrace.rng",
    "raytrace.sampling",
    "raytrace.scene",
    "raytrace.sky",
    "raytrace.sphere",
    "raytrace.validate",
    "raytrace.vec",
    "raytrace.versions",
)
# Grading modules that hold references or checks (besides the exercises' own modules): in a
# student's own check cell they are tripwires; inside the sandbox they do not exist at all.
GRADING_REFERENCES = ("raytrace.grading.probe", "raytrace.grading.rayprobe", "raytrace.grading.pictures")


@dataclasses.dataclass(frozen=True)
class HeldBack:
    """What the grader's view of the library holds back while one exercise runs."""

    functions: frozenset[str]  # "raytrace.camera.camera_basis": a stand-in that raises
    kept: frozenset[str]  # modules of the library kept whole but for ``functions``
    allowed: frozenset[str]  # modules or functions kept whole although they would be held

    def module_held(self, module: str) -> bool:
        """True when every function of ``module`` is held back."""
        if module.startswith("raytrace.grading"):
            return True
        return module not in self.kept and module not in self.allowed

    def function_held(self, module: str, qualname: str) -> bool:
        name = f"{module}.{qualname}"
        if name in self.allowed:
            return False
        return name in self.functions or self.module_held(module)


def held_back(exercise_name: str) -> HeldBack:
    """What is held back while the grader runs exercise ``exercise_name`` (for a name that is no
    registered exercise, what any exercise holds back)."""
    try:
        questions = exercise(exercise_name)
    except KeyError:
        questions = tuple(QUESTIONS.values())
    return HeldBack(
        functions=frozenset(name for q in questions for name in q.holds_back),
        kept=frozenset(STUDENT_LIBRARY),
        allowed=frozenset(name for q in questions for name in q.allowed),
    )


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
