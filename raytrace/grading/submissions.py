"""What is handed in: finding notebooks, reading them safely, and whose and which exercise each is.

A submission is read without following symbolic links and only when it is a regular file of a
sane size: a link (to a private file, a classmate's notebook or ``/dev/zero``), a FIFO or a
device is refused with a note and never opened for reading. Which exercise it answers is what
the instructor says (``--exercise``) first, then the notebook's metadata, then its file name.
Who handed it in is what the roster says, else its path relative to the submissions folder.
"""

from __future__ import annotations

import csv
import dataclasses
import errno
import fnmatch
import hashlib
import json
import os
import re
import stat
from pathlib import Path

from .registry import EXERCISES

MAX_BYTES = 20 * 2**20  # a notebook larger than this is refused (outputs are not graded)


@dataclasses.dataclass(frozen=True)
class Entry:
    """One submission found: its path and its name relative to the folder it was found in."""

    path: Path
    name: str


class Refused(Exception):
    """A submission that is not read (the message says why, for the student's feedback)."""


def find(paths) -> list[Entry]:
    """The ``.ipynb`` files named, and those inside named folders, without following links
    (checkpoints skipped). Whatever is not a regular file is still listed: it is refused, with a
    note, when it is read. Each is named distinctly: inside a folder by its path relative to
    that folder, and files given by name by as much of their path as tells them apart
    (``a/hw.ipynb`` and ``b/hw.ipynb``, as a shell glob like ``subs/*/hw.ipynb`` gives them)."""
    found: list[Entry] = []
    files: list[int] = []  # the entries given as files, by index
    for given in map(Path, paths):
        if given.is_dir() and not given.is_symlink():
            base = given
            for root, dirs, names in os.walk(given, followlinks=False):
                dirs[:] = sorted(d for d in dirs if d != ".ipynb_checkpoints")
                for name in sorted(names):
                    if name.endswith(".ipynb"):
                        path = Path(root) / name
                        found.append(Entry(path, path.relative_to(base).as_posix()))
                if len(found) > 100_000:
                    break
        else:
            files.append(len(found))
            found.append(Entry(given, given.name))
    if len(files) > 1:  # files given by name: relative to the folder they share
        _relative_to_shared([found[i].path for i in files], found, files)
    groups: dict[str, list[int]] = {}
    for index, entry in enumerate(found):
        groups.setdefault(entry.name, []).append(index)
    for same in (g for g in groups.values() if len(g) > 1):
        _relative_to_shared([found[i].path for i in same], found, same)
        for copy, index in enumerate(same[1:], start=2):  # the same file given twice
            if found[index].name in (found[i].name for i in same[: copy - 1]):
                found[index] = Entry(found[index].path, f"{found[index].name} ({copy})")
    return found


def _relative_to_shared(paths: list[Path], found: list[Entry], indices: list[int]) -> None:
    absolute = [Path(os.path.abspath(p)) for p in paths]
    shared = Path(os.path.commonpath([str(p.parent) for p in absolute]))
    for index, path in zip(indices, absolute):
        found[index] = Entry(found[index].path, path.relative_to(shared).as_posix())


def read(path: Path) -> bytes:
    """The bytes of a regular file, opened without following a link and without blocking on a
    FIFO; :class:`Refused` for anything else."""
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        raise Refused("it is gone (deleted while the batch ran?)") from None
    except OSError as err:
        raise GraderError(f"cannot read it ({err.strerror})") from None
    if stat.S_ISLNK(info.st_mode):
        raise Refused("it is a symbolic link, not a notebook file: hand in the file itself")
    if not stat.S_ISREG(info.st_mode):
        raise Refused("it is not a regular file")
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        if err.errno == errno.ELOOP:  # replaced by a link since it was looked at
            raise Refused("it is a symbolic link, not a notebook file") from None
        raise GraderError(f"cannot read it ({err.strerror})") from None
    try:
        info = os.fstat(fd)  # the file opened, not the name looked at a moment ago
        if not stat.S_ISREG(info.st_mode):
            raise Refused("it is not a regular file")
        if info.st_size > MAX_BYTES:
            raise Refused(f"it is {info.st_size / 2**20:.0f} MB, over the {MAX_BYTES >> 20} MB limit")
        chunks, size = [], 0
        while chunk := os.read(fd, 1 << 20):
            size += len(chunk)
            if size > MAX_BYTES:
                raise Refused(f"it is over the {MAX_BYTES >> 20} MB limit")
            chunks.append(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


class GraderError(Exception):
    """A submission the grader could not read for a reason of its own (not the student's)."""


MAX_CELLS = 5_000


@dataclasses.dataclass(frozen=True)
class Notebook:
    """A submission as the grader believes it: the code cells' sources, the written-answer
    cells and what its metadata claims, each checked; nothing else of the file survives."""

    code: tuple[str, ...]
    answer_cells: tuple[tuple[str, str], ...]  # (answer id, text) of the written-answer cells
    claimed: str | None  # the exercise its metadata names, when that is a known one

    def clean(self) -> bytes:
        """The notebook the worker runs: the code cells alone, no outputs, no metadata."""
        import nbformat

        nb = nbformat.v4.new_notebook(metadata={"kernelspec": {
            "display_name": "Python 3", "language": "python", "name": "python3"}})  # fmt: skip
        nb.cells = [nbformat.v4.new_code_cell(source, id=f"c{n}") for n, source in enumerate(self.code)]
        return nbformat.writes(nb).encode("utf-8")


def parse(data: bytes) -> Notebook:
    """The submission's cells, or :class:`Refused` naming the first thing that is not what a
    notebook holds (a cell that is not an object, a source that is not text, metadata that is
    not an object): every structural surprise is a refusal with a note, never a crash."""
    try:
        nb = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise Refused("it is not a notebook (not valid JSON)") from None
    if not isinstance(nb, dict) or not isinstance(nb.get("cells"), list):
        raise Refused("it is not a notebook (no list of cells)")
    if len(nb["cells"]) > MAX_CELLS:
        raise Refused(f"it has {len(nb['cells'])} cells, over the {MAX_CELLS} a notebook may have")
    meta = nb.get("metadata", {})
    if not isinstance(meta, dict):
        raise Refused("it is not a notebook (its metadata is not an object)")
    code, answers = [], []
    for number, cell in enumerate(nb["cells"], start=1):
        if not isinstance(cell, dict):
            raise Refused(f"cell {number} is not a notebook cell (not an object)")
        kind, cell_meta = cell.get("cell_type"), cell.get("metadata", {})
        if kind not in ("code", "markdown", "raw"):
            raise Refused(f"cell {number} has no known cell_type")
        if not isinstance(cell_meta, dict):
            raise Refused(f"cell {number}'s metadata is not an object")
        source = cell.get("source", "")
        if isinstance(source, list) and all(isinstance(line, str) for line in source):
            source = "".join(source)
        if not isinstance(source, str):
            raise Refused(f"cell {number}'s source is not text")
        if kind == "code":
            code.append(source)
        elif kind == "markdown":
            tag = cell_meta.get("raytrace")
            answer_id = tag.get("answer") if isinstance(tag, dict) else None
            if isinstance(answer_id, str):
                answers.append((answer_id, source))
    claimed = None
    if isinstance(meta.get("raytrace"), dict):
        name = meta["raytrace"].get("exercise")
        claimed = name if isinstance(name, str) and name in EXERCISES else None
    return Notebook(tuple(code), tuple(answers), claimed)


def digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def exercise_of(nb: Notebook, entry: Entry, given: str | None) -> tuple[str | None, list[str]]:
    """``(exercise, notes)``: the instructor's ``given`` wins; the notebook's own metadata is only
    believed when it names a known exercise; then the file name."""
    notes = []
    from_name = _from_file_name(entry.name)
    if given is not None:
        for label, found in (("its metadata", nb.claimed), ("its file name", from_name)):
            if found is not None and found != given:
                notes.append(f"graded as {given} (as asked), though {label} says {found}")
                break
        return given, notes
    return nb.claimed or from_name, notes


def _from_file_name(name: str) -> str | None:
    stem = Path(name).stem.lower()
    for exercise in EXERCISES:
        if exercise in stem:
            return exercise
    match = re.match(r"^(?:ex(?:ercise)?[-_ ]?)?0?([1-9])(?:\D|$)", stem)
    if match:
        for exercise in EXERCISES:
            if int(exercise[:2]) == int(match.group(1)):
                return exercise
    return None


# --- who handed it in ----------------------------------------------------------------------------


class RosterError(ValueError):
    """A roster file that cannot be used (names the line)."""


def read_roster(path: Path) -> list[tuple[str, str]]:
    """``[(pattern, student_id), ...]`` from a CSV of two columns: a file or folder pattern
    (``fnmatch``, matched against the path relative to the submissions folder, or its first
    folder) and the student's id. A first row ``pattern,student_id`` is a header."""
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        for number, row in enumerate(csv.reader(f), start=1):
            if not row or not "".join(row).strip() or row[0].startswith("#"):
                continue
            if len(row) != 2:
                raise RosterError(f"{path}:{number}: expected 2 columns (pattern, student id)")
            pattern, student = (cell.strip() for cell in row)
            if number == 1 and (pattern.lower(), student.lower()) in (
                ("pattern", "student_id"), ("path", "id"), ("pattern", "id"),
            ):  # fmt: skip
                continue
            if not pattern or not student:
                raise RosterError(f"{path}:{number}: empty pattern or student id")
            rows.append((pattern, student))
    return rows


def student_of(entry: Entry, roster: list[tuple[str, str]] | None) -> str | None:
    """The roster's id for ``entry``, or None; without a roster, the relative path itself."""
    if roster is None:
        return entry.name.removesuffix(".ipynb")
    first = entry.name.split("/", 1)[0]
    for pattern, student in roster:
        if fnmatch.fnmatchcase(entry.name, pattern) or fnmatch.fnmatchcase(first, pattern):
            return student
    return None


def file_names(ids: list[str]) -> list[str]:
    """A distinct, safe file name for each id (``a/hw`` -> ``a__hw``; clashes get a suffix)."""
    out, used = [], set()
    for student in ids:
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", student.replace("/", "__")).strip("._") or "anon"
        name, n = base[:120], 1
        while name.lower() in used:
            n += 1
            name = f"{base[:110]}-{n}"
        used.add(name.lower())
        out.append(name)
    return out
