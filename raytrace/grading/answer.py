"""The student's function as a check sees it: called on inputs the check chooses, values back.

A check never holds the student's function itself. It holds an :class:`Answer`, which runs the
function somewhere and hands back only plain data (``kernel/plain.py``): in the notebook's own
check cell the function runs right there (:func:`local`); in the batch grader it runs in the
student's sandboxed kernel and the grader's own process compares what came back
(``grader.Session``). Either way ``kernel/execute.run_encoded`` runs it, so a check cell and the
grader give the same score. Three ways to run it: ``answer(*args)``, ``answer.over(axes,
*args)`` (vmapped) and ``answer.jit(*args)``.

What the student's function may not use is the library's own answer. Inside the grader's
sandbox the library holds none (``view.py``). In a student's own check cell the same functions
are *tripwires* while the student's function runs: a function that hands its step to the
library raises :class:`Delegated`, and the question scores zero with a note that says why. A
tripwire lives in the student's own process, so it only explains; the sandbox is the defence.

A question may be graded with correct versions of the earlier functions it calls (its
helpers): :func:`helper_spec` turns an exercise's reference into source code that the grader
sends into the kernel once that reference's own question is scored for good.
"""

from __future__ import annotations

import builtins
import contextlib
import dis
import functools
import importlib
import inspect
import sys
import textwrap
import threading
import types
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from .kernel import execute, plain

LOOP_LIMIT = execute.LOOP_LIMIT


class StudentError(Exception):
    """The student's function raised (in whichever process ran it): its type's name and message."""

    def __init__(self, type_name: str, message: str):
        super().__init__(f"{type_name}: {message}" if message else type_name)
        self.type_name = type_name
        self.message = message


class Delegated(Exception):
    """Raised by a tripwire: the student's function called the library's own answer."""

    calls: typing.ClassVar[list[str]] = []  # every tripwire hit here since last emptied

    def __init__(self, where: str):
        self.where = where
        Delegated.calls.append(where)
        super().__init__(f"the function calls the library's own {where}; write the step yourself")


class TimedOut(Exception):
    """The student's function did not return within its time limit."""


class DelegatedAnswer(Exception):
    """The check's view of a held-back function or a tripwire: the question scores zero."""

    def __init__(self, where: str):
        super().__init__(where)
        self.where = where


class Missing(Exception):
    """The student's function is not defined (or is not a function)."""


class Answer:
    """The student's function ``name`` as the checks call it; ``runner`` does the running.

    ``helpers`` names the student's other functions that this one calls (``camera_rays`` calls
    ``get_ray``): while it runs, each is replaced by the exercise's own correct version, so a
    mistake in a helper costs the helper's question only.
    """

    def __init__(
        self,
        name: str,
        runner: Callable[..., Any],
        helpers: tuple[str, ...] = (),
        allowed: tuple[str, ...] = (),
    ):
        self.name = name
        self.helpers = tuple(helpers)
        self.allowed = tuple(allowed)  # library functions this question may call (see Question)
        self._runner = runner

    def _run(self, op, args, axes, limit):
        return self._runner(op, args, axes, limit, self.helpers, self.allowed)

    def __call__(self, *args):
        return self._run("call", args, None, 0)

    def over(self, axes, *args, limit: int = LOOP_LIMIT):
        return self._run("over", args, tuple(axes), limit)

    def jit(self, *args):
        return self._run("jit", args, None, 0)

    def with_helpers(self, helpers: tuple[str, ...], allowed: tuple[str, ...] = ()) -> Answer:
        """The same function, run with ``helpers`` replaced by correct versions (and the library
        functions ``allowed`` callable)."""
        return Answer(self.name, self._runner, helpers, allowed)

    def own_helpers(self) -> Answer:
        """The same function, run with the student's own helpers."""
        return Answer(self.name, self._runner, (), self.allowed)

    def __repr__(self) -> str:
        return f"<the student's {self.name}>"


def reply_value(reply: Any) -> Any:
    """The value a reply carries, or the exception the check should see (raised)."""
    if not isinstance(reply, dict) or len(reply) != 1:
        raise StudentError("GraderError", "the kernel's reply was not plain data")
    ((kind, body),) = reply.items()
    if kind == "value":
        try:
            return plain.decode(body)
        except plain.PlainError as err:
            raise StudentError("MalformedResult", str(err)) from None
    if kind == "error" and isinstance(body, dict):
        name, message = body.get("type"), body.get("message", "")
        if not isinstance(name, str) or not isinstance(message, str):
            raise StudentError("GraderError", "a malformed error reply")
        if name == "TimedOut":
            raise TimedOut(message[:300])
        raise StudentError(name[:80], message[:1000])
    if kind == "delegated" and isinstance(body, list):
        where = ", ".join(str(w)[:100] for w in body[:5])
        raise DelegatedAnswer(where)
    if kind == "missing" and isinstance(body, str):
        raise Missing(body[:300])
    raise StudentError("GraderError", "the kernel's reply was not plain data")


def local(fn: Any, name: str, exercise: str | None = None) -> Answer:
    """``fn``, run in this process, as the checks see it (the notebook's check cells), with the
    tripwires of ``exercise`` (of every exercise when it is not a registered one)."""
    import json

    def runner(op, args, axes, limit, helpers=(), allowed=()):
        request = {"op": op, "args": plain.encode(args), "axes": axes, "limit": limit,
                   "helpers": list(helpers)}  # fmt: skip
        stand_ins = {h: helper(h) for h in helpers}
        reply = execute.run_encoded(
            fn, name, json.loads(json.dumps(request)), helpers=stand_ins,
            guard=lambda: tripwires(exercise, tuple(allowed)),
        )  # fmt: skip
        return reply_value(json.loads(json.dumps(reply)))

    return Answer(name, runner)


# --- helpers: the exercise's correct version of an earlier function, as code to send ------------


def helper_spec(name: str) -> dict:
    """Question ``name``'s reference as ``{"name", "function", "source", "globals"}``: the
    source of the function and, for each global name it uses, the module (``"jax.numpy"``) or
    module attribute (``"raytrace.ray:Ray"``) it is. ``kernel.execute.compile_helper`` turns it
    back into a function wherever the library holds those names."""
    from .registry import question

    reference = question(name).reference
    if reference is None:
        raise KeyError(f"question {name!r} has no reference to stand in for it")
    return {"name": name, **portable(reference)}


def portable(fn: types.FunctionType) -> dict:
    """``fn`` as source plus the globals it reads (see :func:`helper_spec`)."""
    names: set[str] = set()
    stack = [fn.__code__]
    while stack:
        code = stack.pop()
        names |= {i.argval for i in dis.get_instructions(code) if i.opname == "LOAD_GLOBAL"}
        stack += [c for c in code.co_consts if isinstance(c, types.CodeType)]
    bound = {}
    for global_name in sorted(names):
        if global_name in fn.__globals__:
            value = fn.__globals__[global_name]
        elif hasattr(builtins, global_name):
            continue
        else:
            raise NameError(f"{fn.__qualname__} reads {global_name!r}, which is not defined")
        if isinstance(value, types.ModuleType):
            bound[global_name] = value.__name__
        else:
            bound[global_name] = f"{value.__module__}:{value.__qualname__}"
    source = textwrap.dedent(inspect.getsource(fn))
    return {"function": fn.__name__, "source": source, "globals": bound}


@functools.cache
def helper(name: str) -> Callable:
    """Question ``name``'s reference compiled from its helper spec: the very code the grader
    sends into a kernel, so a check cell and the grader grade with the same helper."""
    return execute.compile_helper(helper_spec(name))


# --- tripwires (a student's own check cell) --------------------------------------------------------


def _tripwire(*args, **kwargs):
    # Runs with the *library module's* globals (only its __code__ is swapped in): builtins only.
    code = __import__("sys")._getframe().f_code
    module = __import__("raytrace.grading.answer", fromlist=["Delegated"])
    return module._tripped(code.co_filename, code.co_name, args, kwargs)


_ORIGINALS: dict[tuple[str, str], tuple[str, types.FunctionType]] = {}  # where and real code
_ALLOWED: set[str] = set()  # "module.function" names the current question may call
_BYSTANDERS: set[int | None] = set()  # threads that were running before the current call


class _Exempt(threading.local):
    depth = 0  # > 0 while an allowed library function runs on this thread


_EXEMPT = _Exempt()


def _tripped(filename: str, name: str, args, kwargs):
    where, original = _ORIGINALS[(filename, name)]
    if threading.get_ident() in _BYSTANDERS:
        # A thread that was already running when the student's function was called (the live
        # viewer of exercise 5 rendering in the background while a check cell runs) is not the
        # answer.
        return original(*args, **kwargs)
    if _EXEMPT.depth > 0 or where in _ALLOWED:
        _EXEMPT.depth += 1  # an allowed function may use the rest of the library in turn
        try:
            return original(*args, **kwargs)
        finally:
            _EXEMPT.depth -= 1
    raise Delegated(where)


def _copy(fn: types.FunctionType) -> types.FunctionType:
    """``fn`` as a new function object with its code of now (tripwires later swap the original's)."""
    new = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                             fn.__closure__)  # fmt: skip
    new.__kwdefaults__ = fn.__kwdefaults__
    new.__dict__.update(fn.__dict__)
    return new


def library_modules() -> list[str]:
    """Every module of the package but the command line's entry point, by name."""
    root = Path(__file__).resolve().parents[1]
    names = []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        if parts[-1] == "__main__" or parts[:2] == ("grading", "kernel"):
            continue
        names.append(".".join(("raytrace", *parts)).removesuffix(".__init__"))
    return names


@functools.cache
def _forbidden(exercise_name: str) -> tuple[types.FunctionType, ...]:  # "": every exercise
    """The library functions an answer to ``exercise_name`` must not call: what the grader's
    view holds back (``registry.held_back``), and the grading references."""
    from . import registry

    held = registry.held_back(exercise_name)
    # A course's own checks modules (``--exercises``) hold references as the package's do.
    courses = [m.__name__ for m in registry.FROM_FOLDERS.values()]
    references = {m.__name__ for m in registry._MODULES} | set(registry.GRADING_REFERENCES)
    references |= set(courses)
    found = []
    for name in [*library_modules(), *courses]:
        if name.startswith("raytrace.grading") and name not in references:
            continue
        try:
            module = importlib.import_module(name)
        except ImportError:  # an optional module whose dependencies are not installed
            continue
        for value in vars(module).values():
            fn = getattr(value, "__wrapped__", value)  # a jitted function's Python body
            if not isinstance(fn, types.FunctionType) or fn.__module__ != name:
                continue
            if name in references or held.function_held(name, fn.__qualname__):
                found.append(fn)
    return tuple(dict.fromkeys(found))


def install_tripwires(exercise_name: str) -> dict:
    """Swap a tripwire into every forbidden function's code (``{function: its code}`` to put back).
    The function objects themselves stay, so a name a notebook imported early is caught too."""
    saved = {}
    for fn in _forbidden(exercise_name):
        if fn in saved or fn.__code__.co_freevars:
            continue
        saved[fn] = fn.__code__
        key = (fn.__code__.co_filename, fn.__name__)
        _ORIGINALS.setdefault(key, (f"{fn.__module__}.{fn.__qualname__}", _copy(fn)))
        fn.__code__ = _tripwire.__code__.replace(
            co_name=fn.__name__, co_filename=fn.__code__.co_filename
        )
    return saved


def remove_tripwires(saved: dict) -> None:
    for fn, code in saved.items():
        fn.__code__ = code


@contextlib.contextmanager
def tripwires(exercise: str | None, allowed: tuple[str, ...] = ()) -> Iterator[list[str]]:
    """Tripwires in for the block (what the grader holds back for ``exercise``); yields the
    list of those the block reached."""
    Delegated.calls.clear()
    _ALLOWED.clear()
    _ALLOWED.update(allowed)
    _BYSTANDERS.clear()
    _BYSTANDERS.update(t.ident for t in threading.enumerate() if t.ident != threading.get_ident())
    saved = install_tripwires(exercise or "")
    try:
        yield Delegated.calls
    finally:
        remove_tripwires(saved)


__all__ = ["Answer", "Delegated", "DelegatedAnswer", "Missing", "StudentError", "TimedOut",
           "helper", "helper_spec", "local", "portable", "reply_value", "tripwires"]  # fmt: skip
_ = sys  # the tripwire reaches sys through __import__, not this module's globals
