"""The grader's side door into a student's kernel: run one request, write the reply to a file.

Once every cell of the notebook has run, the worker executes ``start(folder)`` in the kernel and
then, for each request from the grader, ``handle(path)``: read the request file, run the student's
function (looked up by name in the notebook's namespace) as :func:`.answer.run_encoded` says, and
write the plain-data reply beside it. Nothing here is trusted: the grader validates every reply
and computes every score in its own process. A kernel that lies only lies about its own answers.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import answer

_FOLDER: list[Path] = []


def start(folder: str) -> None:
    """Tripwires in for good and JAX's caches emptied (a cached compile of the library's own
    function would not run its Python again), then wait for requests in ``folder``."""
    import jax

    answer.keep_tripwires()
    jax.clear_caches()
    _FOLDER[:] = [Path(folder)]


def handle(name: str) -> None:
    """Answer the request ``<folder>/<name>.json`` in ``<folder>/<name>.reply``."""
    folder = _FOLDER[0]
    request = json.loads((folder / f"{name}.json").read_text(encoding="utf-8"))
    namespace = _namespace()
    function = request.get("name")
    reply = answer.run_encoded(namespace.get(function), str(function), request)
    tmp = folder / f"{name}.reply.tmp"
    tmp.write_text(json.dumps(reply), encoding="utf-8")
    os.replace(tmp, folder / f"{name}.reply")


def _namespace() -> dict:
    from IPython import get_ipython

    shell = get_ipython()
    return shell.user_ns if shell is not None else {}
