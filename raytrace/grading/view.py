"""The library as a student's kernel sees it while the grader runs an exercise: no answer in it.

A guard inside the student's process can be undone by the student's process, so the sandbox is
given a copy of ``raytrace`` that holds nothing to hand the work to (``registry.held_back``
says what, from the exercises' own ``holds_back``):

* every function the exercise asks for, and every function of a module outside the student's
  toolbox, keeps its name and signature but its body is one line that raises ``HeldBack``;
* of ``raytrace.grading`` there is only the kernel side (``grading/kernel``) and check cells
  that print nothing: no check, no reference, no exercise module;
* docstrings and comments are gone too (they state formulas), and so is the original source:
  the sandbox is shown this copy instead of the installed package, so there is nothing on disk
  to read back either.

The grader builds one copy per exercise per run (well under a second) in a folder only it can
write, and binds it read-only into the sandbox. Calling a stand-in records the call
(``raytrace._held_back.calls``), which is how the grader explains the zero.
"""

from __future__ import annotations

import ast
import atexit
import os
import shutil
import tempfile
import threading
from pathlib import Path

from . import registry

HELD_BACK = '''\
"""Stand-ins for what the grader holds back: calling one raises HeldBack, saying what it is."""

calls: list = []


class HeldBack(Exception):
    """A library function held back while the grader runs this notebook."""


def held(where):
    calls.append(where)
    return HeldBack(
        f"{where} is held back while the grader runs this notebook: an exercise asks you to "
        "write what it does, so the grader's copy of raytrace has no answer in it"
    )
'''
DATA = ("scenes", "constraints", "scene.schema.json", "py.typed")  # the package's data files
_lock = threading.Lock()
_root: list[Path] = []


def package_dir() -> Path:
    """The installed ``raytrace`` package (the grader's own, with every answer in it)."""
    import raytrace

    return Path(raytrace.__file__).resolve().parent


def build(exercise: str) -> Path:
    """A folder holding the held-back ``raytrace`` for ``exercise`` (built once per run)."""
    exercise = registry.exercise(exercise)[0].exercise
    with _lock:
        if not _root:
            root = Path(tempfile.mkdtemp(prefix="raytrace-view-"))
            root.chmod(0o755)  # readable by a sandbox's unprivileged user, writable by none
            atexit.register(shutil.rmtree, root, True)
            _root.append(root)
        folder = _root[0] / exercise
        if not folder.exists():
            staging = Path(tempfile.mkdtemp(dir=_root[0], prefix=".staging-"))
            write(staging, registry.held_back(exercise))
            staging.chmod(0o755)
            os.replace(staging, folder)
        return folder


def write(folder: Path, held: registry.HeldBack) -> None:
    """Write the held-back package into ``folder/raytrace``."""
    source, target = package_dir(), folder / "raytrace"
    for path in sorted(source.rglob("*.py")):
        relative = path.relative_to(source)
        if relative.parts[0] == "grading":
            continue
        module = ".".join(("raytrace", *relative.with_suffix("").parts))
        module = module.removesuffix(".__init__")
        _write(target / relative, held_source(path.read_text(encoding="utf-8"), module, held))
    for name in DATA:
        for path in [source / name] if (source / name).is_file() else sorted((source / name).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                _write(target / path.relative_to(source), path.read_text(encoding="utf-8"))
    _write(target / "_held_back.py", HELD_BACK)
    kernel = source / "grading" / "kernel"
    _write(target / "grading" / "__init__.py", (kernel / "check_cells.py").read_text("utf-8"))
    _write(target / "grading" / "pictures.py", (kernel / "pictures.py").read_text("utf-8"))
    for path in sorted(kernel.glob("*.py")):
        _write(target / "grading" / "kernel" / path.name, path.read_text(encoding="utf-8"))
    for directory in [target, *(p for p in target.rglob("*") if p.is_dir())]:
        directory.chmod(0o755)


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    path.chmod(0o644)


def held_source(text: str, module: str, held: registry.HeldBack) -> str:
    """``text`` (the source of ``module``) with docstrings and comments gone and every held-back
    function's body replaced by ``raise _held_back("module.qualname")``."""
    tree = ast.parse(text)
    holder = _Hold(module, held)
    tree = holder.visit(tree)
    if holder.replaced:
        at = 0
        while at < len(tree.body) and _is_future(tree.body[at]):
            at += 1
        tree.body.insert(at, ast.parse("from raytrace._held_back import held as _held_back").body[0])
    return ast.unparse(ast.fix_missing_locations(tree)) + "\n"


def _is_future(node: ast.stmt) -> bool:
    return isinstance(node, ast.ImportFrom) and node.module == "__future__"


def _strip_docstring(node) -> None:
    body = node.body
    first = body[0].value if body and isinstance(body[0], ast.Expr) else None
    if isinstance(first, ast.Constant) and isinstance(first.value, str):
        node.body = body[1:] or [ast.Pass()]


class _Hold(ast.NodeTransformer):
    def __init__(self, module: str, held: registry.HeldBack):
        self.module, self.held = module, held
        self.scope: list[str] = []
        self.replaced = 0

    def visit_Module(self, node):
        _strip_docstring(node)
        return self.generic_visit(node)

    def visit_ClassDef(self, node):
        _strip_docstring(node)
        self.scope.append(node.name)
        try:
            return self.generic_visit(node)
        finally:
            self.scope.pop()

    def visit_FunctionDef(self, node):
        qualname = ".".join([*self.scope, node.name])
        if self.held.function_held(self.module, qualname):
            where = f"{self.module}.{qualname}"
            node.body = [ast.parse(f"raise _held_back({where!r})").body[0]]
            self.replaced += 1
            return node
        _strip_docstring(node)
        self.scope += [node.name, "<locals>"]
        try:
            return self.generic_visit(node)
        finally:
            del self.scope[-2:]

    visit_AsyncFunctionDef = visit_FunctionDef
