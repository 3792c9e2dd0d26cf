"""The student's function as a check sees it: called on inputs the check chooses, values back.

A check never holds the student's function itself. It holds an :class:`Answer`, which runs the
function somewhere and hands back only plain data (:mod:`.plain`): in the notebook's own check
cell the function runs right there (:func:`local`); in the batch grader it runs in the student's
sandboxed kernel and the grader's own process compares what came back (``grader.Session``).
Either way the same :func:`execute` runs it, so a check cell and the grader give the same score.

Three ways to run it, because a check may need them and a remote function cannot be transformed:

* ``answer(*args)``: one call;
* ``answer.over(axes, *args)``: ``jax.vmap`` over the arguments whose axis is not None (a
  function that cannot be vmapped is called in a loop over the first ``limit`` items instead);
* ``answer.jit(*args)``: under ``jax.jit``.

While the student's function runs, the library's own implementation of the steps the exercises
ask for (the camera, the renderer, the grading references) is replaced by a tripwire: a function
that hands its step to the library raises :class:`Delegated`, and the question scores zero.
"""

from __future__ import annotations

import contextlib
import importlib
import sys
import threading
import types
import typing
from collections.abc import Callable, Iterator
from typing import Any

from . import plain

# The library's answers to the exercises: every function defined in these modules...
FORBIDDEN_MODULES = (
    "raytrace.camera",
    "raytrace.rendering",
    "raytrace.wavefront",
    "raytrace.trace",
    "raytrace.world",
    "raytrace.batch",
    "raytrace.differentiable",
    "raytrace.live",
    "raytrace.grading.ex01_camera_basis",
    "raytrace.grading.ex02_field_of_view",
    "raytrace.grading.ex03_viewport_and_pixels",
    "raytrace.grading.ex04_get_ray",
    "raytrace.grading.ex05_practice_camera",
    "raytrace.grading.ex06_defocus_blur",
    "raytrace.grading.ex07_fit_the_camera",
    "raytrace.fitting",
    "raytrace.grading.probe",
    "raytrace.grading.rayprobe",
    "raytrace.grading.pictures",
)
# ... and these, from modules whose other helpers a student may use (``random_in_unit_disk``).
FORBIDDEN_FUNCTIONS = (("raytrace.sampling", "pixel_jitter"),)
LOOP_LIMIT = 300  # calls made one at a time when a function cannot be vmapped


class StudentError(Exception):
    """The student's function raised (in whichever process ran it): its type's name and message."""

    def __init__(self, type_name: str, message: str):
        super().__init__(f"{type_name}: {message}" if message else type_name)
        self.type_name = type_name
        self.message = message


class Delegated(Exception):
    """Raised by a tripwire: the student's function called the library's own answer."""

    calls: typing.ClassVar[list[str]] = []  # every tripwire hit here since last emptied

    def __init__(self, name: str, filename: str = ""):
        module = _module_of(filename) or "raytrace"
        self.where = f"{module}.{name}"
        Delegated.calls.append(self.where)
        super().__init__(
            f"the function calls the library's own {self.where}; write the step yourself"
        )


class TimedOut(Exception):
    """The student's function did not return within its time limit."""


class Answer:
    """The student's function ``name`` as the checks call it; ``runner`` does the running.

    ``helpers`` names the student's other functions that this one calls (``camera_rays`` calls
    ``get_ray``): while it runs, each is replaced by the exercise's own correct version, so a
    mistake in a helper costs the helper's question only (see :func:`helper`).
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


# --- running a function -----------------------------------------------------------------------------


def execute(fn: Callable, op: str, args: tuple, axes=None, limit: int = LOOP_LIMIT) -> Any:
    """Run ``fn`` as ``op`` says (``"call"``, ``"over"`` or ``"jit"``) on ``args``.

    A call runs exactly as written. A vmap is first tried compiled as one XLA program (vmap
    traces the function once either way, so its Python runs the same), then as a plain vmap, then
    one item at a time: op by op, JAX compiles every batched primitive on its own, which on a
    loaded machine takes tens of seconds for what compiled takes one.
    """
    import jax
    import numpy as np

    if op == "call":
        return fn(*args)
    if op == "jit":
        return jax.jit(fn)(*args)
    if op != "over":
        raise ValueError(f"unknown operation {op!r}")

    def vmapped():
        return jax.vmap(fn, in_axes=axes)(*args)

    def looped():
        count = min(len(a) for a, ax in zip(args, axes) if ax is not None)
        outs = [
            fn(*(a if ax is None else a[n] for a, ax in zip(args, axes)))
            for n in range(min(count, limit))
        ]
        return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *outs)

    def compiled():
        return jax.jit(lambda *a: jax.vmap(fn, in_axes=axes)(*a))(*args)

    return _first_that_works(compiled, vmapped, looped)


def _first_that_works(*tries: Callable):
    for attempt in tries[:-1]:
        try:
            return attempt()
        except (Delegated, KeyboardInterrupt, SystemExit):
            raise
        except Exception:  # noqa: BLE001, S112 - the next, plainer way decides
            continue
    return tries[-1]()


def run_encoded(fn: Any, name: str, request: dict) -> dict:
    """Run one request on the student's ``fn`` and return the reply, as plain data: ``{"value":
    ...}``, ``{"error": {"type", "message"}}``, ``{"missing": note}`` or, after a tripwire,
    ``{"delegated": [where, ...]}``. Never raises for anything the student's code does."""
    if fn is None:
        return {"missing": f"{name} is not defined: run the cell that defines it"}
    if not callable(fn):
        return {"missing": f"{name} should be a function, got {type(fn).__name__}"}
    try:
        args = materialize(plain.decode(request["args"]))
        axes = request.get("axes")
        limit = min(int(request.get("limit") or LOOP_LIMIT), LOOP_LIMIT)
        helpers = [str(h) for h in request.get("helpers") or ()]
        allowed = {str(a) for a in request.get("allowed") or ()}
    except (plain.PlainError, KeyError, TypeError, ValueError) as err:
        return {"error": {"type": "GraderError", "message": f"bad request: {err}"}}
    Delegated.calls.clear()
    _ALLOWED.clear()
    _ALLOWED.update(allowed)
    # Threads already running when the call starts (a notebook's live viewer refining its
    # picture) are not the answer: see _tripped.
    _BYSTANDERS.clear()
    _BYSTANDERS.update(t.ident for t in threading.enumerate() if t.ident != threading.get_ident())
    try:
        with tripwires(), substituted(fn, helpers):
            value = execute(fn, request["op"], args, axes, limit)
        if Delegated.calls:
            return {"delegated": sorted(set(Delegated.calls))}
        return {"value": plain.encode(value)}
    except BaseException as err:  # noqa: BLE001 - SystemExit and KeyboardInterrupt too
        if Delegated.calls:
            return {"delegated": sorted(set(Delegated.calls))}
        if isinstance(err, KeyboardInterrupt):
            return {"error": {"type": "TimedOut", "message": "interrupted"}}
        return {"error": describe(err)}


def describe(err: BaseException) -> dict:
    """What a check may say about the student's exception: its kind, in plain words."""
    name = type(err).__name__
    if name == "KeyReuseError":
        return {"type": "KeyReuseError", "message": "a PRNG key was consumed twice"}
    if isinstance(err, NotImplementedError) or isinstance(err.__cause__, NotImplementedError):
        return {"type": "NotImplementedError", "message": ""}
    if isinstance(err, SystemExit):
        return {"type": "SystemExit", "message": f"the function called sys.exit({err.code!r})"}
    return {"type": name, "message": str(err)[:1000]}


def reply_value(reply: Any) -> Any:
    """The value a reply carries, or the exception the check should see (raised)."""
    if not isinstance(reply, dict) or len(reply) != 1:
        raise StudentError("GraderError", "the kernel's reply was not plain data")
    (kind, body), = reply.items()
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
            raise TimedOut(message)
        raise StudentError(name[:80], message[:1000])
    if kind == "delegated" and isinstance(body, list):
        where = ", ".join(str(w)[:100] for w in body[:5])
        raise DelegatedAnswer(where)
    if kind == "missing" and isinstance(body, str):
        raise Missing(body[:300])
    raise StudentError("GraderError", "the kernel's reply was not plain data")


class DelegatedAnswer(Exception):
    """The check's view of a tripwire hit: the question scores zero."""

    def __init__(self, where: str):
        super().__init__(where)
        self.where = where


class Missing(Exception):
    """The student's function is not defined (or is not a function)."""


def local(fn: Any, name: str) -> Answer:
    """``fn``, run in this process, as the checks see it (the notebook's check cells)."""
    import json

    def runner(op, args, axes, limit, helpers=(), allowed=()):
        request = {"op": op, "args": plain.encode(args), "axes": axes, "limit": limit,
                   "helpers": list(helpers), "allowed": list(allowed)}  # fmt: skip
        reply = run_encoded(fn, name, json.loads(json.dumps(request)))
        return reply_value(json.loads(json.dumps(reply)))

    return Answer(name, runner)


def materialize(value: Any) -> Any:
    """Decoded arguments as the student's function expects them: JAX arrays in their dtype,
    ``Camera`` and ``Ray`` records as the library's types, Python numbers as they were."""
    import jax.numpy as jnp
    import numpy as np

    from ..camera import Camera
    from ..ray import Ray

    if isinstance(value, np.ndarray):
        return jnp.asarray(value)
    if isinstance(value, tuple):
        return tuple(materialize(v) for v in value)
    if isinstance(value, list):
        return [materialize(v) for v in value]
    if isinstance(value, dict):
        return {k: materialize(v) for k, v in value.items()}
    if isinstance(value, plain.Record):
        fields = {k: materialize(v) for k, v in value.fields}
        kind = {"Camera": Camera, "Ray": Ray}.get(value.type_name)
        if kind is None:
            raise plain.PlainError(f"an argument of type {value.type_name}")
        return kind(**fields)
    return value


# --- tripwires ------------------------------------------------------------------------------------


def _tripwire(*args, **kwargs):
    # Runs with the *library module's* globals (only its __code__ is swapped in): builtins only.
    code = __import__("sys")._getframe().f_code
    module = __import__("raytrace.grading.answer", fromlist=["Delegated"])
    return module._tripped(code.co_filename, code.co_name, args, kwargs)


_ORIGINALS: dict[tuple[str, str], types.FunctionType] = {}  # the real code of each tripwire
_ALLOWED: set[str] = set()  # "module.function" names the current question may call
_BYSTANDERS: set[int | None] = set()  # threads that were running before the current call


class _Exempt(threading.local):
    depth = 0  # > 0 while the exercise's own correct helper runs on this thread


_EXEMPT = _Exempt()


def _tripped(filename: str, name: str, args, kwargs):
    original = _ORIGINALS[(filename, name)]
    if not _PERMANENT and threading.get_ident() in _BYSTANDERS:
        # A thread that was already running when the student's function was called (the live
        # viewer of exercise 5 rendering in the background while a check cell runs) is not the
        # answer. Only in a student's own kernel: the grader's kernel runs no viewer, and there
        # every thread is held to the rule, so a thread left serving the library is no way round it.
        return original(*args, **kwargs)
    if _EXEMPT.depth > 0 or f"{_module_of(filename)}.{name}" in _ALLOWED:
        _EXEMPT.depth += 1  # an allowed function may use the rest of the library in turn
        try:
            return original(*args, **kwargs)
        finally:
            _EXEMPT.depth -= 1
    raise Delegated(name, filename)


def _copy(fn: types.FunctionType) -> types.FunctionType:
    """``fn`` as a new function object with its code of now (tripwires later swap the original's)."""
    new = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                             fn.__closure__)  # fmt: skip
    new.__kwdefaults__ = fn.__kwdefaults__
    new.__dict__.update(fn.__dict__)
    return new


def helper(name: str) -> Callable:
    """The exercise's own correct version of the student's function ``name``, free to use the
    library while it runs (it stands in for the student's helper; it is not their answer)."""
    from .registry import question

    reference = question(name).reference
    if reference is None:
        raise KeyError(f"question {name!r} has no reference to stand in for it")

    def stand_in(*args, **kwargs):
        _EXEMPT.depth += 1
        try:
            return _ORIGINALS.get(_key(reference), reference)(*args, **kwargs)
        finally:
            _EXEMPT.depth -= 1

    return stand_in


def _key(fn) -> tuple[str, str]:
    return (fn.__code__.co_filename, fn.__name__)


@contextlib.contextmanager
def substituted(fn: Callable, names: list[str]) -> Iterator[None]:
    """The student's helpers ``names`` replaced, where ``fn`` looks them up (its module's
    globals: a notebook's namespace), by the exercise's own correct versions."""
    scope = getattr(fn, "__globals__", None)
    if not names or not isinstance(scope, dict):
        yield
        return
    missing = object()
    saved = {name: scope.get(name, missing) for name in names}
    try:
        for name in names:
            scope[name] = helper(name)
        yield
    finally:
        for name, value in saved.items():
            if value is missing:
                scope.pop(name, None)
            else:
                scope[name] = value


def _module_of(filename: str) -> str | None:
    for name in (*FORBIDDEN_MODULES, *(m for m, _ in FORBIDDEN_FUNCTIONS)):
        module = sys.modules.get(name)
        if module is not None and getattr(module, "__file__", None) == filename:
            return name
    return None


def _forbidden() -> Iterator[types.FunctionType]:
    """The library functions a student's answer must not call."""
    for name in FORBIDDEN_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError:  # an optional module whose dependencies are not installed
            continue
        for value in vars(module).values():
            fn = getattr(value, "__wrapped__", value)  # a jitted function's Python body
            if isinstance(fn, types.FunctionType) and fn.__module__ == name:
                yield fn
    for name, attr in FORBIDDEN_FUNCTIONS:
        fn = getattr(importlib.import_module(name), attr)
        yield getattr(fn, "__wrapped__", fn)


def install_tripwires() -> dict:
    """Swap a tripwire into every forbidden function's code (``{function: its code}`` to put back).
    The function objects themselves stay, so a name a notebook imported early is caught too."""
    saved = {}
    for fn in _forbidden():
        if fn in saved or fn.__code__.co_freevars:
            continue
        saved[fn] = fn.__code__
        _ORIGINALS.setdefault((fn.__code__.co_filename, fn.__name__), _copy(fn))
        fn.__code__ = _tripwire.__code__.replace(
            co_name=fn.__name__, co_filename=fn.__code__.co_filename
        )
    return saved


def remove_tripwires(saved: dict) -> None:
    for fn, code in saved.items():
        fn.__code__ = code


_PERMANENT = False  # the grader's kernel keeps its tripwires in for good (see serve.start)


@contextlib.contextmanager
def tripwires() -> Iterator[None]:
    """Tripwires in for the block (a no-op where they are in for good)."""
    if _PERMANENT:
        yield
        return
    saved = install_tripwires()
    try:
        yield
    finally:
        remove_tripwires(saved)


def keep_tripwires() -> None:
    """Install the tripwires for the rest of this process (the grader's kernel, before a call)."""
    global _PERMANENT
    if not _PERMANENT:
        install_tripwires()
        _PERMANENT = True
