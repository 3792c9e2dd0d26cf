"""Canvas's gradebook import rules, as its importer applies them (``lib/gradebook_importer.rb``),
for testing files meant for it: ``read(text, export)`` returns ``{user id: {assignment id:
grade}}`` or raises ``Rejected`` naming the rule a file breaks."""

from __future__ import annotations

import csv
import io
import re

STUDENT_INFO = ("Student", "ID", "SIS User ID", "SIS Login ID", "Integration ID", "Root Account", "Section")
NON_ASSIGNMENT = re.compile(
    "Current Score|Current Points|Current Grade|Final Score|Final Points|Final Grade|"
    "Override Score|Override Grade"
)
TITLE_AND_ID = re.compile(r"\A(.*)\s\((\d+)\)\Z")


class Rejected(ValueError):
    """Canvas would refuse the file, or import something else than meant."""


def _delimiter(text: str) -> str:
    counts = {}
    for sep in (";", ","):
        lines = text.splitlines()[:3]
        sizes = {len(next(csv.reader([line], delimiter=sep))) for line in lines}
        counts[sep] = next(iter(sizes)) if len(sizes) == 1 else 0
    return ";" if counts[";"] > counts[","] else ","


def read(text: str, known_users: set[str], known_assignments: set[str]) -> dict[str, dict[str, str]]:
    text = text.removeprefix("\ufeff")
    rows = [r for r in csv.reader(io.StringIO(text), delimiter=_delimiter(text))
            if not re.fullmatch(r"[;, ]*", ",".join(r))]  # fmt: skip
    header = rows[0]
    if not (len(header) > 3 and "Student" in header[0] and "ID" in header[1]):
        raise Rejected("Invalid header row: it must begin Student, ID")
    info = 3
    if re.search(r"SIS\s+Login\s+ID", header[2]):
        info += 1
    elif re.search(r"SIS\s+User\s+ID", header[2]) and re.search(r"SIS\s+Login\s+ID", header[3]):
        info += 2 + (1 if re.search(r"Integration\s+ID", header[4]) else 0)
        info += 1 if re.search(r"Root\s+Account", header[info - 1]) else 0
    if "Section" not in header[info - 1]:
        raise Rejected("Invalid header row: no Section column after the student's ids")
    assignments = {}
    for index, title in enumerate(header[info:], start=info):
        if NON_ASSIGNMENT.search(title):
            continue
        match = TITLE_AND_ID.match(title)
        if not match or match.group(2) not in known_assignments:
            raise Rejected(f"column {title!r} would create a new assignment")
        assignments[index] = match.group(2)
    grades: dict[str, dict[str, str]] = {}
    for row in rows[1:]:
        if "Points Possible" in row[0]:
            continue
        if all(re.fullmatch(r"\s*(Muted|Manual Posting.*)?\s*", c, re.IGNORECASE) for c in row if c):
            continue
        user = row[1].strip()
        if user not in known_users:
            raise Rejected(f"a row whose ID {user!r} is no student of the course")
        cells = {}
        for index, assignment in assignments.items():
            grade = row[index].strip() if index < len(row) else ""
            if re.fullmatch(r"-?[0-9.,]+%?", grade):
                parts = re.split(r"[,.]", grade)
                grade = parts[-1] if len(parts) == 1 else "".join(parts[:-1]) + "." + parts[-1]
            elif grade not in ("", "EX"):
                raise Rejected(f"the grade {grade!r} of {user} is not a number")
            cells[assignment] = grade
        grades[user] = cells
    return grades
