"""The exercise checks, in process: solutions score full marks, equivalent answers written
differently do too, every known mistake loses points and gets its named hint, and the committed
student notebooks are exactly what the sources build (no solution, no hidden check in them).

The mistakes are injected by editing the solution's source text, as a student would get it
wrong, not by calling the detectors: a detector that stopped matching would fail here.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from raytrace.grading import notebooks, registry, run_question
from raytrace.grading.core import Check, Question, short, time_limit

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "exercises" / "source"
STUDENT = ROOT / "exercises"
CALLS = re.compile(r"^(check|show_\w+|score)\(", re.MULTILINE)


def solution_source(exercise: str) -> str:
    """The solution's code cells, without the calls that print or draw."""
    cells = notebooks.parse((SOURCE / f"{exercise}.py").read_text(encoding="utf-8"))
    code = [notebooks.solution_code(text) for kind, text in cells if kind == "code"]
    return "\n\n".join(c for c in code if not CALLS.search(c))


def namespace(exercise: str, edits=()) -> dict:
    code = solution_source(exercise)
    for old, new in edits:
        assert old in code, f"the solution of {exercise} no longer contains {old!r}"
        code = code.replace(old, new)
    ns: dict = {}
    exec(compile(code, f"<{exercise} solution>", "exec"), ns)  # noqa: S102 - the solution itself
    return ns


def grade(exercise: str, ns: dict) -> dict:
    return {q.name: run_question(q, ns.get(q.name)) for q in registry.exercise(exercise)}


@pytest.mark.parametrize("exercise", list(registry.EXERCISES))
def test_solutions_get_full_marks(exercise):
    for name, result in grade(exercise, namespace(exercise)).items():
        assert result.points == result.max_points, result.feedback()
        assert not result.hints, name


# (exercise, question, edits to the solution, the mistake the hint must name)
MISTAKES = [
    ("01-camera-basis", "camera_basis",
     [("w = (lookfrom - lookat) / jnp.linalg.norm(lookfrom - lookat)", "w = lookfrom - lookat")],
     "w not normalised"),
    ("01-camera-basis", "camera_basis",
     [("u = jnp.cross(vup, w)", "u = jnp.cross(w, vup)"), ("v = jnp.cross(w, u)", "v = jnp.cross(u, w)")],
     "cross product swapped (mirrored)"),
    ("01-camera-basis", "camera_basis", [("u = jnp.cross(vup, w)", "u = jnp.cross(w, vup)")],
     "cross product swapped (turned)"),
    ("01-camera-basis", "camera_basis",
     [("(lookfrom - lookat) / jnp.linalg.norm(lookfrom - lookat)",
       "(lookat - lookfrom) / jnp.linalg.norm(lookat - lookfrom)")],
     "w points forward"),
    ("01-camera-basis", "camera_basis", [("v = jnp.cross(w, u)", "v = jnp.cross(u, w)")],
     "v points down"),
    ("01-camera-basis", "camera_basis", [("u = u / jnp.linalg.norm(u)", "u = u")],
     "u not normalised"),
    ("02-field-of-view", "viewport_size", [("theta = math.radians(vfov)", "theta = vfov")],
     "degrees used as radians"),
    ("02-field-of-view", "viewport_size", [("h = math.tan(theta / 2)", "h = math.tan(theta)")],
     "tan(theta) instead of tan(theta/2)"),
    ("02-field-of-view", "viewport_size",
     [("viewport_height * (image_width / image_height)", "viewport_height * aspect_ratio")],
     "requested aspect ratio"),
    ("02-field-of-view", "viewport_size", [("2 * h * focus_dist", "h * focus_dist")],
     "half the viewport"),
    ("02-field-of-view", "viewport_size", [("2 * h * focus_dist", "2 * h")], "focus_dist ignored"),
    ("02-field-of-view", "image_height_for",
     [("int(image_width / aspect_ratio)", "round(image_width / aspect_ratio)")],
     "rounded to nearest"),
    ("02-field-of-view", "image_height_for",
     [("max(1, int(image_width / aspect_ratio))", "int(image_width / aspect_ratio)")],
     "height not clamped"),
    ("03-viewport-and-pixels", "viewport_vectors",
     [("viewport_height * -v", "viewport_height * v")], "viewport_v not negated"),
    ("03-viewport-and-pixels", "viewport_vectors",
     [("viewport_width * u", "viewport_height * u"), ("viewport_height * -v", "viewport_width * -v")],
     "width and height swapped"),
    ("03-viewport-and-pixels", "pixel_grid",
     [("viewport_upper_left + 0.5 * (pixel_delta_u + pixel_delta_v)", "viewport_upper_left")],
     "no half-pixel offset"),
    ("03-viewport-and-pixels", "pixel_grid",
     [("center - focus_dist * w", "center + focus_dist * w")], "viewport behind the camera"),
    ("03-viewport-and-pixels", "pixel_grid", [("center - focus_dist * w", "center - w")],
     "focus_dist ignored"),
    ("03-viewport-and-pixels", "pixel_grid",
     [("viewport_u / image_width", "viewport_u / image_height")], "deltas swapped"),
    ("04-get-ray", "sample_square", [("minval=-0.5, maxval=0.5", "minval=0.0, maxval=1.0")],
     "jitter in [0, 1)"),
    ("04-get-ray", "sample_square", [("minval=-0.5, maxval=0.5", "minval=-1.0, maxval=1.0")],
     "jitter in [-1, 1)"),
    ("04-get-ray", "sample_square",
     [("jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)", "jax.random.normal(key, (2,))")],
     "normal jitter"),
    ("04-get-ray", "sample_square",
     [("jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)", "jnp.array([0.1, -0.2])")],
     "key ignored"),
    ("04-get-ray", "get_ray", [("offset = sample_square(key)", "offset = jax.random.uniform(key, (2,))")],
     "jitter in [0, 1)"),
    ("04-get-ray", "get_ray", [("offset = sample_square(key)", "offset = jnp.zeros(2)")],
     "no jitter"),
    ("04-get-ray", "get_ray",
     [("(i + offset[0]) * camera.pixel_delta_u", "(j + offset[0]) * camera.pixel_delta_u"),
      ("(j + offset[1]) * camera.pixel_delta_v", "(i + offset[1]) * camera.pixel_delta_v")],
     "i and j swapped"),
    ("04-get-ray", "get_ray",
     [("rt.Ray(camera.center, pixel_sample - camera.center)", "rt.Ray(camera.center, pixel_sample)")],
     "direction is the pixel sample"),
    ("04-get-ray", "camera_rays",
     [("keys = jax.random.split(key, (height, width, samples_per_pixel))",
       ("keys = jnp.stack([key] * (height * width * samples_per_pixel)).reshape("
       "height, width, samples_per_pixel)"))],
     "one key for every sample"),
    ("04-get-ray", "camera_rays",
     [("keys = jax.random.split(key, (height, width, samples_per_pixel))",
       ("keys = jnp.stack([jax.random.split(key, samples_per_pixel)] * (height * width)).reshape("
       "height, width, samples_per_pixel)"))],
     "one key for every pixel"),
    ("04-get-ray", "camera_rays",
     [("jnp.arange(height), jnp.arange(width), indexing=\"ij\"",
       "jnp.arange(height), jnp.arange(width), indexing=\"xy\""),
      ("keys = jax.random.split(key, (height, width, samples_per_pixel))",
       "keys = jax.random.split(key, (width, height, samples_per_pixel))")],
     "columns and rows swapped"),
    ("05-practice-camera", "frame_all_three_balls", [("vfov=35.0", "vfov=0.6")], "vfov in radians"),
    ("05-practice-camera", "upside_down",
     [("lookfrom=(-2.0, 2.0, 1.0), lookat=(0.0, 0.0, -1.0), vup=(0.0, -1.0, 0.0)",
       "lookfrom=(-2.0, -2.0, 1.0), lookat=(0.0, 0.0, -1.0), vup=(0.0, 1.0, 0.0)")],
     "camera below the ground"),
    ("06-defocus-blur", "defocus_disk",
     [("jnp.tan(jnp.deg2rad(defocus_angle) / 2)", "jnp.tan(defocus_angle / 2)")],
     "degrees used as radians"),
    ("06-defocus-blur", "defocus_disk",
     [("jnp.tan(jnp.deg2rad(defocus_angle) / 2)", "jnp.tan(jnp.deg2rad(defocus_angle))")],
     "tan(theta) instead of tan(theta/2)"),
    ("06-defocus-blur", "defocus_disk",
     [("defocus_radius = focus_dist", "defocus_radius = 2 * focus_dist")],
     "diameter instead of radius"),
    ("06-defocus-blur", "defocus_disk", [("defocus_radius = focus_dist * ", "defocus_radius = ")],
     "focus_dist ignored"),
    ("06-defocus-blur", "defocus_ray",
     [("rt.Ray(ray_origin, pixel_sample - ray_origin)",
       "rt.Ray(ray_origin, pixel_sample - camera.center)")],
     "aimed from the camera centre"),
    ("06-defocus-blur", "defocus_ray",
     [("ray_origin = camera.center + p[0] * camera.defocus_disk_u + p[1] * camera.defocus_disk_v",
       "ray_origin = camera.center")],
     "ray starts at the centre"),
    ("06-defocus-blur", "defocus_ray",
     [("p = rt.sampling.random_in_unit_disk(key_lens)",
       "p = jax.random.uniform(key_lens, (2,), minval=-1.0, maxval=1.0)")],
     "square instead of disk"),
    ("06-defocus-blur", "defocus_ray",
     [("p = rt.sampling.random_in_unit_disk(key_lens)",
       ("r, a = jax.random.uniform(key_lens, (2,)) * jnp.array([1.0, 6.283185307])\n"
       "    p = r * jnp.array([jnp.cos(a), jnp.sin(a)])"))],
     "disk not uniform"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("exercise", "name", "edits", "mistake"), MISTAKES, ids=[f"{m[1]}: {m[3]}" for m in MISTAKES]
)
def test_each_known_mistake_loses_points_and_gets_its_hint(exercise, name, edits, mistake):
    result = grade(exercise, namespace(exercise, edits))[name]
    assert result.points < result.max_points, result.feedback()
    assert mistake in result.mistakes, result.feedback()
    assert result.hints[result.mistakes.index(mistake)] in result.feedback()


@pytest.mark.parametrize(
    ("edits", "at_fault"),
    [([("minval=-0.5, maxval=0.5", "minval=0.0, maxval=1.0")], "sample_square"),
     ([("(i + offset[0]) * camera.pixel_delta_u", "(j + offset[0]) * camera.pixel_delta_u"),
       ("(j + offset[1]) * camera.pixel_delta_v", "(i + offset[1]) * camera.pixel_delta_v")], "get_ray")],
)  # fmt: skip
def test_one_mistake_costs_one_question(edits, at_fault):
    """A function that calls an earlier one is graded with a correct version of it."""
    results = grade("04-get-ray", namespace("04-get-ray", edits))
    for name, result in results.items():
        if name == at_fault:
            assert result.points < result.max_points, name
        else:
            assert result.points == result.max_points, result.feedback()


def test_the_issue_s_named_mistakes_are_all_recognised():
    named = {m[3] for m in MISTAKES}
    for mistake in (
        "w not normalised", "cross product swapped (mirrored)", "w points forward",
        "degrees used as radians", "tan(theta) instead of tan(theta/2)", "requested aspect ratio",
        "viewport_v not negated", "no half-pixel offset", "jitter in [0, 1)",
        "one key for every sample", "one key for every pixel", "aimed from the camera centre",
    ):  # fmt: skip
        assert mistake in named


# Correct answers written differently from the reference.
EQUIVALENT = {
    "camera_basis": """
import numpy as np
def camera_basis(lookfrom, lookat, vup):
    f, a, up = (np.asarray(x, dtype=np.float64) for x in (lookfrom, lookat, vup))
    w = f - a
    w = w / np.sqrt(w @ w)
    u = np.cross(up, w)
    u /= np.linalg.norm(u)
    return [u, np.cross(w, u), w]
""",
    "viewport_size": """
import math
def viewport_size(vfov, focus_dist, image_width, aspect_ratio):
    height = 2 * focus_dist * math.tan(math.pi * vfov / 360)
    rows = max(1, int(image_width / aspect_ratio))
    return (image_width * height / rows, height)
""",
    "pixel_grid": """
def pixel_grid(center, w, focus_dist, viewport_u, viewport_v, image_width, image_height):
    du, dv = viewport_u / image_width, viewport_v / image_height
    middle = center - focus_dist * w
    first = middle - (image_width - 1) / 2 * du - (image_height - 1) / 2 * dv
    return first, du, dv
""",
    "sample_square": """
import jax
def sample_square(key):
    return jax.random.uniform(key, (2,)) - 0.5
""",
    "get_ray": """
import jax, jax.numpy as jnp
import raytrace as rt
def get_ray(camera, key, i, j):
    dx, dy = jax.random.uniform(key, (2,)) - 0.5
    target = camera.pixel00_loc + (i + dx) * camera.pixel_delta_u + (j + dy) * camera.pixel_delta_v
    d = target - camera.center
    return (camera.center, d / jnp.linalg.norm(d))
""",
    "camera_rays": """
import jax, jax.numpy as jnp
import raytrace as rt
def camera_rays(camera, key, samples_per_pixel):
    h, w = camera.image_height, camera.image_width
    def one(n, s):
        k = jax.random.fold_in(jax.random.fold_in(key, n), s)
        off = jax.random.uniform(k, (2,), minval=-0.5, maxval=0.5)
        p = camera.pixel00_loc + (n % w + off[0]) * camera.pixel_delta_u + (n // w + off[1]) * camera.pixel_delta_v
        return p - camera.center
    d = jax.vmap(jax.vmap(one, (None, 0)), (0, None))(jnp.arange(h * w), jnp.arange(samples_per_pixel))
    return rt.Ray(camera.center, d.reshape(h, w, samples_per_pixel, 3))
""",
    "defocus_ray": """
import jax, jax.numpy as jnp
import raytrace as rt
def defocus_ray(camera, key, i, j):
    k1, k2, k3 = jax.random.split(key, 3)
    dx, dy = jax.random.uniform(k1, (2,), minval=-0.5, maxval=0.5)
    r = jnp.sqrt(jax.random.uniform(k2))
    a = 2 * jnp.pi * jax.random.uniform(k3)
    origin = camera.center + r * jnp.cos(a) * camera.defocus_disk_u + r * jnp.sin(a) * camera.defocus_disk_v
    target = camera.pixel00_loc + (i + dx) * camera.pixel_delta_u + (j + dy) * camera.pixel_delta_v
    d = target - origin
    return rt.Ray(origin, 3.0 * d / jnp.linalg.norm(d))
""",
}


@pytest.mark.parametrize("label", list(EQUIVALENT))
def test_equivalent_answers_get_full_marks(label):
    name = label.split()[0]
    ns: dict = {}
    exec(EQUIVALENT[label], ns)  # noqa: S102
    result = run_question(registry.question(name), ns[name])
    if "not vmappable" in label:  # every mark but the one for working under jit
        failed = [c.name for c in result.checks if not c.passed]
        assert failed == ["works under jax.jit (traced i and j)"], result.feedback()
        return
    assert result.points == result.max_points, result.feedback()


@pytest.mark.parametrize("exercise", list(registry.EXERCISES))
def test_unwritten_answers_get_zero(exercise):
    def unwritten(*args):
        raise NotImplementedError

    for q in registry.exercise(exercise):
        result = run_question(q, unwritten)
        assert result.points == 0, result.feedback()
        assert "not written yet" in result.note


def test_a_missing_function_scores_zero_and_says_so():
    result = run_question(registry.question("camera_basis"), None)
    assert result.points == 0
    assert "camera_basis is not defined" in result.feedback()


def test_a_function_that_hangs_is_stopped_once_and_not_waited_for_again():
    calls = []

    def hangs(answer):
        calls.append(1)
        while True:
            pass

    q = Question("x", "f", "t", (Check("hangs", 1, hangs), Check("again", 2, hangs)))
    result = run_question(q, lambda: None, seconds_per_check=0.3)
    assert result.points == 0 and len(calls) == 1
    assert "gave up after 0.3 s" in result.checks[0].message
    assert "not run" in result.checks[1].message
    other = Question("x", "g", "t", (Check("passes", 2, lambda a: None),))
    assert run_question(other, lambda: None).points == 2  # the next question is unaffected


def test_huge_error_messages_are_cut_to_one_short_line():
    assert len(short("x" * 10_000)) == 300
    assert short("a\n\n  b") == "a b"


def test_time_limit_is_a_no_op_without_seconds():
    with time_limit(None):
        pass


def test_hidden_checks_are_scored_but_never_shown():
    def wrong(*args):
        return 0

    result = run_question(registry.question("camera_basis"), wrong)
    hidden = [c for c in registry.question("camera_basis").checks if c.hidden]
    assert hidden
    text = result.feedback() + json.dumps(result.to_dict())
    for c in hidden:
        assert c.name not in text
    assert result.to_dict()["hidden_checks"]["total"] == len(hidden)


# --- the notebooks and their one source --------------------------------------------------------------


def test_committed_student_notebooks_are_what_the_sources_build():
    stale = notebooks.stale(SOURCE, STUDENT)
    assert not stale, f"stale: {stale}; rebuild with: raytrace exercises"
    built = set(notebooks.build(SOURCE, STUDENT))
    assert built == set(STUDENT.glob("*.ipynb")), "a notebook without a source, or the reverse"


@pytest.mark.parametrize("path", sorted(STUDENT.glob("*.ipynb")), ids=lambda p: p.name)
def test_student_notebooks_hold_no_solution_no_hidden_check_no_output(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    text = path.read_text(encoding="utf-8")
    assert notebooks.BEGIN not in text and notebooks.END not in text
    code = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    exercise = nb["metadata"]["raytrace"]["exercise"]
    source = (SOURCE / f"{exercise}.py").read_text(encoding="utf-8")
    for _kind, cell in notebooks.parse(source):
        inside = False
        for line in cell.split("\n"):
            if line.strip() == notebooks.BEGIN:
                inside = True
            elif line.strip() == notebooks.END:
                inside = False
            elif inside and len(line.strip()) > 12:
                assert line.strip() not in code, f"solution line leaked: {line}"
    for q in registry.exercise(exercise):
        for c in q.checks:
            if c.hidden:
                assert c.name not in text, f"hidden check named in the notebook: {c.name}"
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None
    assert "raise NotImplementedError()" in text


def test_the_setup_cell_installs_raytrace_only_when_missing():
    nb = json.loads((STUDENT / "01-camera-basis.ipynb").read_text(encoding="utf-8"))
    setup = "".join(nb["cells"][1]["source"])
    assert 'find_spec("raytrace") is None' in setup
    assert "pip" in setup


def test_student_code_replaces_each_solution_and_keeps_the_rest():
    code = "def f(x):\n    y = 1\n    ### BEGIN SOLUTION\n    y = x * 2\n    ### END SOLUTION\n    return y"
    assert notebooks.student_code(code) == (
        "def f(x):\n    y = 1\n    # YOUR CODE HERE\n    raise NotImplementedError()\n    return y"
    )
    assert notebooks.solution_code(code) == "def f(x):\n    y = 1\n    y = x * 2\n    return y"


@pytest.mark.parametrize(
    ("code", "message"),
    [
        ("### BEGIN SOLUTION\nx = 1", "without ### END"),
        ("x = 1\n### END SOLUTION", "without ### BEGIN"),
        ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION", "nested"),
    ],
)
def test_broken_solution_markers_are_named(code, message):
    with pytest.raises(notebooks.SourceError, match=message):
        notebooks.student_code(code, "ex.py")


def test_parse_reads_markdown_and_code_cells():
    cells = notebooks.parse("# %% [markdown]\n# # Title\n# text\n\n# %%\nx = 1\n")
    assert cells == [("markdown", "# Title\ntext"), ("code", "x = 1")]
    with pytest.raises(notebooks.SourceError, match="unknown cell header"):
        notebooks.parse("# %% [raw]\n")


def test_raytrace_exercises_rebuilds_and_check_names_what_is_stale(tmp_path, capsys):
    from raytrace import cli

    source, out = tmp_path / "source", tmp_path / "out"
    shutil.copytree(SOURCE, source)
    out.mkdir()
    assert cli.main(["exercises", "--source", str(source), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in STUDENT.glob("*.ipynb"))
    assert cli.main(["exercises", "--source", str(source), "--out", str(out), "--check"]) == 0
    first = min(source.glob("*.py"))
    first.write_text(first.read_text(encoding="utf-8") + "\n# %%\nx = 1\n", encoding="utf-8")
    capsys.readouterr()
    assert cli.main(["exercises", "--source", str(source), "--out", str(out), "--check"]) == 1
    assert f"stale: {out / (first.stem + '.ipynb')}" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("name", "metadata", "expected"),
    [
        ("anything.ipynb", {"raytrace": {"exercise": "04-get-ray"}}, "04-get-ray"),
        ("alice-03-viewport-and-pixels.ipynb", {}, "03-viewport-and-pixels"),
        ("ex2_bob.ipynb", {}, "02-field-of-view"),
        ("06 carol.ipynb", {}, "06-defocus-blur"),
        ("homework.ipynb", {}, None),
    ],
)
def test_the_grader_tells_the_exercise_from_metadata_or_file_name(name, metadata, expected):
    from raytrace.grading.submissions import Entry, exercise_of

    entry = Entry(Path(name), name)
    assert exercise_of({"cells": [], "metadata": metadata}, entry, None)[0] == expected
    assert exercise_of({"cells": [], "metadata": metadata}, entry, "01-camera-basis")[0] == (
        "01-camera-basis"
    )  # the instructor's word wins
