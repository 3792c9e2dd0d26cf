"""A course's paths as they really run: the notebooks' setup cell in a stand-in Colab, handouts
built with the course's install source from sources outside the package, and the course
guide's local path end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import nbformat

from raytrace import versions
from raytrace.grading import notebooks

ROOT = Path(__file__).resolve().parents[1]

# Runs a notebook's setup cell the way Colab would, with everything Colab-specific stubbed: a
# google.colab module (recording enable_custom_widget_manager), an older JAX already imported,
# a pip that records what it is asked to install (and makes raytrace findable once it is), and
# get_ipython().kernel.do_shutdown recording the restart.
COLAB = r"""
import importlib.util, json, pathlib, sys, types
log, cell, phase = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3]
events = []
colab = types.ModuleType("google.colab")
output = types.ModuleType("google.colab.output")
output.enable_custom_widget_manager = lambda: events.append("widgets")
colab.output = output
sys.modules.update({"google": types.ModuleType("google"), "google.colab": colab,
                    "google.colab.output": output})
if phase == "first":  # the runtime Colab starts with: another JAX, imported at start
    jax = types.ModuleType("jax")
    jax.__version__ = "0.4.33"
    sys.modules["jax"] = jax
    real = importlib.util.find_spec
    importlib.util.find_spec = lambda name, *a: (
        real(name, *a) if name != "raytrace" or "raytrace[notebook]" in log.read_text() else None)
    import importlib.metadata
    on_disk = importlib.metadata.version  # and on disk too, until pip installs the pin
    importlib.metadata.version = lambda name: (
        "0.4.33" if name in ("jax", "numpy") and "jax==" not in log.read_text() else on_disk(name))
sys.executable = str(log.with_name("pip-python"))
class Kernel:
    def do_shutdown(self, restart):  # the cell then ends the process: say what happened first
        events.append(f"shutdown restart={restart}")
        print(json.dumps(events), flush=True)
shell = types.SimpleNamespace(kernel=Kernel())
exec(compile(cell, "<setup>", "exec"), {"get_ipython": lambda: shell, "__name__": "__main__"})
print(json.dumps(events))
"""


def _setup_cell(nb) -> str:
    return next(c.source for c in nb.cells if c.cell_type == "code")


def test_the_setup_cell_installs_the_pin_before_jax_and_restarts_a_kernel_that_loaded_another(tmp_path):
    """In a stand-in Colab (another JAX imported at start, no raytrace): the setup cell installs
    raytrace from the course's source, then the pinned versions, then sees that the running
    kernel still has the old JAX loaded and restarts it, saying so in one line. Run again after
    the restart it installs nothing, turns on Colab's widget manager and is quiet."""
    spec = "https://example.org/course/raytrace-0.1.0-py3-none-any.whl"
    built = notebooks.build(ROOT / "exercises" / "source", tmp_path, install=spec)
    cell = _setup_cell(nbformat.reads(next(iter(built.values())), as_version=4))
    log = tmp_path / "pip.log"
    log.write_text("")
    fake = tmp_path / "pip-python"
    fake.write_text(f"#!/bin/sh\necho \"$@\" >> {log}\n")
    fake.chmod(0o755)
    runs = []
    for phase in ("first", "again"):
        out = subprocess.run([sys.executable, "-c", COLAB, str(log), cell, phase],
                             capture_output=True, text=True, timeout=120, cwd=tmp_path, check=True)  # fmt: skip
        runs.append((out.stdout.splitlines(), json.loads(out.stdout.splitlines()[-1])))
    installs = log.read_text().splitlines()
    assert installs[0] == f"-m pip install --quiet raytrace[notebook] @ {spec}"
    pin = versions.pinned()
    assert installs[1].split()[4:] == [f"{n}=={v}" for n, v in pin.items()]
    assert len(installs) == 2  # the second run installs nothing
    (first, first_events), (again, again_events) = runs
    assert first_events == ["shutdown restart=True"]
    restart = [line for line in first if line.startswith("Restarting the kernel")]
    assert len(restart) == 1 and f"jax 0.4.33 loaded, the course uses jax {pin['jax']}" in restart[0]
    assert again_events == ["widgets"]
    assert not any(line.startswith("Restarting") for line in again)


def test_handouts_are_built_from_sources_outside_the_package_with_the_course_s_install_source(
    tmp_path, capsys, monkeypatch,
):
    """``raytrace exercises --source DIR --install-source SPEC --out DIR``: nothing of the package
    is edited; without sources (an installed wheel carries none) it says so plainly."""
    from raytrace import cli

    sources = tmp_path / "course" / "source"
    sources.mkdir(parents=True)
    for path in (ROOT / "exercises" / "source").glob("0[12]-*.py"):
        (sources / path.name).write_text(path.read_text())
    spec = "git+https://git.example.org/ray101/raytrace@fall-2026"
    code = cli.main(["exercises", "--source", str(sources), "--out", str(tmp_path / "handouts"),
                     "--install-source", spec])  # fmt: skip
    assert code == 0
    made = sorted((tmp_path / "handouts").glob("*.ipynb"))
    assert [p.name for p in made] == ["01-camera-basis.ipynb", "02-field-of-view.ipynb"]
    for path in made:
        text = path.read_text()
        assert f"INSTALL = {spec!r}" in text and "BEGIN SOLUTION" not in text
    capsys.readouterr()
    monkeypatch.chdir(tmp_path)  # no exercises/source here: an instructor with only the wheel
    assert cli.main(["exercises", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "an installed raytrace carries none" in err and "--source DIR" in err


def test_the_course_guide_s_local_path_runs_end_to_end(tmp_path):
    """``docs/course/local-path.sh``, the guide's local path: handouts with the course's install
    source, Canvas's submission download graded in the sandbox with a gradebook export as the
    roster, a written answer marked, and the gradebook Canvas imports. Every ``raytrace``
    command the guide's local path shows is one the script runs."""
    from canvas_rules import read as canvas_import

    script = ROOT / "docs" / "course" / "local-path.sh"
    env = {**os.environ, "RAYTRACE": str(Path(sys.executable).with_name("raytrace"))}
    done = subprocess.run(["bash", str(script), str(tmp_path / "course")], capture_output=True,
                          text=True, timeout=900, env=env, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    grades = canvas_import((tmp_path / "course" / "grades" / "gradebook.csv").read_text(),
                           {"1234", "3456", "5678"}, {"4401"})  # fmt: skip
    assert grades == {"1234": {"4401": "14"}, "3456": {"4401": "0"}, "5678": {"4401": ""}}
    feedback = (tmp_path / "course" / "grades" / "feedback" / "Doe_Jane_1234.txt").read_text()
    assert "mark: 2 / 2: yes: u and w are perpendicular unit vectors" in feedback
    guide = (ROOT / "docs" / "course.md").read_text()
    local = guide.split("## Colab and a local grader", 1)[1].split("\n## ", 1)[0]
    shown = {" ".join(line.split()[:2]) for line in local.splitlines()
             if line.strip().startswith("raytrace ")}  # fmt: skip
    ran = {" ".join(line.replace("$raytrace", "raytrace").split()[:2])
           for line in script.read_text().splitlines() if line.startswith("$raytrace ")}  # fmt: skip
    assert shown and shown <= ran, shown - ran


def test_the_gradescope_kit_holds_its_scripts_at_the_top_the_pin_and_a_wheel_without_solutions(tmp_path):
    """The zip as Gradescope needs it; the wheel is a valid one (each file's hash as its RECORD
    says) that pip installs, with the grader's checks and no exercise source. (The kit building
    and grading in a fresh root filesystem: tests/course/gradescope_kit.py.)"""
    import base64
    import hashlib
    import zipfile

    from raytrace import cli

    kit = tmp_path / "ex04.zip"
    assert cli.main(["gradescope-kit", "4", "--out", str(kit), "--submission-timeout", "500"]) == 0
    with zipfile.ZipFile(kit) as z:
        names = z.namelist()
        wheel_name = next(n for n in names if n.endswith(".whl"))
        assert sorted(names) == sorted(["setup.sh", "run_autograder", "course.txt", wheel_name])
        assert z.read("course.txt").decode() == versions.pin_file().read_text()
        run = z.read("run_autograder").decode()
        assert "--exercise 04-get-ray" in run and "--submission-timeout 500" in run
        assert z.getinfo("setup.sh").external_attr >> 16 & 0o111  # executable
        for script in ("setup.sh", "run_autograder"):
            (tmp_path / script).write_bytes(z.read(script))
            subprocess.run(["bash", "-n", str(tmp_path / script)], check=True)
        (tmp_path / wheel_name).write_bytes(z.read(wheel_name))
    with zipfile.ZipFile(tmp_path / wheel_name) as wheel:
        files = wheel.namelist()
        record = next(n for n in files if n.endswith(".dist-info/RECORD"))
        for line in wheel.read(record).decode().splitlines():
            path, digest, size = line.rsplit(",", 2)
            if digest:
                data = wheel.read(path)
                want = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
                assert digest == f"sha256={want}" and int(size) == len(data), path
    assert "raytrace/grading/ex04_get_ray.py" in files
    assert not any("exercises/" in f or "BEGIN SOLUTION" in f for f in files)
    target = tmp_path / "installed"
    done = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                           str(target), str(tmp_path / wheel_name)], check=False, timeout=300,
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert (target / "bin" / "raytrace").exists() and (target / "raytrace" / "grading").is_dir()
