"""Shared test set-up: key-reuse checking on, a deterministic hypothesis profile, a key fixture."""

import os
from pathlib import Path

# The CLI turns on JAX's persistent compilation cache: keep the tests' cache in the checkout.
os.environ.setdefault("RAYTRACE_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache"))

import jax
import pytest

import raytrace

raytrace.use_all_cpu_cores()  # as the CLI does: the renderer's shards run on every core
# As the CLI does: kernels compiled by an earlier run (or by the CLI tests' subprocesses) are read
# back from .jax_cache, not compiled again (test_render's compile counter counts those reads).
raytrace.enable_compilation_cache()
jax.config.update("jax_debug_key_reuse", True)

try:
    from hypothesis import HealthCheck, settings

    settings.register_profile(
        "raytrace",
        deadline=None,  # jit compilation breaks any deadline
        derandomize=True,
        max_examples=int(os.environ.get("HYPOTHESIS_MAX_EXAMPLES", "40")),
        suppress_health_check=[HealthCheck.too_slow],
    )
    settings.load_profile("raytrace")
except ImportError:  # pragma: no cover - hypothesis is in the test extra
    pass


# The slowest files first (measured with --durations): with one worker per core (-n auto
# --dist loadgroup), a long test begun last would run on alone at the end.
SLOWEST_FIRST = (
    "test_notebooks.py",
    "test_class_grading.py",
    "test_pictures.py",  # one worker draws them all (xdist_group): start it early
    "test_stress.py",
    "test_render.py",
    "test_bench.py",
    "test_lessons.py",
    "test_exercises.py",
)


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "slow: more cases of a check the suite already makes; run by .ci/slow (RAYTRACE_SLOW=1), "
        "kept out of the README's test command to keep it within CI's time",
    )


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest in order
    if os.environ.get("RAYTRACE_SLOW") != "1":
        slow = [item for item in items if item.get_closest_marker("slow")]
        if slow:
            config.hook.pytest_deselected(items=slow)
            items[:] = [item for item in items if not item.get_closest_marker("slow")]


@pytest.fixture
def key():
    return jax.random.key(20261213)


@pytest.fixture
def run_dir(tmp_path, monkeypatch):
    """An empty working folder for a CLI run (the test fails if anything is left in it); inputs
    such as scene or cameras files live beside it, in ``tmp_path / "in"``."""
    folder = tmp_path / "run"
    folder.mkdir()
    (tmp_path / "in").mkdir()
    monkeypatch.chdir(folder)
    return folder


@pytest.fixture(scope="module")
def solutions(tmp_path_factory):
    """Every exercise's solution notebook, built from its source: ``{exercise: path}``."""
    from notebook_runs import build_solutions

    return build_solutions(tmp_path_factory.mktemp("solutions"))
