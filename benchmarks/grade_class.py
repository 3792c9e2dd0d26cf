"""Time ``raytrace grade`` on a class of 30 submissions, some broken on purpose.

The class: the six solved notebooks, the six blank student notebooks, one mistake from each
exercise (as a student would make it), and twelve notebooks of exercise 1 that raise, hang,
print megabytes, delete files, exhaust memory, kill their kernel or miss their function.
Run from the repository root:

    .venv/bin/python benchmarks/grade_class.py [--jobs 2] [--timeout 20]

It prints the wall time, the time per submission, and the score table.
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
    missing = copy.deepcopy(first)
    missing.cells = [c for c in missing.cells if "def camera_basis" not in c.source]
    nbformat.write(missing, folder / "broken-missing-function.ipynb")


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", default="2")
    parser.add_argument("--timeout", default="20")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "class"
        folder.mkdir()
        build_class(folder)
        count = len(list(folder.glob("*.ipynb")))
        t0 = time.perf_counter()
        result = subprocess.run(
            [sys.executable, "-m", "raytrace", "grade", str(folder), "--out", str(Path(tmp) / "out"),
             "--jobs", args.jobs, "--timeout", args.timeout],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        seconds = time.perf_counter() - t0
        print(result.stdout)
        if result.returncode != 0:
            print(result.stderr, file=sys.stderr)
            return result.returncode
        data = json.loads((Path(tmp) / "out" / "summary.json").read_text(encoding="utf-8"))
        per = [s["seconds"] for s in data["submissions"]]
        print(f"{count} submissions graded in {seconds:.1f} s wall with --jobs {args.jobs} "
              f"--timeout {args.timeout} ({seconds / count:.1f} s each on average; one "
              f"submission takes {min(per):.1f}..{max(per):.1f} s)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
