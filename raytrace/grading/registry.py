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

A course adds exercises without forking: a folder with one notebook source and one checks module
per exercise, registered once in the folder's ``checks/__init__.py`` (``docs/authoring.md``)::

    my-course/
        source/08-aim-the-camera.py      the notebook source, solutions marked (instructors only)
        checks/__init__.py               MODULES = ("ex08_aim_the_camera",)
        checks/ex08_aim_the_camera.py    EXERCISE, QUESTIONS, ANSWERS, as ex01_camera_basis.py

:func:`add_folder` registers such a folder here (``raytrace grade --exercises DIR`` and
``raytrace exercises --exercises DIR`` call it; the held-back library of its exercises follows
from their questions as for the built-in ones). A student's check cell finds it with
:func:`discover`: a folder named in ``RAYTRACE_EXERCISES``, or the notebook's folder or one above
it. The checks module holds references: it is grader-side, like the package's own, and the
sandbox never sees it (the view is built from the installed package only).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import os
import sys
from pathlib import Path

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
# The instructors' exercise folders registered so far (resolved), and the checks modules of
# each exercise that came from one: ``{exercise: module}``.
FOLDERS: list[Path] = []
FROM_FOLDERS: dict[str, object] = {}
EXERCISES_ENV = "RAYTRACE_EXERCISES"  # folders a student's check cells look in (os.pathsep)


class FolderError(ValueError):
    """An exercise folder that cannot be registered (names the folder and what is wrong)."""


def add_folder(folder: str | os.PathLike) -> tuple[str, ...]:
    """Register the exercises of an instructor's folder (see the module's docstring); returns
    their names. The registry's dicts are updated in place, so every module that imported them
    sees the new exercises. Registering the same folder again does nothing."""
    root = Path(folder).resolve()
    checks = root / "checks"
    if root in FOLDERS:
        return tuple(e for e, m in FROM_FOLDERS.items() if Path(m.__file__).parent == checks)
    if not (checks / "__init__.py").is_file():
        raise FolderError(f"{folder}: no checks/__init__.py (an exercise folder holds checks/ "
                          "and source/)")  # fmt: skip
    package = "raytrace_exercises_" + hashlib.sha256(str(root).encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(package, checks / "__init__.py",
                                                  submodule_search_locations=[str(checks)])  # fmt: skip
    init = importlib.util.module_from_spec(spec)
    sys.modules[package] = init
    try:
        spec.loader.exec_module(init)
        names = tuple(getattr(init, "MODULES", ()))
        if not names or not all(isinstance(n, str) for n in names):
            raise FolderError(f"{checks / '__init__.py'}: MODULES should name the checks modules, "
                              "e.g. MODULES = ('ex08_aim_the_camera',)")  # fmt: skip
        modules = [importlib.import_module(f"{package}.{name}") for name in names]
        _register(modules, checks)  # all or nothing: it checks before it adds
    except Exception as err:
        for loaded in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
            del sys.modules[loaded]
        if isinstance(err, FolderError):
            raise
        raise FolderError(f"{checks}: {type(err).__name__}: {err}") from err
    FOLDERS.append(root)
    from .answer import _forbidden

    _forbidden.cache_clear()  # the folder's references are forbidden to an answer too
    return tuple(m.EXERCISE for m in modules)


def forget_folders() -> None:
    """Undo every :func:`add_folder`: the registry holds the built-in exercises alone again (a
    test's clean-up; a grader that is handed another course's folder)."""
    from .answer import _forbidden

    for name, module in FROM_FOLDERS.items():
        for q in EXERCISES.pop(name, ()):
            QUESTIONS.pop(q.name, None)
        ANSWERS.pop(name, None)
        package = module.__name__.rpartition(".")[0]
        for loaded in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
            del sys.modules[loaded]
    FROM_FOLDERS.clear()
    FOLDERS.clear()
    _forbidden.cache_clear()


def _register(modules, checks: Path) -> None:
    """Add the exercises of ``modules`` to the registry, all or none (a clash names both)."""
    seen_exercises, seen_questions = set(EXERCISES), set(QUESTIONS)
    for module in modules:
        for attribute in ("EXERCISE", "QUESTIONS"):
            if not hasattr(module, attribute):
                raise FolderError(f"{module.__file__}: no {attribute}")
        if module.EXERCISE in seen_exercises:
            raise FolderError(f"{module.__file__}: exercise {module.EXERCISE!r} is already "
                              "registered")  # fmt: skip
        seen_exercises.add(module.EXERCISE)
        for q in module.QUESTIONS:
            if q.name in seen_questions:
                owner = QUESTIONS[q.name].exercise if q.name in QUESTIONS else "this folder"
                raise FolderError(f"{module.__file__}: question {q.name!r} is already registered "
                                  f"(by {owner})")  # fmt: skip
            if q.exercise != module.EXERCISE:
                raise FolderError(f"{module.__file__}: question {q.name!r} says it belongs to "
                                  f"{q.exercise!r}, the module to {module.EXERCISE!r}")  # fmt: skip
            seen_questions.add(q.name)
    known = {**QUESTIONS, **{q.name: q for m in modules for q in m.QUESTIONS}}
    for module in modules:  # a helper's reference must compile where the sandbox runs it
        for q in module.QUESTIONS:
            for helper in q.helpers:
                _check_helper(helper, module, known)
    for module in modules:
        EXERCISES[module.EXERCISE] = tuple(module.QUESTIONS)
        QUESTIONS.update({q.name: q for q in module.QUESTIONS})
        ANSWERS[module.EXERCISE] = tuple(getattr(module, "ANSWERS", ()))
        FROM_FOLDERS[module.EXERCISE] = module


def _check_helper(name: str, module, known: dict) -> None:
    from .answer import portable

    reference = known[name].reference if name in known else None
    if reference is None:
        raise FolderError(f"{module.__file__}: helper {name!r} has no question with a reference")
    for global_name, target in portable(reference)["globals"].items():
        if not (target.startswith(("jax", "numpy", "math")) or (
                target.split(":")[0] in STUDENT_LIBRARY)):  # fmt: skip
            raise FolderError(
                f"{module.__file__}: the reference of {name!r} reads {global_name} "
                f"({target}), which the sandbox does not have: a reference sent as a helper may "
                "use only jax, numpy, math and the student's toolbox of raytrace"
            )


def discover(start: str | os.PathLike | None = None) -> None:
    """For a student's own check cells: register the exercise folders named in
    ``RAYTRACE_EXERCISES`` and the first folder, from ``start`` (the working folder: the
    notebook's) up, that holds ``checks/__init__.py`` naming its ``MODULES``. (The grader
    registers only the folders it is given.)"""
    for folder in filter(None, os.environ.get(EXERCISES_ENV, "").split(os.pathsep)):
        add_folder(folder)
    here = Path(start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        init = folder / "checks" / "__init__.py"
        try:
            found = init.is_file() and "MODULES" in init.read_text(encoding="utf-8")
        except OSError:
            found = False
        if found:
            add_folder(folder)
            return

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
        if name.isdigit() and key[:2].isdigit() and int(key[:2]) == int(name):
            return questions
    known = ", ".join(EXERCISES)
    raise KeyError(f"unknown exercise {name!r}; the exercises are {known}")


def question(name: str) -> Question:
    try:
        return QUESTIONS[name]
    except KeyError:
        known = ", ".join(QUESTIONS)
        raise KeyError(f"no question named {name!r}; the questions are {known}") from None
