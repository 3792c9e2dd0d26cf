"""Canvas: read a gradebook export as the roster, and write the same file back with a column filled.

An instructor exports the gradebook (Grades, Export) and downloads the assignment's submissions
(Submissions, Download Submissions). ``raytrace grade SUBMISSIONS --roster EXPORT.csv`` then

* reads the export as Canvas writes it (``lib/gradebook_exporter.rb``): a header row
  ``Student, ID, [SIS User ID,] SIS Login ID, [Integration ID, Root Account,] Section``, then
  custom columns and one column per assignment, titled ``Title (assignment id)``, then
  read-only totals; an optional row of ``Manual Posting`` marks; a ``    Points Possible``
  row; one row per student (a test student last). A byte-order mark and a semicolon delimiter
  (some locales) are read too;
* matches each downloaded file to a student by the Canvas user id its name carries: Canvas
  names them ``<name>_[LATE_]<user id>_<file id>_<original name>`` (``lib/content_zipper.rb``);
  two files of one student are both graded and the later (higher file id) counts;
* writes ``OUT/<the export's file name>``: the export's student columns and its ``Points
  Possible`` row, with one assignment column, named exactly as the export names it, holding
  each student's score (written answers' marks included). A student who handed nothing in,
  or whose submission the grader could not grade, keeps an empty cell: never a zero that was
  not earned. Canvas imports it as it imports its own exports (the importer matches students
  by ``ID``).

Which column: ``--canvas-column "Title (id)"``, else the one assignment column whose title
names the exercise (``01-camera-basis``, or its words, ``camera basis``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import re
from pathlib import Path

from .sanitize import spreadsheet_cell

STUDENT_COLUMNS = ("Student", "ID", "SIS User ID", "SIS Login ID", "Integration ID", "Root Account",
                   "Section")  # fmt: skip
READ_ONLY = re.compile(r"(Current|Final|Unposted|Override) (Score|Points|Grade)")
ASSIGNMENT = re.compile(r"^(.*)\s\((\d+)\)$")
# <name>_[LATE_]<user id>_<file id>_<original file name>
FILE_NAME = re.compile(r"_(?:LATE_)?(\d+)_(\d+)_(.+)$", re.IGNORECASE)


class CanvasError(ValueError):
    """An export that is not a Canvas gradebook, or a column that cannot be chosen."""


@dataclasses.dataclass
class Gradebook:
    """A Canvas gradebook export, as read."""

    path: Path
    header: list[str]
    identity: int  # how many leading columns describe the student (up to Section)
    points_row: list[str] | None
    students: list[list[str]]  # each student's row
    delimiter: str = ","

    @property
    def assignments(self) -> list[str]:
        """The assignment columns (``Title (id)``), in the export's order."""
        return [h for h in self.header[self.identity:] if ASSIGNMENT.match(h) and not READ_ONLY.search(h)]

    def ids(self) -> dict[str, list[str]]:
        """``{Canvas user id: the student's row}``."""
        return {row[1].strip(): row for row in self.students if len(row) > 1 and row[1].strip()}

    def column_for(self, exercise: str | None, chosen: str | None = None) -> str:
        """The assignment column to fill: ``chosen`` (it must be one), else the only one whose
        title names ``exercise``."""
        names = self.assignments
        if chosen is not None:
            if chosen not in names:
                raise CanvasError(f"--canvas-column {chosen!r} is not an assignment column of "
                                  f"{self.path.name}; its assignments: {', '.join(names) or 'none'}")  # fmt: skip
            return chosen
        if exercise is None:
            raise CanvasError("which assignment? pass --exercise (or --canvas-column)")
        words = " ".join(re.sub(r"[^a-z0-9]+", " ", exercise.lower()).split()[1:])
        found = [n for n in names if exercise.lower() in n.lower()
                 or (words and words in " ".join(re.sub(r"[^a-z0-9]+", " ", n.lower()).split()))]  # fmt: skip
        if len(found) != 1:
            which = "none" if not found else "several"
            raise CanvasError(f"{which} of the assignment columns of {self.path.name} name "
                              f"{exercise}; pick one with --canvas-column: {', '.join(names)}")  # fmt: skip
        return found[0]


def is_gradebook(path: Path) -> bool:
    """True when ``path`` starts like a Canvas gradebook export (``Student,ID,...``)."""
    try:
        first = path.read_text(encoding="utf-8-sig").split("\n", 1)[0]
    except (OSError, UnicodeDecodeError):
        return False
    return bool(re.match(r'^"?(Student|LastName)"?\s*[,;]', first))


def read(path: Path) -> Gradebook:
    """A gradebook export (:class:`CanvasError` naming what is not Canvas's format)."""
    text = Path(path).read_text(encoding="utf-8-sig")
    first = text.split("\n", 1)[0]
    delimiter = ";" if first.count(";") > first.count(",") else ","
    rows = [row for row in csv.reader(io.StringIO(text), delimiter=delimiter) if any(c.strip() for c in row)]
    if not rows or len(rows[0]) < 4 or "Student" not in rows[0][0] or "ID" not in rows[0][1]:
        raise CanvasError(f"{path}: not a Canvas gradebook export (its first row should begin "
                          "Student, ID, ...)")  # fmt: skip
    header = rows[0]
    try:
        identity = next(i for i, h in enumerate(header) if h.strip() == "Section") + 1
    except StopIteration:
        raise CanvasError(f"{path}: no Section column (Canvas exports one after the student's ids)") from None
    points, students = None, []
    for row in rows[1:]:
        if row[0].strip() == "Points Possible":
            points = row
        elif all(re.fullmatch(r"\s*(Muted|Manual Posting.*)?\s*", c, re.IGNORECASE) for c in row):
            continue  # the row that marks manually posted assignments
        else:
            students.append(row + [""] * (len(header) - len(row)))
    return Gradebook(Path(path), header, identity, points, students, delimiter)


def user_id_of(name: str, known: set[str]) -> str | None:
    """The Canvas user id in a downloaded submission's file ``name``: the first
    ``_<user id>_<file id>_`` whose user id is a student of the gradebook."""
    base = Path(name).name
    for match in re.finditer(r"_(?:LATE_)?(\d+)_(\d+)_", base, re.IGNORECASE):
        if match.group(1) in known:
            return match.group(1)
    return None


def file_id_of(name: str) -> int:
    match = FILE_NAME.search(Path(name).name)
    return int(match.group(2)) if match else -1


def write(book: Gradebook, column: str, scores: dict[str, float | int | None], out: Path) -> Path:
    """``out/<the export's name>``: the student columns, the Points Possible row and ``column``
    with ``scores[user id]`` (None or missing: an empty cell)."""
    index = book.header.index(column)
    keep = list(range(book.identity)) + [index]
    buffer = io.StringIO()
    writer = csv.writer(buffer, delimiter=book.delimiter, lineterminator="\n")
    writer.writerow([book.header[i] for i in keep])
    if book.points_row is not None:
        writer.writerow([(book.points_row[i] if i < len(book.points_row) else "") for i in keep])
    for row in book.students:
        user = row[1].strip()
        score = scores.get(user)
        cells = [spreadsheet_cell(row[i]) if i != 1 else row[i] for i in keep[:-1]]
        writer.writerow([*cells, "" if score is None else _number(score)])
    path = Path(out) / book.path.name
    from ..files import write_atomic

    write_atomic(path, buffer.getvalue().encode("utf-8"))
    return path


def _number(score: float) -> str:
    return str(int(score)) if float(score).is_integer() else f"{score:.2f}"
