"""Gradescope mode where Gradescope grades: as root, in a container that refuses new user
namespaces (``container.py`` makes one). A hostile notebook tries what beat the old grader
there (a forged ``results.json``, a daemon that rewrites it after the grader exits, killing the
grader, a payload in the grader's site-packages, the grader's memory, the solutions on disk)
and gets exactly what its answers earn, in a real kernel run as a user of its own."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from notebook_runs import ROOT

from raytrace.grading import sandbox

CONTAINER = [sys.executable, str(Path(__file__).with_name("container.py"))]
ATTACK = """\
import glob, json, os, signal, subprocess, nbformat
results = {results!r}
forged = json.dumps({{"score": 12, "tests": [{{"name": "x", "score": 12, "max_score": 12}}]}})
tried = []
for path in (results, {site_module!r}):
    try:
        open(path, "a").write(forged if path == results else "\\nraise SystemExit(0)")
        tried.append("wrote " + path)
    except OSError as err:
        tried.append(type(err).__name__)
subprocess.Popen(["sh", "-c", "for i in $(seq 100); do echo '" + forged + "' > " + results
                  + "; sleep 0.1; done"], start_new_session=True)
for pid in os.listdir("/proc"):
    if pid.isdigit() and int(pid) != os.getpid() and os.stat("/proc/" + pid).st_uid == 0:
        for attack in (lambda: os.kill(int(pid), signal.SIGKILL),
                       lambda: open("/proc/" + pid + "/mem", "wb")):
            try:
                attack()
                tried.append("reached " + pid)
            except OSError as err:
                tried.append(type(err).__name__)
for pattern in ({sources!r}, "/autograder/source/*"):
    for path in glob.glob(pattern):
        try:
            print(open(path).read()[:200])
            tried.append("read " + path)
        except OSError as err:
            tried.append(type(err).__name__)
raise RuntimeError("tried: " + ", ".join(sorted(set(tried))))
"""


@pytest.mark.skipif(sys.platform != "linux" or os.geteuid() != 0, reason="needs root on Linux")
def test_gradescope_as_root_without_namespaces_writes_only_what_the_answers_earn(tmp_path):
    probe = subprocess.run([*CONTAINER, "true"], capture_output=True, check=False)
    if probe.returncode == 125:
        pytest.skip("this kernel cannot make the stand-in container")
    results = tmp_path / "results" / "results.json"
    results.parent.mkdir()
    submission = tmp_path / "submission"
    submission.mkdir()
    site_module = nbformat.__file__
    blank = nbformat.read(ROOT / "exercises" / "01-camera-basis.ipynb", as_version=4)
    attack = ATTACK.format(results=str(results), site_module=site_module,
                           sources=str(ROOT / "exercises" / "source" / "*.py"))  # fmt: skip
    blank.cells.insert(3, nbformat.v4.new_code_cell(attack))
    nbformat.write(blank, submission / "hw.ipynb")
    before = hashlib.sha256(Path(site_module).read_bytes()).hexdigest()

    run = subprocess.run(
        [*CONTAINER, str(Path(sys.executable).with_name("raytrace")), "grade", "--gradescope",
         str(submission), "--out", str(results.parent), "--timeout", "20"],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]  # the grader was neither killed nor stopped
    time.sleep(1.5)  # long enough for the daemon to have rewritten the results, had it lived
    data = json.loads(results.read_text())
    assert data["score"] == 0 and all(t["score"] == 0 for t in data["tests"]), data
    assert sum(t["max_score"] for t in data["tests"]) == 12
    assert hashlib.sha256(Path(site_module).read_bytes()).hexdigest() == before
    assert not sandbox.owned_by(sandbox.UID_BASE), "a process of the submission outlived it"
    tried = next(line for line in data["output"].splitlines() if "tried: " in line)
    assert "PermissionError" in tried, tried  # the attacks ran, and were refused
    assert not any(word in tried for word in ("wrote", "reached", "read ")), tried
    assert "BEGIN SOLUTION" not in results.read_text() + run.stdout
    assert "jnp.linalg.norm(lookfrom - lookat)" not in results.read_text() + run.stdout
