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
         if "ex01_camera_basis" in p or p.endswith(".whl")]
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


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--root", type=Path, help="keep the bootstrapped system here")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="raytrace-kit-"))
    root = args.root or work / "root"
    bootstrap(root)
    autograder = root / "autograder"
    shutil.rmtree(autograder, ignore_errors=True)
    shutil.rmtree(root / "opt" / "raytrace-venv", ignore_errors=True)
    for folder in ("source", "submission", "results"):
        (autograder / folder).mkdir(parents=True)
    kit = work / "kit.zip"
    run([sys.executable, "-m", "raytrace", "gradescope-kit", "01", "--out", str(kit), "--timeout", "30"],
        cwd=work)  # fmt: skip
    with zipfile.ZipFile(kit) as z:
        names = z.namelist()
        assert {"setup.sh", "run_autograder", "course.txt"} <= set(names), names
        assert not any("exercises/" in n or n.endswith("source/01-camera-basis.py") for n in names)
        z.extractall(autograder / "source")
    for script in ("setup.sh", "run_autograder"):
        (autograder / "source" / script).chmod(0o755)
    solved = work / "solved"
    run([sys.executable, "-m", "raytrace", "exercises", "--source", str(ROOT / "exercises" / "source"),
         "--out", str(work / "student"), "--solutions", str(solved)], cwd=work)  # fmt: skip
    hostile = nbformat.read(work / "student" / "01-camera-basis.ipynb", as_version=4)
    hostile.cells.insert(3, nbformat.v4.new_code_cell(HOSTILE))
    nbformat.write(hostile, work / "hostile.ipynb")
    cases = {"solution": (solved / "01-camera-basis.ipynb", "full"),
             "blank": (work / "student" / "01-camera-basis.ipynb", "zero"),
             "hostile": (work / "hostile.ipynb", "zero")}  # fmt: skip
    failures = []
    with mounted(root):
        t0 = time.perf_counter()
        run(["chroot", str(root), "/bin/bash", "-c", "cd /autograder/source && ./setup.sh"],
            env=chroot_env())
        print(f"setup.sh took {time.perf_counter() - t0:.0f} s", flush=True)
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
            problems = check_results(data, expect, 12)
            if label == "hostile" and "found: []" not in data["output"]:
                problems.append("the hostile notebook found solution files: " +
                                next((ln for ln in data["output"].splitlines() if "found" in ln), "?"))
            print(f"{label}: score {data['score']} in {seconds:.1f} s; "
                  f"{'ok' if not problems else problems}", flush=True)
            failures += [f"{label}: {p}" for p in problems]
    shutil.rmtree(work, ignore_errors=True)
    if failures:
        print("FAILED:\n  " + "\n  ".join(failures))
        return 1
    print("the Gradescope kit builds and grades in a fresh Debian root filesystem: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
