"""What a user installs: no JAX state changed on import, the explicit device switch, the course
pin and its warning, one version, and the files a package should carry."""

import os
import subprocess
import sys
import warnings
from importlib import metadata, resources
from pathlib import Path

import pytest

import raytrace as rt
from raytrace import versions

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, **env) -> subprocess.CompletedProcess:
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    environ = {k: v for k, v in os.environ.items() if k != "RAYTRACE_CPU_DEVICES"}
    return subprocess.run(
        [sys.executable, "-c", code], env=dict(environ, PYTHONPATH=path, **env),
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip


def test_importing_raytrace_changes_no_jax_setting():
    result = _python(
        "import jax; before = jax.config.jax_num_cpu_devices; import raytrace;"
        "print(before, jax.config.jax_num_cpu_devices)"
    )
    assert result.returncode == 0, result.stderr
    before, after = result.stdout.split()
    assert before == after


def test_use_all_cpu_cores_before_jax_starts_and_a_clear_error_after():
    ok = _python(
        "import jax, raytrace; n = raytrace.use_all_cpu_cores(); print(n, jax.device_count())",
        RAYTRACE_CPU_DEVICES="3",
    )
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.split() == ["3", "3"]
    late = _python(
        "import jax, raytrace; jax.numpy.zeros(1).block_until_ready(); raytrace.use_all_cpu_cores()",
        RAYTRACE_CPU_DEVICES="3",
    )
    assert late.returncode != 0
    assert "RuntimeError: raytrace.use_all_cpu_cores() was called after JAX started" in late.stderr
    bad = _python("import raytrace; raytrace.use_all_cpu_cores()", RAYTRACE_CPU_DEVICES="many")
    assert "RAYTRACE_CPU_DEVICES must be a whole number >= 1, got 'many'" in bad.stderr


def test_the_course_pin_names_each_package_that_differs(monkeypatch):
    pin = versions.pinned()
    assert {"jax", "jaxlib", "numpy", "matplotlib"} <= set(pin)
    assert all(v.count(".") >= 1 for v in pin.values())
    monkeypatch.setattr(versions, "installed", lambda names=None: dict(pin))
    monkeypatch.setattr(versions, "loaded", lambda names=None: dict(pin))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert rt.check_pinned() == {}
    other = dict(pin, jax="0.0.1", numpy=None)
    monkeypatch.setattr(versions, "installed", lambda names=None: other)
    with pytest.warns(UserWarning) as caught:
        differ = rt.check_pinned()
    assert differ == {"jax": (pin["jax"], "0.0.1"), "numpy": (pin["numpy"], None)}
    message = str(caught[0].message)
    assert f"jax 0.0.1 (course pin {pin['jax']})" in message
    assert f"numpy missing (course pin {pin['numpy']})" in message
    assert "matplotlib" not in message.split(";")[0]  # named only in the install command
    assert rt.check_pinned(warn=False) == differ
    # Right on disk, but this Python still runs another version: that one is named, with a restart.
    monkeypatch.setattr(versions, "installed", lambda names=None: dict(pin))
    monkeypatch.setattr(versions, "loaded", lambda names=None: dict(pin, jax="0.0.2"))
    with pytest.warns(UserWarning) as caught:
        assert rt.check_pinned() == {"jax": (pin["jax"], "0.0.2")}
    assert "restart the kernel" in str(caught[0].message)


def test_one_version_and_the_files_a_package_carries():
    assert metadata.version("raytrace") == rt.__version__
    package = resources.files("raytrace")
    for name in ("py.typed", "constraints/course.txt", "scene.schema.json"):
        assert package.joinpath(name).is_file(), name
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
