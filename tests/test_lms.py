"""The paths grades take to an LMS: a Canvas gradebook export as the roster and written back,
marks for the written answers merged into every total, without grading anything again."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import pytest
from canvas_rules import Rejected
from canvas_rules import read as canvas_import

from raytrace.grading import batch, canvas, grader, marks, reports

ROOT = Path(__file__).resolve().parents[1]
HOSTILE = [sys.executable, str(Path(__file__).with_name("hostile_worker.py"))]
# A gradebook export exactly as Canvas writes one (lib/gradebook_exporter.rb): a byte-order mark,
# SIS columns, a custom column, a row marking a manually posted assignment, the Points Possible
# row, a name starting with "=" written as Canvas quotes it, and the test student last.
EXPORT = (
    "\ufeffStudent,ID,SIS User ID,SIS Login ID,Section,Notes,Exercise 1: the camera basis (4401),"
    "Exercise 2: field of view (4402),Current Points,Final Points,Current Score,"
    "Unposted Current Score,Final Score,Unposted Final Score\n"
    ",,,,,,Manual Posting,,,,,,,\n"
    "    Points Possible,,,,,,12.00,14.00,(read only),(read only),(read only),(read only),"
    "(read only),(read only)\n"
    '"Doe, Jane",1234,S001,jdoe,Section A,,,9.00,9.00,9.00,34.62,34.62,34.62,34.62\n'
    '"=""=Evil, Eve""",2345,S002,eve,Section A,,,,0.00,0.00,,,0.00,0.00\n'
    '"Roe, Rick",3456,S003,rroe,Section B,,5.00,,5.00,5.00,41.67,41.67,19.23,19.23\n'
    '"Student, Test",9999,,b1c2d3e4,Section A,,,,0.00,0.00,,,0.00,0.00\n'
)
USERS = {"1234", "2345", "3456", "9999"}


def options(mode: str) -> grader.Options:
    return grader.Options(sandbox=None, timeout=2.0, submission_seconds=20.0,
                          worker=[*HOSTILE, mode], exercise="01")  # fmt: skip


def _class(tmp_path: Path) -> tuple[Path, Path]:
    """Canvas's bulk download (``<name>_[LATE_]<user id>_<file id>_<file>``) and the export."""
    folder = tmp_path / "submissions"
    folder.mkdir()
    notebook = (ROOT / "exercises" / "01-camera-basis.ipynb").read_text()
    for name in ("doejane_1234_555001_01-camera-basis.ipynb",
                 "doejane_1234_555009_01-camera-basis-1.ipynb",  # a later file of Jane's
                 "evileve_LATE_2345_555002_hw_1_2.ipynb",
                 "someone_7777_555003_hw.ipynb"):  # fmt: skip  (not in the course)
        (folder / name).write_text(notebook)
    export = tmp_path / "2026-12-21T1200_Grades-RAY101.csv"
    export.write_text(EXPORT, encoding="utf-8")
    return folder, export


def test_a_canvas_export_is_the_roster_and_comes_back_filled_for_canvas_to_import(tmp_path):
    folder, export = _class(tmp_path)
    out = tmp_path / "grades"
    subs, written = batch.grade_folder([str(folder)], out, options("honest-zero"), roster=export,
                                       jobs=1)  # fmt: skip
    by = {s.name: s for s in subs}
    assert by["doejane_1234_555001_01-camera-basis.ipynb"].student == "Doe, Jane (1234)"
    assert by["someone_7777_555003_hw.ipynb"].student.startswith("unknown:")
    assert "superseded by a later file" in " ".join(by["doejane_1234_555001_01-camera-basis.ipynb"].notes)
    back = written["canvas"]
    assert back == out / export.name
    text = back.read_text(encoding="utf-8")
    grades = canvas_import(text, USERS, {"4401", "4402"})  # Canvas's own rules accept it
    assert grades["1234"] == {"4401": "0"} and grades["2345"] == {"4401": "0"}  # earned zeros
    assert grades["3456"] == {"4401": ""} and grades["9999"] == {"4401": ""}  # handed nothing in
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section",
                       "Exercise 1: the camera basis (4401)"]  # fmt: skip  (that column alone)
    assert rows[1][0] == "    Points Possible" and rows[1][-1] == "12.00"
    assert rows[3][0].startswith("'=")  # a name Canvas quoted as a formula stays text


def test_a_grader_failure_leaves_the_canvas_cell_empty_never_a_zero(tmp_path):
    folder, export = _class(tmp_path)
    _, written = batch.grade_folder([str(folder)], tmp_path / "g", options("never-starts"),
                                    roster=export, jobs=1)  # fmt: skip
    grades = canvas_import(written["canvas"].read_text(), USERS, {"4401", "4402"})
    assert grades["1234"] == {"4401": ""} and grades["2345"] == {"4401": ""}


def test_the_canvas_rules_refuse_what_canvas_refuses():
    """The test's stand-in for Canvas's importer is itself tested: it refuses the old canvas.csv
    (no ID column, '(12)' read as an assignment id) and a grade that is not a number."""
    old = "Student ID,Total (12),camera_basis (12)\njane,3,3\n"
    with pytest.raises(Rejected, match="header"):
        canvas_import(old, USERS, {"4401"})
    bad = "Student,ID,SIS Login ID,Section,Exercise 1 (4401)\nJane,1234,jdoe,A,'=1+1\n"
    with pytest.raises(Rejected, match="not a number"):
        canvas_import(bad, USERS, {"4401"})
    with pytest.raises(Rejected, match="new assignment"):
        canvas_import("Student,ID,SIS Login ID,Section,Total (12)\nJane,1234,jdoe,A,3\n", USERS, {"4401"})


def test_the_column_is_the_one_naming_the_exercise_or_the_one_asked_for(tmp_path):
    _, export = _class(tmp_path)
    book = canvas.read(export)
    assert book.assignments == ["Exercise 1: the camera basis (4401)", "Exercise 2: field of view (4402)"]
    assert book.column_for("01-camera-basis") == "Exercise 1: the camera basis (4401)"
    assert book.column_for("02-field-of-view", "Exercise 2: field of view (4402)").endswith("(4402)")
    with pytest.raises(canvas.CanvasError, match="--canvas-column"):
        book.column_for("04-get-ray")
    with pytest.raises(canvas.CanvasError, match="not an assignment column"):
        book.column_for("01-camera-basis", "Current Score")
    semicolons = tmp_path / "semi.csv"  # the export of a locale that separates with ';'
    semicolons.write_text(EXPORT.replace(",", ";").replace('"Doe; Jane"', '"Doe, Jane"'))
    assert canvas.read(semicolons).ids().keys() == USERS


def test_marks_for_written_answers_merge_into_every_total_without_grading_again(tmp_path):
    folder, export = _class(tmp_path)
    out = tmp_path / "grades"
    batch.grade_folder([str(folder)], out, options("honest-zero"), roster=export, jobs=1)
    template = list(csv.DictReader(io.StringIO((out / "marks.csv").read_text())))
    assert {r["answer"] for r in template} == {"why-v-is-unit"} and len(template) == 4
    rows = [dict(r) for r in template]
    for r in rows:
        if r["submission"].startswith("doejane_1234_555009"):
            r.update(points="2", comment="right: both unit and perpendicular")
    filled = out / "marks.csv"
    with open(filled, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=marks.COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    # the resumed run grades nothing again: a worker that would fail to start proves it
    subs, written = batch.grade_folder([str(folder)], out, options("never-starts"), roster=export,
                                       resume=True, marks_file=filled, jobs=1)  # fmt: skip
    assert all(s.status == "graded" for s in subs)
    jane = next(s for s in subs if s.name.startswith("doejane_1234_555009"))
    assert jane.total == 2 and jane.total_max == jane.max_score + 2
    feedback = (out / "feedback" / "Doe_Jane_1234-2.txt").read_text()  # Jane's second file
    assert feedback.startswith(jane.name)
    assert "mark: 2 / 2: right: both unit and perpendicular" in feedback
    summary = {r["submission"]: r for r in csv.DictReader(io.StringIO(written["csv"].read_text()))}
    assert summary[jane.name]["total"] == "2" and summary[jane.name]["mark:why-v-is-unit"] == "2"
    results = reports.gradescope_results(jane)
    assert results["score"] == 2
    assert {"name": "written answer: why-v-is-unit", "score": 2, "max_score": 2,
            "output": "right: both unit and perpendicular", "visibility": "visible"} in results["tests"]
    grades = canvas_import(written["canvas"].read_text(), USERS, {"4401", "4402"})
    assert grades["1234"] == {"4401": "2"}
    assert (out / "marks.csv").read_text() == filled.read_text()  # the instructor's file kept


def test_a_marks_file_that_cannot_be_used_names_its_line(tmp_path):
    bad = tmp_path / "marks.csv"
    bad.write_text("submission,student,answer,max_points,points,comment\na.ipynb,a,why,2,3,\n")
    with pytest.raises(marks.MarksError, match="marks.csv:2: points 3 is not between 0 and"):
        marks.read(bad)
    bad.write_text("submission,student,answer,max_points,points,comment\na.ipynb,a,why,2,lots,\n")
    with pytest.raises(marks.MarksError, match="marks.csv:2: points 'lots' is not a number"):
        marks.read(bad)
    bad.write_text("name,points\n")
    with pytest.raises(marks.MarksError, match="marks.csv:1: expected the columns"):
        marks.read(bad)


def test_the_cli_takes_a_canvas_export_and_refuses_a_column_it_cannot_choose(tmp_path, capsys):
    from raytrace import cli

    folder, export = _class(tmp_path)
    code = cli.main(["grade", str(folder), "--roster", str(export), "--exercise", "04",
                     "--out", str(tmp_path / "g"), "--no-sandbox"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "--roster:" in err and "--canvas-column" in err
    assert not (tmp_path / "g").exists()
    json.dumps(err)  # one line, no trace
    assert len(err.strip().splitlines()) == 1
