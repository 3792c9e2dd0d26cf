"""The grader's side door into a student's kernel: run one request, write the reply to a file.

Once every cell of the notebook has run, the worker executes ``start(folder)`` in the kernel and
then, for each request from the grader, ``handle(name)``: read the request file, run the
student's function (looked up by name in the notebook's namespace) as
:func:`.execute.run_encoded` says, and write the plain-data reply beside it. ``install(name)``
compiles a helper the grader sent (a correct version of an earlier question's function, sent
once that question is scored). Nothing here is trusted: the grader validates every reply and
computes every score in its own process. A kernel that lies only lies about its own answers.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import execute

_FOLDER: list[Path] = []
_HELPERS: dict = {}


def start(folder: str) -> None:
    """Wait for requests in ``folder``."""
    _FOLDER[:] = [Path(folder)]


def install(name: str) -> None:
    """Compile the helper ``<folder>/<name>.json`` for the questions that use it."""
    spec = json.loads((_FOLDER[0] / f"{name}.json").read_text(encoding="utf-8"))
    _HELPERS[str(spec["name"])] = execute.compile_helper(spec)


def handle(name: str) -> None:
    """Answer the request ``<folder>/<name>.json`` in ``<folder>/<name>.reply``."""
    folder = _FOLDER[0]
    request = json.loads((folder / f"{name}.json").read_text(encoding="utf-8"))
    function = str(request.get("name"))
    reply = execute.run_encoded(_namespace().get(function), function, request, helpers=_HELPERS)
    tmp = folder / f"{name}.reply.tmp"
    tmp.write_text(json.dumps(reply), encoding="utf-8")
    os.replace(tmp, folder / f"{name}.reply")


def _namespace() -> dict:
    from IPython import get_ipython

    shell = get_ipython()
    return shell.user_ns if shell is not None else {}
