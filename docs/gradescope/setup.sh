#!/usr/bin/env bash
# Gradescope runs this once when it builds the autograder image (Ubuntu, as root).
# Upload it with run_autograder in one zip; COURSE_REPO is your course's copy of raytrace.
set -euo pipefail
COURSE_REPO="${COURSE_REPO:-https://github.com/raytrace-course/raytrace}"
apt-get update -q
apt-get install -y -q python3 python3-venv python3-pip git
python3 -m venv /opt/raytrace
git clone --depth 1 "$COURSE_REPO" /opt/raytrace-src
# The course pin keeps the random streams (and so the grades) the same as in the notebooks.
if [ -f /opt/raytrace-src/constraints/course.txt ]; then
    /opt/raytrace/bin/pip install -c /opt/raytrace-src/constraints/course.txt "/opt/raytrace-src[grade]"
else
    /opt/raytrace/bin/pip install "/opt/raytrace-src[grade]"
fi
