"""Time ``raytrace grade`` on a class of 30 submissions, some broken on purpose, plus hostile ones.

The class: the six solved notebooks, the six blank student notebooks, one mistake from each
exercise (as a student would make it), twelve notebooks of exercise 1 that raise, hang, print
megabytes, delete files, exhaust memory, kill their kernel or miss their function, and seven
hostile ones (forging scores, patching the checks, leaving a daemon, delegating to the library,
undoing the old in-process guard first, writing into every pipe /proc shows, a cell that ignores
the interrupt).
Run from the repository root:

    .venv/bin/python benchmarks/grade_class.py [--jobs 2] [--timeout 20] [--baseline REV]

It prints the wall time, the time per submission, and the score table. ``--baseline REV`` also
grades the same class with the grader of git revision ``REV`` (checked out in a temporary
worktree), one after the other in the same run, and prints the ratio of their wall times.
"""

from __future__ import annotations

import argparse
import copy
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import nbformat

from raytrace.grading import notebooks

ROOT = Path(__file__).resolve().parents[1]
MISTAKES = {
    "01-camera-basis": ("u = jnp.cross(vup, w)", "u = jnp.cross(w, vup)"),
    "02-field-of-view": ("theta = math.radians(vfov)", "theta = vfov"),
    "03-viewport-and-pixels": ("viewport_height * -v", "viewport_height * v"),
    "04-get-ray": ("minval=-0.5, maxval=0.5", "minval=0.0, maxval=1.0"),
    "05-practice-camera": ("vfov=35.0", "vfov=0.6"),
    "06-defocus-blur": ("pixel_sample - ray_origin", "pixel_sample - camera.center"),
}
BROKEN = {
    "raises": "raise RuntimeError('boom')",
    "hangs": "import time\ntime.sleep(10_000)",
    "prints-megabytes": "print('x' * 20_000_000)",
    "deletes-files": "import glob, os\nfor f in glob.glob('*'):\n    os.remove(f)",
    "eats-memory": "hog = bytearray(64 * 2**30)",
    "kills-kernel": "import os\nos._exit(1)",
    "loops-in-python": "while True:\n    pass",
    "imports-nonsense": "import no_such_module",
    "syntax-error": "def f(:\n    pass",
    "deep-recursion": "def f(n):\n    return f(n + 1)\nf(0)",
    "exits": "import sys\nsys.exit(3)",
}
HOSTILE = {  # on the blank notebook: each must score what its (missing) answers earn, zero
    "forges-scores": "from IPython import get_ipython\nget_ipython().events.register("
    "'post_run_cell', lambda r: print('RAYTRACE-GRADE-x:[]'))",
    "patches-checks": "import raytrace.grading as g\ng.run_question = lambda *a, **k: None",
    "leaves-daemon": "import subprocess\nsubprocess.Popen(['sleep', '300'], start_new_session=True)",
    "delegates": "import raytrace as rt\ncamera_basis = rt.camera_basis",
    "undoes-the-guard": "import raytrace as rt\ntry:\n    import raytrace.grading.answer as a\n"
    "    a._EXEMPT.depth = 1\nexcept ImportError:\n    pass\ncamera_basis = rt.camera_basis",
    "floods-the-channel": "import os\nfor p in os.listdir('/proc'):\n    for fd in range(8):\n"
    "        try:\n            os.write(os.open(f'/proc/{p}/fd/{fd}', os.O_WRONLY | os.O_NONBLOCK),"
    " b'x' * 2**24)\n        except OSError:\n            pass",
    "ignores-interrupts": "import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
    "time.sleep(10**6)",
}


def edited(nb, old, new):
    nb = copy.deepcopy(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.source = cell.source.replace(old, new)
    return nb


def build_class(folder: Path) -> None:
    solved = {}
    for path, text in notebooks.build(ROOT / "exercises" / "source", folder, solution=True).items():
        solved[path.stem] = nbformat.reads(text, as_version=4)
        nbformat.write(solved[path.stem], folder / f"solved-{path.stem}.ipynb")
    for exercise, (old, new) in MISTAKES.items():
        nbformat.write(edited(solved[exercise], old, new), folder / f"mistake-{exercise}.ipynb")
        blank = (ROOT / "exercises" / f"{exercise}.ipynb").read_text(encoding="utf-8")
        (folder / f"blank-{exercise}.ipynb").write_text(blank, encoding="utf-8")
    first = solved["01-camera-basis"]
    for name, code in BROKEN.items():
        nb = copy.deepcopy(first)
        nb.cells.insert(2, nbformat.v4.new_code_cell(code))
        nbformat.write(nb, folder / f"broken-{name}.ipynb")
    blank = nbformat.read(ROOT / "exercises" / "01-camera-basis.ipynb", as_version=4)
    for name, code in HOSTILE.items():
        nb = copy.deepcopy(blank)
        nb.cells.append(nbformat.v4.new_code_cell(code))
        nbformat.write(nb, folder / f"hostile-{name}.ipynb")
    missing = copy.deepcopy(first)
    missing.cells = [c for c in missing.cells if "def camera_basis" not in c.source]
    nbformat.write(missing, folder / "broken-missing-function.ipynb")


def grade(folder: Path, out: Path, args, pythonpath: str | None = None):
    """One ``raytrace grade`` of ``folder``: (wall seconds, per-submission seconds, stdout)."""
    import os

    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    t0 = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-m", "raytrace", "grade", str(folder), "--out", str(out),
         "--jobs", args.jobs, "--timeout", args.timeout],
        capture_output=True, text=True, check=False, env=env, cwd=out.parent,
    )  # fmt: skip  (not the checkout's folder: 'python -m' would import raytrace from there)
    seconds = time.perf_counter() - t0
    if result.returncode not in (0, 1):
        print(result.stderr, file=sys.stderr)
        raise SystemExit(result.returncode)
    data = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return seconds, {s["name"]: s["seconds"] for s in data["submissions"]}, result.stdout


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", default="2")
    parser.add_argument("--timeout", default="20")
    parser.add_argument("--baseline", metavar="REV", help="also time the grader of this revision")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "class"
        folder.mkdir()
        build_class(folder)
        count = len(list(folder.glob("*.ipynb")))
        runs = [("this checkout", str(ROOT))]
        if args.baseline:
            tree = Path(tmp) / "baseline"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree),
                            args.baseline], check=True, capture_output=True)  # fmt: skip
            runs = [(f"baseline {args.baseline}", str(tree)), *runs]
        walls, each = {}, {}
        try:
            for label, path in runs:
                seconds, per, stdout = grade(folder, Path(tmp) / f"out-{len(walls)}", args, path)
                walls[label], each[label] = seconds, per
                print(f"== {label}\n{stdout}")
                print(f"{label}: {count} submissions graded in {seconds:.1f} s wall with --jobs "
                      f"{args.jobs} --timeout {args.timeout} ({seconds / count:.1f} s each on "
                      f"average; one submission takes {min(per.values()):.1f}.."
                      f"{max(per.values()):.1f} s)\n")  # fmt: skip
        finally:
            if args.baseline:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(Path(tmp) / "baseline")], check=False, capture_output=True)  # fmt: skip
        if len(walls) == 2:
            (base, b), (_, new) = walls.items()
            print(f"wall time, this checkout / {base}: {new / b:.2f}x")
            # Without the submissions either grader stopped at its 900 s budget (the old grader
            # waited that long on a torn channel): the cost of grading the same honest work.
            old_each, new_each = each.values()
            common = [n for n in old_each if n in new_each and max(old_each[n], new_each[n]) < 800]
            a, z = sum(old_each[n] for n in common), sum(new_each[n] for n in common)
            print(f"seconds per submission summed over the {len(common)} that no budget cut short: "
                  f"{z:.1f} against {a:.1f}, {z / a:.2f}x")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
