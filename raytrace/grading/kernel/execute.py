"""Run the student's function as one request of the grader's says, and answer in plain data.

A request names an operation and its arguments (plain data, see :mod:`.plain`):

* ``call``: one call, exactly as written;
* ``over``: ``jax.vmap`` over the arguments whose axis is not None (a function that cannot be
  vmapped is called in a loop over the first ``limit`` items instead);
* ``jit``: one call under ``jax.jit``.

The same :func:`run_encoded` serves the notebook's own check cells (in the student's process)
and the grader (inside the sandboxed kernel), so both see the same values. What it returns is
plain data: ``{"value": ...}``, ``{"error": {"type", "message"}}``, ``{"missing": note}`` or,
when the function handed its work to a held-back library function, ``{"delegated": [...]}``.

A question may grade a function with correct versions of the earlier functions it calls (its
*helpers*): the grader sends their code into the kernel only once their own questions are
scored for good (:func:`compile_helper`), so no helper is ever an answer that still counts.
"""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Callable, Iterator
from typing import Any

from . import plain

LOOP_LIMIT = 300  # calls made one at a time when a function cannot be vmapped
_STOPS = ("Delegated", "HeldBack", "KeyboardInterrupt", "SystemExit")


def execute(fn: Callable, op: str, args: tuple, axes=None, limit: int = LOOP_LIMIT) -> Any:
    """Run ``fn`` as ``op`` says (``"call"``, ``"over"`` or ``"jit"``) on ``args``.

    A vmap is first tried compiled as one XLA program (vmap traces the function once either
    way, so its Python runs the same), then as a plain vmap, then one item at a time: op by op,
    JAX compiles every batched primitive on its own, which on a loaded machine takes tens of
    seconds for what compiled takes one.
    """
    import jax
    import numpy as np

    if op == "call":
        return fn(*args)
    if op == "jit":  # a new function each time: jit's cache must not keep swapped helpers
        return jax.jit(lambda *a: fn(*a))(*args)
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
        except BaseException as err:  # the next, plainer way decides
            if type(err).__name__ in _STOPS or not isinstance(err, Exception):
                raise
            continue
    return tries[-1]()


@contextlib.contextmanager
def held_back_guard() -> Iterator[list[str]]:
    """The library functions the call reached that the grader's view holds back (inside the
    sandbox, ``raytrace._held_back`` records each one its stand-ins raise for)."""
    try:
        record = importlib.import_module("raytrace._held_back").calls
    except ImportError:  # a full library, outside the grader: nothing is held back
        yield []
        return
    record.clear()
    yield record


def run_encoded(
    fn: Any,
    name: str,
    request: dict,
    *,
    helpers: dict[str, Callable] | None = None,
    guard: Callable[[], contextlib.AbstractContextManager[list[str]]] = held_back_guard,
) -> dict:
    """Run one request on the student's ``fn`` and return the reply as plain data. ``helpers``
    maps a helper's name to the correct version that stands in for the student's own while
    ``fn`` runs; ``guard`` records the library functions a call was not allowed to use. Never
    raises for anything the student's code does."""
    if fn is None:
        return {"missing": f"{name} is not defined: run the cell that defines it"}
    if not callable(fn):
        return {"missing": f"{name} should be a function, got {type(fn).__name__}"}
    try:
        args = materialize(plain.decode(request["args"]))
        op, axes = str(request["op"]), request.get("axes")
        limit = min(int(request.get("limit") or LOOP_LIMIT), LOOP_LIMIT)
        wanted = [str(h) for h in request.get("helpers") or ()]
        stand_ins = {h: (helpers or {})[h] for h in wanted}
    except KeyError as err:
        return {"error": {"type": "GraderError", "message": f"no stand-in for {err}"}}
    except (plain.PlainError, TypeError, ValueError) as err:
        return {"error": {"type": "GraderError", "message": f"bad request: {err}"}}
    delegated: list[str] = []
    try:
        with guard() as delegated, substituted(fn, stand_ins):
            value = execute(fn, op, args, axes, limit)
        if delegated:
            return {"delegated": sorted(set(map(str, delegated)))[:5]}
        return {"value": plain.encode(value)}
    except BaseException as err:  # noqa: BLE001 - SystemExit and KeyboardInterrupt too
        if delegated:
            return {"delegated": sorted(set(map(str, delegated)))[:5]}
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
    try:
        message = str(err)[:1000]
    except Exception:  # noqa: BLE001 - an exception whose __str__ raises
        message = ""
    return {"type": name, "message": message}


def materialize(value: Any) -> Any:
    """Decoded arguments as the student's function expects them: JAX arrays in their dtype,
    ``Camera`` and ``Ray`` records as the library's types, Python numbers as they were."""
    import jax.numpy as jnp
    import numpy as np

    from ...camera import Camera
    from ...ray import Ray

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


@contextlib.contextmanager
def substituted(fn: Callable, stand_ins: dict[str, Callable]) -> Iterator[None]:
    """The student's helpers replaced, where ``fn`` looks them up (its module's globals: a
    notebook's namespace), by ``stand_ins``; put back afterwards."""
    scope = getattr(fn, "__globals__", None)
    if not stand_ins or not isinstance(scope, dict):
        yield
        return
    missing = object()
    saved = {name: scope.get(name, missing) for name in stand_ins}
    try:
        scope.update(stand_ins)
        yield
    finally:
        for name, value in saved.items():
            if value is missing:
                scope.pop(name, None)
            else:
                scope[name] = value


def compile_helper(spec: dict) -> Callable:
    """A helper's function from the grader's ``{"function", "source", "globals"}``: its source,
    compiled here, with each global name bound to what ``"module"`` or ``"module:attr"`` names.
    (The grader sends a helper only after its own question is scored for good.)"""
    namespace: dict[str, Any] = {}
    for local, target in dict(spec["globals"]).items():
        module, _, attr = str(target).partition(":")
        value: Any = importlib.import_module(module)
        for part in filter(None, attr.split(".")):
            value = getattr(value, part)
        namespace[str(local)] = value
    source = "from __future__ import annotations\n" + str(spec["source"])
    exec(compile(source, f"<helper {spec['function']}>", "exec"), namespace)  # noqa: S102
    return namespace[str(spec["function"])]
