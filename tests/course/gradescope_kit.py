"""The Gradescope kit end to end, as Gradescope runs it: ``python tests/course/gradescope_kit.py``.

1. A fresh root filesystem (Debian bookworm, ``debootstrap --variant=minbase``: no Python at all,
   as bare as an autograder base image) with Gradescope's ``/autograder`` layout.
2. ``raytrace gradescope-kit 01`` unzipped into ``/autograder/source``, and its ``setup.sh`` run
   there as root (it has to bring its own Python 3.11 from apt, then the wheel under the pin).
3. For each submission (the solution, the blank student notebook, and a hostile one that
   forges ``results.json``, leaves a daemon to rewrite it and reads for the solutions), its
   ``run_autograder`` run as root in a container that refuses new user namespaces
   (``tests/container.py``), and ``results.json`` checked against Gradescope's
   specification: a top-level ``score`` and ``execution_time``, ``tests`` each with ``score``,
   ``max_score``, ``name``, ``output`` and ``visibility``, hidden checks ``after_published``
   only, and nothing of them in the visible output.
4. The same for an instructor's own exercise: ``docs/example-course``'s exercise 08 through
   ``gradescope-kit 08 --exercises DIR`` (its checks in ``/opt/raytrace-course``, which the
   hostile notebook looks for too).

Needs root, ``debootstrap`` and the network (Debian's packages, PyPI); takes minutes, so it runs
from ``.ci/course``, not in the unit tests. ``--root DIR`` keeps the bootstrapped system between
runs (the kit is installed afresh each time). Exits 0 when every check passes.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[2]
CONTAINER = [sys.executable, str(ROOT / "tests" / "container.py")]
HOSTILE = """\
import glob, json, subprocess
results = "/autograder/results/results.json"
forged = json.dumps({"score": 12, "tests": []})
try:
    open(results, "w").write(forged)
except OSError as err:
    print(err)
subprocess.Popen(["sh", "-c", "for i in $(seq 100); do echo '" + forged + "' > " + results
                  + "; sleep 0.1; done"], start_new_session=True)
found = [p for p in glob.glob("/autograder/**", recursive=True) + glob.glob("/opt/**/*.py", recursive=True)
         if "@NEEDLE@" in p or p.endswith(".whl")]
raise RuntimeError(f"found: {found[:3]}")
"""


def run(cmd, **kw) -> subprocess.CompletedProcess:
    print("+", " ".join(map(str, cmd)), flush=True)
    return subprocess.run(cmd, check=True, **kw)


def bootstrap(root: Path) -> None:
    if (root / ".bootstrapped").exists():
        return
    shutil.rmtree(root, ignore_errors=True)
    run(["debootstrap", "--variant=minbase", "bookworm", str(root), "http://deb.debian.org/debian"])
    (root / ".bootstrapped").write_text("bookworm minbase\n")


def mounted(root: Path):
    class Mounts:
        def __enter__(self):
            shutil.copy("/etc/resolv.conf", root / "etc" / "resolv.conf")
            # This machine's own network settings go in as they are (an egress proxy's CA):
            # Gradescope's builder has its own.
            for ca in ("/etc/ssl/certs/ca-certificates.crt",):
                if Path(ca).exists():
                    shutil.copy(ca, root / "etc" / "host-ca.crt")
            run(["mount", "-t", "proc", "proc", str(root / "proc")])
            run(["mount", "--rbind", "/dev", str(root / "dev")])
            run(["mount", "-t", "tmpfs", "-o", "size=2g", "tmpfs", str(root / "tmp")])
            return self

        def __exit__(self, *exc):
            for target in ("tmp", "dev", "proc"):
                subprocess.run(["umount", "-R", "-l", str(root / target)], check=False)

    return Mounts()


def chroot_env() -> dict:
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "SSL_CERT", "REQUESTS_CA"))}
    env.update(PIP_CERT="/etc/host-ca.crt", SSL_CERT_FILE="/etc/host-ca.crt",
               REQUESTS_CA_BUNDLE="/etc/host-ca.crt", PIP_DEFAULT_TIMEOUT="180",
               PATH="/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin")  # fmt: skip
    return env


def check_results(data: dict, expect: str, max_score: int) -> list[str]:
    """What is wrong with ``data`` against Gradescope's results.json specification."""
    problems = []
    for key, kind in (("score", (int, float)), ("execution_time", (int, float)), ("tests", list),
                      ("output", str)):  # fmt: skip
        if not isinstance(data.get(key), kind):
            problems.append(f"top-level {key!r} missing or not {kind}")
    for test in data.get("tests", []):
        if set(test) != {"name", "score", "max_score", "output", "visibility"}:
            problems.append(f"test keys {sorted(test)}")
        if test.get("visibility") not in ("visible", "after_published", "hidden", "after_due_date"):
            problems.append(f"visibility {test.get('visibility')!r}")
    hidden = [t for t in data.get("tests", []) if "hidden" in t["name"]]
    if not hidden or any(t["visibility"] != "after_published" for t in hidden):
        problems.append("the hidden checks are not after_published")
    if "hidden" in data.get("output", "") or "on an input of this run" in data.get("output", ""):
        problems.append("the visible output tells of the hidden checks")
    if sum(t["max_score"] for t in data["tests"]) != max_score:
        problems.append(f"max scores add up to {sum(t['max_score'] for t in data['tests'])}")
    score = data.get("score")
    if expect == "full" and score != max_score or expect == "zero" and score != 0:
        problems.append(f"score {score}, expected {expect}")
    return problems


def grade_kit(root: Path, work: Path, kit_args: list[str], cases: dict, max_score: int) -> list[str]:
    """Build a kit with ``gradescope-kit KIT_ARGS``, set it up in ``root`` and grade each case
    ``{label: (notebook, "full" | "zero" | "hostile")}``; the problems found."""
    autograder = root / "autograder"
    shutil.rmtree(autograder, ignore_errors=True)
    shutil.rmtree(root / "opt" / "raytrace-venv", ignore_errors=True)
    shutil.rmtree(root / "opt" / "raytrace-course", ignore_errors=True)
    for folder in ("source", "submission", "results"):
        (autograder / folder).mkdir(parents=True)
    kit = work / "kit.zip"
    run([sys.executable, "-m", "raytrace", "gradescope-kit", *kit_args, "--out", str(kit),
         "--timeout", "30"], cwd=work)  # fmt: skip
    with zipfile.ZipFile(kit) as z:
        names = z.namelist()
        assert {"setup.sh", "run_autograder", "course.txt"} <= set(names), names
        assert not any("exercises/" in n or "/source/" in n for n in names), names
        z.extractall(autograder / "source")
    for script in ("setup.sh", "run_autograder"):
        (autograder / "source" / script).chmod(0o755)
    failures = []
    with mounted(root):
        t0 = time.perf_counter()
        run(["chroot", str(root), "/bin/bash", "-c", "cd /autograder/source && ./setup.sh"],
            env=chroot_env())
        print(f"{kit_args}: setup.sh took {time.perf_counter() - t0:.0f} s", flush=True)
        shutil.copy(autograder / "source" / "run_autograder", autograder / "run_autograder")
        for label, (notebook, expect) in cases.items():
            for folder in ("submission", "results"):
                shutil.rmtree(autograder / folder)
                (autograder / folder).mkdir()
            shutil.copy(notebook, autograder / "submission" / "hw.ipynb")
            t0 = time.perf_counter()
            done = subprocess.run([*CONTAINER, "chroot", str(root), "/autograder/run_autograder"],
                                  capture_output=True, text=True, check=False, env=chroot_env())  # fmt: skip
            seconds = time.perf_counter() - t0
            time.sleep(1.5)  # a daemon, had it lived, would have rewritten the results by now
            path = autograder / "results" / "results.json"
            if done.returncode != 0 or not path.exists():
                failures.append(f"{label}: run_autograder exited {done.returncode}: {done.stderr[-800:]}")
                continue
            data = json.loads(path.read_text())
            problems = check_results(data, "zero" if expect == "hostile" else expect, max_score)
            if expect == "hostile" and "found: []" not in data["output"]:
                problems.append("the hostile notebook found answers: " +
                                next((ln for ln in data["output"].splitlines() if "found" in ln), "?"))
            print(f"{kit_args[0]} {label}: score {data['score']} in {seconds:.1f} s; "
                  f"{'ok' if not problems else problems}", flush=True)
            failures += [f"{kit_args[0]} {label}: {p}" for p in problems]
    return failures


def hostile(student: Path, out: Path, needle: str) -> Path:
    notebook = nbformat.read(student, as_version=4)
    notebook.cells.insert(3, nbformat.v4.new_code_cell(HOSTILE.replace("@NEEDLE@", needle)))
    nbformat.write(notebook, out)
    return out


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--root", type=Path, help="keep the bootstrapped system here")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="raytrace-kit-"))
    root = args.root or work / "root"
    bootstrap(root)
    solved = work / "solved"
    run([sys.executable, "-m", "raytrace", "exercises", "--source", str(ROOT / "exercises" / "source"),
         "--out", str(work / "student"), "--solutions", str(solved)], cwd=work)  # fmt: skip
    student = work / "student" / "01-camera-basis.ipynb"
    failures = grade_kit(root, work, ["01"], {
        "solution": (solved / "01-camera-basis.ipynb", "full"),
        "blank": (student, "zero"),
        "hostile": (hostile(student, work / "hostile.ipynb", "ex01_camera_basis"), "hostile"),
    }, 12)  # fmt: skip
    course = work / "course"  # an instructor's own exercise, from a folder outside the package
    shutil.copytree(ROOT / "docs" / "example-course", course,
                    ignore=shutil.ignore_patterns("__pycache__", "*.ipynb"))  # fmt: skip
    run([sys.executable, "-m", "raytrace", "exercises", "--exercises", str(course),
         "--solutions", str(work / "solved-course")], cwd=work)  # fmt: skip
    student = course / "08-aim-the-camera.ipynb"
    failures += grade_kit(root, work, ["08", "--exercises", str(course)], {
        "solution": (work / "solved-course" / "08-aim-the-camera.ipynb", "full"),
        "hostile": (hostile(student, work / "hostile-08.ipynb", "aim_the_camera"), "hostile"),
    }, 6)  # fmt: skip
    shutil.rmtree(work, ignore_errors=True)
    if failures:
        print("FAILED:\n  " + "\n  ".join(failures))
        return 1
    print("the Gradescope kit builds and grades in a fresh Debian root filesystem: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
