#!/usr/bin/env bash
# The course guide's local path (docs/course.md), end to end: handouts, students' work, grading
# with a Canvas gradebook export, marks for the written answers, the file Canvas imports.
#   docs/course/local-path.sh WORKDIR [SOURCES]
# WORKDIR is made; SOURCES is the course's exercise sources (default: this checkout's).
# tests/test_course.py runs it; every command below is one the guide tells an instructor to type.
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
work=$1
sources=${2:-$here/exercises/source}
raytrace=${RAYTRACE:-raytrace}
mkdir -p "$work"
cd "$work"

# 1. The handouts: the student notebooks, installing raytrace from where the course keeps it.
$raytrace exercises --source "$sources" --out handouts \
    --install-source "https://example.org/ray101/raytrace-0.1.0-py3-none-any.whl" \
    --solutions solutions

# 2. The students' work, as Canvas's "Download Submissions" names it:
#    <name>_<user id>_<file id>_<file>. Jane hands in the solution, Rick the blank handout.
mkdir -p submissions
cp solutions/01-camera-basis.ipynb submissions/doejane_1234_900001_01-camera-basis.ipynb
cp handouts/01-camera-basis.ipynb submissions/roerick_3456_900002_01-camera-basis.ipynb

# 3. The gradebook, as Canvas's Grades > Export writes it.
cat > gradebook.csv <<'CSV'
Student,ID,SIS User ID,SIS Login ID,Section,Exercise 1: the camera basis (4401),Current Score,Final Score
    Points Possible,,,,,12.00,(read only),(read only)
"Doe, Jane",1234,S001,jdoe,Section A,,,
"Roe, Rick",3456,S003,rroe,Section A,,,
"Poe, Ann",5678,S004,apoe,Section A,,,
CSV

# 4. Grade: scores, feedback per student, the summaries, marks.csv, and gradebook.csv filled.
$raytrace grade submissions --roster gradebook.csv --exercise 01 --out grades --timeout 60

# 5. Mark the written answers: fill points and comments in grades/marks.csv (here, Jane's),
#    then write the reports again; nothing is graded again.
python3 - <<'PY'
import csv
rows = list(csv.DictReader(open("grades/marks.csv")))
for row in rows:
    if row["submission"].startswith("doejane"):
        row.update(points="2", comment="yes: u and w are perpendicular unit vectors")
with open("grades/marks.csv", "w", newline="") as f:
    writer = csv.DictWriter(f, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
PY
$raytrace grade submissions --roster gradebook.csv --exercise 01 --out grades --timeout 60 \
    --resume --marks grades/marks.csv

# 6. grades/gradebook.csv is what Canvas imports (Grades > Import).
cat grades/gradebook.csv
