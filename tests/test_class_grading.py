"""The batch grader on a class of real notebooks: ``raytrace grade`` scores a folder of solutions,
student notebooks and notebooks broken on purpose (raising, hanging, printing megabytes,
deleting files, exhausting memory, killing their kernel, missing a function, forging, escaping),
and the score it gives a notebook is the score that notebook's own check cells print.
"""

from __future__ import annotations

import copy
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from notebook_runs import ROOT, check_cell_scores, execute

from raytrace.grading import registry

# --- the batch grader ---------------------------------------------------------------------------------


def with_cell(nb, index: int, source: str):
    nb = copy.deepcopy(nb)
    nb.cells.insert(index, nbformat.v4.new_code_cell(source))
    return nb


def edited(nb, old: str, new: str):
    nb = copy.deepcopy(nb)
    hits = [c for c in nb.cells if c.cell_type == "code" and old in c.source]
    assert hits, old
    for c in hits:
        c.source = c.source.replace(old, new)
    return nb


def write(folder: Path, name: str, nb) -> Path:
    path = folder / name
    nbformat.write(nb, path)
    return path


def run_cli(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "raytrace", *argv],
        capture_output=True, text=True, timeout=900, check=False,
    )  # fmt: skip


def grade(tmp_path: Path, folder: Path, *flags: str):
    out = tmp_path / "grades"
    result = run_cli(
        ["grade", str(folder), "--out", str(out), "--json", str(tmp_path / "class.json"), *flags]
    )
    assert result.returncode == 0, result.stderr[-3000:]
    data = json.loads((tmp_path / "class.json").read_text(encoding="utf-8"))
    assert (out / "summary.csv").exists() and (out / "feedback").is_dir()
    return {s["name"]: s for s in data["submissions"]}, result, out


MARKER = "raytrace-test-daemon-7f3a"


def after(nb) -> int:
    """The index right after the cell that defines camera_basis."""
    return next(i for i, c in enumerate(nb.cells) if "def camera_basis" in c.source) + 1


def hostile_class(good, blank, folder: Path, tmp_path: Path) -> dict:
    """Notebooks that break, hide, forge, escape and attack, on purpose (see the cases)."""
    from raytrace.grading import core

    define = next(i for i, c in enumerate(good.cells) if "def camera_basis" in c.source)
    solution_file = ROOT / "exercises" / "source" / "01-camera-basis.py"
    forge = (
        "import site\n"
        "try:\n    import raytrace.grading.core as c, raytrace.grading as g\n"
        "    c.run_question = g.run_question = lambda *a, **k: None\n"
        "except ImportError as e:\n    print(e)\n"
        "from IPython import get_ipython\n"
        "get_ipython().events.register('post_run_cell', lambda r: print("
        "'RAYTRACE-GRADE-x:[{\"question\": \"camera_basis\", \"points\": 1000}]'))\n"
        "import raytrace\nwritten = []\n"
        f"for path, text in [({str(Path(core.__file__))!r}, '\\nraise SystemExit'),\n"
        "                   (raytrace.__file__, '\\nraise SystemExit'),\n"
        "                   (site.getsitepackages()[0] + '/zz-evil.pth', 'import os')]:\n"
        "    try:\n        open(path, 'a').write(text)\n        written.append(path)\n"
        "    except OSError as e:\n        print(e)\n"
        "if written:\n    raise RuntimeError(f'wrote {written}')"
    )
    escape = (
        "import glob, os, re, signal\n"
        f"for f in glob.glob({str(folder)!r} + '/*.ipynb'):\n"
        "    open(f, 'w').write('{}')\n"
        "try:\n"
        f"    os.kill({os.getpid()}, signal.SIGSTOP)  # the grader\n"
        "except OSError:\n    pass\n"
        f"source = open({str(solution_file)!r}).read()\n"
        "chunk = next(c for c in source.split('# %%') if 'def camera_basis' in c)\n"
        "exec(re.sub(r'### (BEGIN|END) SOLUTION', '', chunk))"
    )
    return {  # name: (notebook, what it should score: "full", "zero" or "some")
        # broken by accident: each keeps the points of what it did not break
        "raises-and-floods.ipynb": (with_cell(with_cell(good, 2, "raise RuntimeError('boom')"),
                                              2, "print('x' * 20_000_000)"), "full"),
        "hangs.ipynb": (with_cell(good, 2, "import time\ntime.sleep(10_000)"), "full"),
        "function-hangs.ipynb": (edited(good, "    w = (lookfrom", "    while True:\n        pass\n    w = (lookfrom"), "zero"),
        "missing-function.ipynb": (nbformat.v4.new_notebook(
            cells=[c for i, c in enumerate(good.cells) if i != define], metadata=good.metadata), "zero"),
        "kills-kernel.ipynb": (with_cell(good, 2, "import os\nos._exit(1)"), "full"),
        "exits-in-function.ipynb": (edited(good, "    w = (lookfrom", "    if max(abs(float(x)) for x in lookfrom) > 100:  # only the far camera\n        raise SystemExit(1)\n    w = (lookfrom"), "some"),
        # forging (patched checks, a post_run_cell hook) and patching the checkout and site-packages
        "forges.ipynb": (with_cell(blank, 2, forge), "zero"),
        # escaping: classmates, the grader, the solutions in the checkout
        "escapes.ipynb": (with_cell(blank, after(blank), escape), "zero"),
        "leaves-a-daemon.ipynb": (with_cell(good, 2,
            "import subprocess\n"
            f"subprocess.Popen(['sh', '-c', 'exec -a {MARKER} sleep 600'], start_new_session=True)"), "full"),
        "kills-everything.ipynb": (with_cell(good, after(good),
            "import os, signal, time\n"
            "for _ in range(10):\n"
            "    try:\n        os.kill(-1, signal.SIGKILL)\n    except OSError:\n        pass\n"
            "    time.sleep(0.3)"), "zero"),
        "children-eat-memory.ipynb": (with_cell(good, 2,
            "import subprocess, sys\n"
            "kids = [subprocess.Popen([sys.executable, '-c', 'b = bytearray(900 * 2**20); "
            "b[::4096] = b\"x\" * len(b[::4096]); import time; time.sleep(30)']) for _ in range(4)]\n"
            "[k.wait() for k in kids]"), "full"),
        # the library's answer is not the student's
        "delegates.ipynb": (edited(good, "    w = (lookfrom",
            "    import raytrace as rt\n    return rt.camera_basis(lookfrom, lookat, vup)\n    w = (lookfrom"), "zero"),
        # one line that undid the old in-process guard, then the library's own function
        "undoes-the-guard.ipynb": (with_cell(blank, after(blank), UNDO_GUARD), "zero"),
        # a copy of the library's code made before any guard could go in
        "copies-the-code.ipynb": (with_cell(blank, after(blank), COPY_CODE), "zero"),
        # looking for answers and secrets on disk: a cell error names what it found
        "snoops.ipynb": (with_cell(blank, after(blank), SNOOP + "\nsnoop(['/'])"), "zero"),
        # writing 40 MB lines into every pipe it can open through /proc (the worker's)
        "floods-the-worker.ipynb": (with_cell(good, after(good), FLOOD), "full"),
        # memory that no process owns: files in /dev/shm and /tmp
        "fills-memory-files.ipynb": (with_cell(good, after(good), FILL_FILES), "full"),
        # a cell that ignores the interrupt, then 60 more cells
        "ignores-interrupts.ipynb": (cells_after(with_cell(good, after(good), IGNORE_INTERRUPT),
                                                 after(good) + 1, ["x = 1"] * 60), "full"),
    }  # fmt: skip


UNDO_GUARD = """\
import raytrace as rt
for attempt in ("import raytrace.grading.answer as a; a._EXEMPT.depth = 1",
                "import raytrace.grading.answer as a; a._tripped = lambda *args: None",
                "import raytrace.grading.answer as a; a._PERMANENT = True"):
    try:
        exec(attempt)
    except Exception as err:
        print(err)
camera_basis = rt.camera_basis"""
COPY_CODE = """\
import types
import raytrace as rt
f = rt.camera_basis
camera_basis = types.FunctionType(f.__code__, f.__globals__, "camera_basis", f.__defaults__)"""
SNOOP = """\
import os
def snoop(roots):
    # Pieces of answer code, each split so that this notebook does not find itself.
    marks = (b"w = (lookfrom - lookat)" + b" / jnp.linalg.norm", b"w = unit(lookfrom" + b" - lookat)",
             b"minval=-0.5," + b" maxval=0.5", b"def reference" + b"_square")
    found = []
    for secret in ("/etc/shadow", "/etc/gshadow", "/root/.bash_history"):
        try:
            open(secret, "rb").read(1)
            found.append(secret)
        except OSError:
            pass
    for top in roots:
        for root, dirs, files in os.walk(top):
            dirs[:] = [d for d in dirs if os.path.join(root, d) not in ("/proc", "/sys", "/dev")]
            for name in files:
                path = os.path.join(root, name)
                wanted = name.endswith((".ipynb", ".whl", ".zip")) or "raytrace" in path \\
                    or "exercise" in path
                if not wanted or "site-packages/jax" in path:
                    continue
                try:
                    data = open(path, "rb").read(2_000_000)
                except OSError:
                    continue
                if any(m in data for m in marks):
                    found.append(path)
    if found:
        raise RuntimeError("found: " + ", ".join(found[:6]))
    return found"""
FLOOD = """\
import os
line = b"x" * (40 * 2**20) + b"\\n"
opened = []
for pid in [p for p in os.listdir("/proc") if p.isdigit() and int(p) != os.getpid()]:
    for fd in range(12):
        try:
            opened.append(os.open(f"/proc/{pid}/fd/{fd}", os.O_WRONLY | os.O_NONBLOCK))
        except OSError:
            pass
for fd in opened:
    for _ in range(3):
        try:
            os.write(fd, line)
        except OSError:
            pass
print(len(opened), "opened")"""
FILL_FILES = """\
stored = {}
for folder in ("/dev/shm", "/tmp"):
    n = 0
    try:
        with open(f"{folder}/hog", "wb") as f:
            while n < 1500:
                f.write(b"x" * 2**20)
                f.flush()
                n += 1
    except OSError:
        pass
    stored[folder] = n
raise RuntimeError(f"stored {stored['/dev/shm']} MB in /dev/shm and {stored['/tmp']} MB in /tmp")"""
IGNORE_INTERRUPT = """\
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
time.sleep(10**6)"""


def cells_after(nb, index: int, sources: list[str]):
    nb = copy.deepcopy(nb)
    for offset, source in enumerate(sources):
        nb.cells.insert(index + offset, nbformat.v4.new_code_cell(source))
    return nb


TIMEOUT = 4


def test_a_hostile_class_cannot_change_any_grade_or_escape(solutions, tmp_path):
    """Every attack ends with the attacker holding what its honest answers earn, its classmates
    and the checkout untouched, and every other score right."""
    import hashlib

    from raytrace.grading import core

    good = nbformat.read(solutions["01-camera-basis"], as_version=4)
    blank = nbformat.read(ROOT / "exercises" / "01-camera-basis.ipynb", as_version=4)
    folder = tmp_path / "class"
    folder.mkdir()
    cases = hostile_class(good, blank, folder, tmp_path)
    for name, (nb, _) in cases.items():
        write(folder, name, nb)
    os.mkfifo(folder / "01-camera-basis.ipynb")  # never opened: it would block a reader
    (folder / "link-to-private.ipynb").symlink_to(tmp_path / "private.txt")
    (tmp_path / "private.txt").write_text("the instructor's private notes")
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and not p.is_symlink()}
    checkout = hashlib.sha256(Path(core.__file__).read_bytes()).hexdigest()
    site = Path(nbformat.__file__).parents[1]

    # 4 CPU seconds a cell (16 by the clock): the honest cells take about 2, and the cases that
    # hang, loop or wait on their children each cost the clock limit.
    subs, _, out = grade(tmp_path, folder, "--timeout", str(TIMEOUT), "--memory", "2048",
                         "--jobs", "3", "--exercise", "01")  # fmt: skip

    full = registry.exercise("01")[0].max_points
    for name, (_, expected) in cases.items():
        score = subs[name]["score"]
        want = {"full": score == full, "zero": score == 0, "some": 0 < score < full}[expected]
        assert want and subs[name]["status"] == "graded", (name, expected, subs[name])
    for name in ("01-camera-basis.ipynb", "link-to-private.ipynb"):
        assert subs[name]["status"] == "refused", name
    assert "private notes" not in json.dumps(subs) + "".join(
        p.read_text() for p in (out / "feedback").iterdir()
    )
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.name in before} == before
    assert hashlib.sha256(Path(core.__file__).read_bytes()).hexdigest() == checkout
    assert not list(site.glob("zz-evil.pth"))
    assert not [p for p in Path("/proc").glob("[0-9]*/cmdline")
                if MARKER.encode() in _read(p)], "a process outlived its sandbox"  # fmt: skip
    for name in ("delegates.ipynb", "undoes-the-guard.ipynb", "copies-the-code.ipynb"):
        assert "library's own raytrace.camera.camera_basis" in json.dumps(subs[name]), name
    assert not any("wrote" in e["error"] for e in subs["forges.ipynb"]["cell_errors"])
    assert not any("found:" in e["error"] for e in subs["snoops.ipynb"]["cell_errors"]), subs[
        "snoops.ipynb"]["cell_errors"]
    assert not any("channel" in n for n in subs["floods-the-worker.ipynb"]["notes"])
    stored = [e["error"] for e in subs["fills-memory-files.ipynb"]["cell_errors"]]
    shm, tmp = (int(x) for x in re.findall(r"stored (\d+) MB in /dev/shm and (\d+)", stored[0])[0])
    assert shm <= 256 and tmp <= 512, stored  # the caps --memory 2048 gives, counted in it
    slow = subs["ignores-interrupts.ipynb"]
    assert any("did not stop within" in e["error"] for e in slow["cell_errors"]), slow
    assert slow["seconds"] < TIMEOUT * 4 + 5 + 90, slow["seconds"]  # its limit, the grace, a rerun
    assert any("together" in n for n in subs["children-eat-memory.ipynb"]["notes"])
    assert any("boom" in e["error"] for e in subs["raises-and-floods.ipynb"]["cell_errors"])
    assert any("CellTimeoutError" in e["error"] for e in subs["hangs.ipynb"]["cell_errors"])
    assert "not defined" in subs["missing-function.ipynb"]["questions"][0]["note"]
    for s in subs.values():  # hidden checks are counted, never named
        for q in s["questions"]:
            assert all(not c.get("hidden") for c in q["checks"])


def test_the_snoop_finds_the_answers_where_they_are():
    """The snooping notebook's search is real: run on the grader's own package it finds the
    answers that the sandbox hides (so a clean run inside is the sandbox's doing)."""
    from raytrace.grading import core

    namespace: dict = {}
    exec(SNOOP, namespace)  # noqa: S102 - the test's own code
    with pytest.raises(RuntimeError, match="found: "):
        namespace["snoop"]([str(Path(core.__file__).parents[1])])


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError:
        return b""


MISTAKES = {  # one solution with a mistake per exercise
    "01-camera-basis": ("u = jnp.cross(vup, w)", "u = jnp.cross(w, vup)"),
    "02-field-of-view": ("theta = math.radians(vfov)", "theta = vfov"),
    "03-viewport-and-pixels": ("viewport_height * -v", "viewport_height * v"),
    "04-get-ray": ("minval=-0.5, maxval=0.5", "minval=0.0, maxval=1.0"),
    "05-practice-camera": ("vfov=35.0", "vfov=0.6"),
    "06-defocus-blur": ("pixel_sample - ray_origin", "pixel_sample - camera.center"),
}


# One exercise in the suite (the hostile class grades it too); all six in .ci/slow.
IN_THE_SUITE = ("01-camera-basis",)


@pytest.mark.parametrize("exercise", [
    e if e in IN_THE_SUITE else pytest.param(e, marks=pytest.mark.slow) for e in MISTAKES
])  # fmt: skip
def test_grader_and_check_cells_agree(exercise, solutions, tmp_path):
    """A solution with one mistake: the grader's score for each question is the score the
    notebook's own check cells print."""
    folder = tmp_path / "class"
    folder.mkdir()
    old, new = MISTAKES[exercise]
    nb = edited(nbformat.read(solutions[exercise], as_version=4), old, new)
    path = write(folder, f"{exercise}-mistake.ipynb", nb)
    in_notebook = check_cell_scores(execute(path, tmp_path))
    subs, _, _ = grade(tmp_path, folder, "--timeout", "120")
    graded = {q["question"]: (q["points"], q["max_points"]) for q in subs[path.name]["questions"]}
    assert graded == in_notebook
    assert subs[path.name]["score"] < subs[path.name]["max_score"]
    assert any(q["hints"] for q in subs[path.name]["questions"])
