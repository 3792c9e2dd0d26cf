"""``raytrace gradescope-kit NN --out KIT.zip``: the autograder a Gradescope assignment uploads.

The zip holds, at its top as Gradescope requires:

* ``setup.sh``: run once, as root, when Gradescope builds the image. It finds a Python that
  raytrace supports (3.11 or newer), else installs ``python3.12`` or ``python3.11`` and its
  venv module from the image's own apt sources, makes a venv in ``/opt/raytrace-venv``,
  installs the wheel with the ``grade`` extra under the course pin (so the grades' random
  streams are the notebooks'), and makes the grader's package and the kit unreadable to other
  users (uid mode runs each submission as one). ``tests/course/gradescope_kit.py`` runs it in
  a minimal Debian 12 root filesystem, which has no Python until it installs one;
* ``run_autograder``: grades ``/autograder/submission`` into ``/autograder/results`` with the
  defences of ``sandbox.py`` (a namespace where the container allows one, else a user of its
  own), under a time budget that fits Gradescope's limit;
* ``course.txt``: the course pin, and ``raytrace-VERSION-py3-none-any.whl``: the library, its
  checks and references, and no exercise source (no solution is in the image);
* for an exercise of an instructor's folder (``--exercises DIR``, ``docs/authoring.md``) also
  ``course/checks/``: that folder's checks modules and nothing else of it (not its sources).
  setup.sh copies them to ``/opt/raytrace-course``, readable by root alone, and
  run_autograder registers them with ``--exercises``.

The wheel is made from the installed package itself (so an instructor with only the wheel can
make a kit too): the package's files, its metadata, entry points and licence.
"""

from __future__ import annotations

import base64
import hashlib
import importlib.metadata
import io
import zipfile
from pathlib import Path

from .registry import FROM_FOLDERS
from .registry import exercise as exercise_questions

SETUP = r"""#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder's image.
set -euo pipefail
cd "$(dirname "$0")"
export DEBIAN_FRONTEND=noninteractive
usable() { "$1" -c 'import ensurepip, sys, venv; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; }
find_python() {
    for name in python3.13 python3.12 python3.11 python3; do
        path=$(command -v "$name" || true)
        if [ -n "$path" ] && usable "$path"; then PY=$path; return 0; fi
    done
    return 1
}
PY=""
if ! find_python; then
    # Ubuntu 22.04's python3 is 3.10: bring 3.12 or 3.11 (and their venv module) from apt.
    apt-get update -q
    for version in 3.12 3.11; do
        if apt-get install -y -q "python$version" "python$version-venv" && find_python; then break; fi
    done
    if [ -z "$PY" ]; then apt-get install -y -q python3 python3-venv && find_python || true; fi
fi
if [ -z "$PY" ]; then
    echo "setup.sh: no Python 3.11 or newer here, and apt could not install one" >&2
    exit 1
fi
echo "setup.sh: grading with $("$PY" --version) from $PY"
"$PY" -m venv /opt/raytrace-venv
/opt/raytrace-venv/bin/python -m pip install --quiet --no-cache-dir --upgrade pip
/opt/raytrace-venv/bin/python -m pip install --quiet --no-cache-dir -c course.txt "./@WHEEL@[grade]"
# What a submission must not read: the grader's package (its checks and references) and the kit.
package=$(/opt/raytrace-venv/bin/python -c 'import pathlib, raytrace; print(pathlib.Path(raytrace.__file__).parent)')
chmod 700 "$package" "$(pwd)"
if [ -d course/checks ]; then  # an instructor's own exercise: its checks, root's alone
    rm -rf /opt/raytrace-course && mkdir -m 700 /opt/raytrace-course
    cp -R course/checks /opt/raytrace-course/checks && chmod -R go-rwx /opt/raytrace-course
    /opt/raytrace-venv/bin/python -c 'from raytrace.grading import registry; print("setup.sh: course exercises", *registry.add_folder("/opt/raytrace-course"))'
fi
/opt/raytrace-venv/bin/raytrace grade --help > /dev/null
echo "setup.sh: raytrace @VERSION@ ready for exercise @EXERCISE@"
"""

RUN = r"""#!/usr/bin/env bash
# Gradescope runs this for every submission: grade the notebook in /autograder/submission into
# /autograder/results/results.json (a zero the student earned is written with its reason; a
# failure of the grader's own writes nothing, so Gradescope reports it instead of a zero).
cd /
exec /opt/raytrace-venv/bin/raytrace grade --gradescope /autograder/submission \
    --out /autograder/results --exercise @EXERCISE@ --timeout @TIMEOUT@ \
    --submission-timeout @BUDGET@@COURSE@
"""


def wheel_bytes() -> tuple[str, bytes]:
    """``(file name, bytes)`` of a wheel of the installed raytrace: its package folder (no
    caches), METADATA, entry points and licences, and a RECORD of them all."""
    import raytrace

    dist = importlib.metadata.distribution("raytrace")
    version = dist.version
    info = f"raytrace-{version}.dist-info"
    package = Path(raytrace.__file__).resolve().parent
    files: dict[str, bytes] = {}
    for path in sorted(package.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
            files[f"raytrace/{path.relative_to(package).as_posix()}"] = path.read_bytes()
    metadata = dist.read_text("METADATA") or dist.read_text("PKG-INFO")  # a wheel's, an egg's
    if not metadata or "\nName: raytrace" not in "\n" + metadata:
        raise RuntimeError("no metadata for the installed raytrace (is it installed with pip?)")
    files[f"{info}/METADATA"] = metadata.encode()
    files[f"{info}/WHEEL"] = (b"Wheel-Version: 1.0\nGenerator: raytrace gradescope-kit\n"
                              b"Root-Is-Purelib: true\nTag: py3-none-any\n")  # fmt: skip
    entry_points = dist.read_text("entry_points.txt")
    if entry_points:
        files[f"{info}/entry_points.txt"] = entry_points.encode()
    for located in dist.files or ():
        if str(located).startswith(f"{info}/licenses/"):
            files[str(located)] = Path(located.locate()).read_bytes()
    record = [f"{name},sha256={_digest(data)},{len(data)}" for name, data in files.items()]
    files[f"{info}/RECORD"] = ("\n".join([*record, f"{info}/RECORD,,"]) + "\n").encode()
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as wheel:
        for name, data in files.items():
            wheel.writestr(_entry(name), data)
    return f"raytrace-{version}-py3-none-any.whl", out.getvalue()


def _fill(script: str, **values: str) -> str:
    """``script`` with each ``@NAME@`` replaced (shell scripts are full of braces)."""
    for name, value in values.items():
        script = script.replace(f"@{name}@", value)
    return script


def _digest(data: bytes) -> str:
    return base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def _entry(name: str, mode: int = 0o644) -> zipfile.ZipInfo:
    entry = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))  # the same kit, the same bytes
    entry.external_attr = (0o100000 | mode) << 16
    entry.compress_type = zipfile.ZIP_DEFLATED
    return entry


def build(exercise: str, out: Path, *, timeout: float = 60, budget: float = 540) -> Path:
    """Write the kit for ``exercise`` to ``out`` (a .zip); ``budget`` is one submission's most,
    in seconds (Gradescope's default limit is 600, the image's start included)."""
    from .. import versions
    from ..files import write_atomic
    name = exercise_questions(exercise)[0].exercise
    course = {}  # an instructor's exercise: the checks folder it was registered from
    if name in FROM_FOLDERS:
        checks = Path(FROM_FOLDERS[name].__file__).resolve().parent
        for path in sorted(checks.rglob("*.py")):
            if "__pycache__" not in path.parts:
                course[f"course/checks/{path.relative_to(checks).as_posix()}"] = path.read_bytes()
    wheel, data = wheel_bytes()
    version = importlib.metadata.version("raytrace")
    parts = {
        "setup.sh": (_fill(SETUP, WHEEL=wheel, VERSION=version, EXERCISE=name), 0o755),
        "run_autograder": (_fill(RUN, EXERCISE=name, TIMEOUT=f"{timeout:g}", BUDGET=f"{budget:g}",
                                 COURSE=" \\\n    --exercises /opt/raytrace-course" if course else ""),
                           0o755),
        "course.txt": (versions.pin_file().read_text(encoding="utf-8"), 0o644),
    }
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as kit:
        for entry, (text, mode) in parts.items():
            kit.writestr(_entry(entry, mode), text.encode())
        kit.writestr(_entry(wheel), data)
        for entry, text in course.items():
            kit.writestr(_entry(entry), text)
    write_atomic(Path(out), buffer.getvalue())
    return Path(out)
