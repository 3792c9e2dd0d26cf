"""The exercise checks, in process: solutions score full marks, equivalent answers written
differently do too, every known mistake loses points and gets its named hint, and the committed
student notebooks are exactly what the sources build (no solution, no hidden check in them).

The mistakes are injected by editing the solution's source text, as a student would get it
wrong, not by calling the detectors: a detector that stopped matching would fail here.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from unittest import mock

import pytest

from raytrace.grading import GRADING_ENV, notebooks, registry, run_question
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
    # As the grader's kernel runs it: cells that only show things (exercise 5's live viewer)
    # are skipped.
    with mock.patch.dict(os.environ, {GRADING_ENV: "1"}):
        exec(compile(code, f"<{exercise} solution>", "exec"), ns)  # noqa: S102 - the solution
    return ns


def grade(exercise: str, ns: dict, only: str | None = None) -> dict:
    """Every question of the exercise, or only the question ``only`` (the rest cost time)."""
    return {
        q.name: run_question(q, ns.get(q.name))
        for q in registry.exercise(exercise)
        if only is None or q.name == only
    }


# What no hint, check name or message may hold: code a student could paste, an expected vector,
# the repr of a NumPy scalar.
CODE_LIKE = re.compile(
    r"\b(cross|unit|sqrt|tan|asin|atan|radians|deg2rad|int|round|max|uniform|normal|split|fold_in)"
    r"\(|minval|maxval|\bnp\.|\bjnp\.|\bjax\.random|np\.float|float64\(|expected [\[(]"
    r"|\b\w+ = [^=]|[-+] 0\.5\b|\* -?[uvw]\b|\bsubtract 0\.5"
    r"|chi-square|degrees of freedom"  # jargon: say what is not uniform
    , re.IGNORECASE,
)  # fmt: skip


def first_message(result) -> str:
    """The first failing check's message: what the student reads first."""
    return next(c.message for c in result.checks if not c.passed)


def assert_no_code(text: str) -> None:
    found = CODE_LIKE.search(text)
    assert found is None, f"code-like text {found.group(0)!r} in: {text}"


WHOLE = re.compile(r'#\s*Whole question, "([^"]+)":\s*(.*)')


def whole_question_slips(exercise: str, question: str) -> dict[str, str]:
    """The slips an exercise's source marks as breaking the whole idea of a question (so they
    may cost more than half its points): ``# Whole question, "TAG": why`` lines inside the
    solution of that question's function (the students' notebooks never hold them)."""
    path = exercise_source(exercise)
    found = {}
    for kind, text in notebooks.parse(path.read_text(encoding="utf-8")):
        if kind != "code" or f"def {question}(" not in text:
            continue
        inside = False
        for line in text.split("\n"):
            inside = {notebooks.BEGIN: True, notebooks.END: False}.get(line.strip(), inside)
            match = WHOLE.search(line) if inside else None
            if match:
                found[match.group(1)] = match.group(2)
    return found


def exercise_source(exercise: str) -> Path:
    return SOURCE / f"{exercise}.py"


def assert_charged_once(exercise: str, name: str, result, whole: str | None = None) -> None:
    """One slip costs at most half of its question's points, unless the exercise's source marks
    it as breaking the whole idea of the question."""
    lost = result.max_points - result.points
    if 2 * lost > result.max_points:
        assert whole, f"one slip lost {lost}/{result.max_points}: {result.feedback()}"
        marked = whole_question_slips(exercise, name)
        assert whole in marked, f"{exercise}'s source does not mark {whole!r}: {marked}"


@pytest.mark.parametrize("exercise", list(registry.EXERCISES))
def test_solutions_get_full_marks(exercise):
    for name, result in grade(exercise, namespace(exercise)).items():
        assert result.points == result.max_points, result.feedback()
        assert not result.hints, name


def test_a_right_answer_gets_full_marks_whatever_the_run_draws():
    """The hidden checks draw new inputs every run: a right answer must pass on all of them.
    descent_step once lost a point on 17 of 300 run seeds (float32 rounding against a fixed
    tolerance), and fit_vfov on seeds 54 and 128 (a right first step that carried vfov past
    the target, on 128 farther than it started)."""
    ns = namespace("07-fit-the-camera")
    step = registry.question("descent_step")
    for seed in range(100):
        result = run_question(step, ns["descent_step"], seed=seed)
        assert result.points == result.max_points, (seed, result.feedback())
    result = run_question(registry.question("fit_vfov"), ns["fit_vfov"], seed=128)
    assert result.points == result.max_points, result.feedback()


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
       "keys = jnp.broadcast_to(key, (height, width, samples_per_pixel))")],
     "one key for every sample"),
    ("04-get-ray", "camera_rays",
     [("keys = jax.random.split(key, (height, width, samples_per_pixel))",
       ("keys = jnp.broadcast_to(jax.random.split(key, samples_per_pixel), "
        "(height, width, samples_per_pixel))"))],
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
     "camera below the ground", "turned without vup"),
    ("07-fit-the-camera", "image_loss",
     [("return jnp.mean((image - target) ** 2)", "return jnp.sum((image - target) ** 2)")],
     "summed, not averaged"),
    ("07-fit-the-camera", "image_loss",
     [("return jnp.mean((image - target) ** 2)", "return jnp.sqrt(jnp.mean((image - target) ** 2))")],
     "square root taken"),
    ("07-fit-the-camera", "descent_step",
     [("params[name] - learning_rate * grads[name]", "params[name] + learning_rate * grads[name]")],
     "steps uphill"),
    ("07-fit-the-camera", "descent_step",
     [("params[name] - learning_rate * grads[name]", "params[name] - grads[name]")],
     "learning rate ignored"),
    ("07-fit-the-camera", "fit_vfov",
     [('{"vfov": gradient(params["vfov"])}', '{"vfov": -gradient(params["vfov"])}')],
     "fit goes uphill"),
    ("07-fit-the-camera", "fit_vfov", [("    for _ in range(steps):", "    for _ in range(1):")],
     "steps ignored"),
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
    ("06-defocus-blur", "defocus_ray",
     [("random_in_unit_disk(key_lens)", "random_in_unit_disk(key_pixel)")],
     "lens point follows the jitter"),
    ("05-practice-camera", "metal_ball_fills_80_percent",
     [("(1.0, 1.0, 2.0), (1.0, 0.0, -1.0)", "(1.0, 0.3, -0.25), (1.0, 0.0, -1.0)"),
      ("vfov=2 * math.degrees(math.atan(half_height))",
       "vfov=2 * math.degrees(math.asin(0.5 / d)) / 0.8")],
     "the angle scaled, not its tangent"),
]  # fmt: skip

# Mistakes no hint names: each must lose points, and the first failing check must say what the
# function did (the pattern), in words without code. (exercise, question, edits, pattern)
SYMPTOMS = [
    ("01-camera-basis", "camera_basis", [("v = jnp.cross(w, u)", "v = vup")],
     r"v for lookfrom=\(-2, 2, 1\).* is [\d.]+ degrees away from the picture's up"),
    ("01-camera-basis", "camera_basis", [("jnp.linalg.norm(lookfrom - lookat)", "jnp.linalg.norm(lookfrom)")],
     r"w for lookfrom=\(0, 0, 0\), lookat=\(0, 0, -1\), vup=\(0, 1, 0\) contains NaN"),
    ("01-camera-basis", "camera_basis", [("return u, v, w", "return w, v, u")],
     r"w .* is 90 degrees away from"),
    ("01-camera-basis", "camera_basis", [("u = jnp.cross(vup, w)", "u = jnp.cross(vup, lookat)")],
     r"u for .* degrees away from the camera's right"),
    ("02-field-of-view", "viewport_size", [("h = math.tan(theta / 2)", "h = math.tan(theta / 4)")],
     r"viewport_height for vfov=90.* is 0.4142 times what it should be"),
    ("02-field-of-view", "viewport_size",
     [("viewport_height * (image_width / image_height)", "viewport_height * (image_height / image_width)")],
     r"the viewport's width over its height is 0\.56"),
    ("02-field-of-view", "image_height_for",
     [("max(1, int(image_width / aspect_ratio))", "max(1, image_width / aspect_ratio)")],
     (r"for image_width=400, aspect_ratio=1.778 it returned 225.0, a float: a height in pixels "
     r"should be an int")),
    ("02-field-of-view", "image_height_for",
     [("int(image_width / aspect_ratio)", "int(image_width * aspect_ratio)")],
     r"711 rows for image_width=400, aspect_ratio=1.778: that makes the aspect ratio 0.5626",
     "ratio inverted"),
    ("03-viewport-and-pixels", "viewport_vectors", [("viewport_width * u", "viewport_width * v")],
     r"viewport_u .* degrees away from the camera's right"),
    ("03-viewport-and-pixels", "viewport_vectors", [("viewport_height * -v", "viewport_height * -u")],
     r"viewport_v .* is 90 degrees away from the way down the picture"),
    ("03-viewport-and-pixels", "pixel_grid",
     [("viewport_upper_left + 0.5 * (pixel_delta_u + pixel_delta_v)",
       "viewport_upper_left + pixel_delta_u + pixel_delta_v")],
     r"pixel00_loc is off the centre of the top-left pixel by 0.5 pixel to the right and 0.5 pixel down"),
    ("03-viewport-and-pixels", "pixel_grid",
     [("- viewport_u / 2 - viewport_v / 2", "- viewport_u - viewport_v / 2")],
     r"pixel00_loc is off the centre of the top-left pixel by 8 pixels to the left$"),
    ("03-viewport-and-pixels", "pixel_grid",
     [("viewport_u / image_width", "viewport_u / (image_width - 1)")],
     r"pixel_delta_u for a 16 x 9 image points along viewport_u but its length is 6.7% too large"),
    ("04-get-ray", "sample_square",
     [("minval=-0.5, maxval=0.5)", "minval=-0.5, maxval=0.5) * 0.5")],
     r"the first offset \(across\) never goes below -0.2\d* and never goes above 0.2"),
    ("04-get-ray", "sample_square",
     [("jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)",
       "jnp.full(2, jax.random.uniform(key, minval=-0.5, maxval=0.5))")],
     r"the two offsets move together \(correlation 1.00"),
    ("04-get-ray", "sample_square", [("(2,), minval", "(3,), minval")],
     r"should have 2 components, got shape \(3,\)"),
    ("04-get-ray", "sample_square",
     [("jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)",
       "jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5) ** 3 * 4")],
     (r"the first offset \(across\) is not spread evenly over the range it covers: \d+% of its "
     r"values fall in the \w+ tenth from the left of that range")),
    ("04-get-ray", "get_ray", [("(j + offset[1])", "(j + 0.0)")],
     r"rays for pixel \(i=3, j=2\): the jitter down \(in pixels\) is always -?0: nothing varies"),
    ("04-get-ray", "get_ray",
     [("rt.Ray(camera.center, pixel_sample - camera.center)",
       "rt.Ray(camera.pixel00_loc, pixel_sample - camera.center)")],
     r"the rays start up to [\d.]+ units away from the camera centre"),
    ("04-get-ray", "get_ray", [("pixel_sample - camera.center)", "camera.center - pixel_sample)")],
     r"some rays for pixel \(i=2, j=1\) never reach the viewport"),
    ("04-get-ray", "get_ray", [("(i + offset[0])", "(int(i) + offset[0])")],
     r"get_ray fails under jax.jit, where i and j are traced"),
    ("04-get-ray", "get_ray", [("offset = sample_square(key)", "offset = sample_square(key) + 0.5")],
     (r"rays for pixel \(i=2, j=1\) cross the viewport on average at pixel \(2.\d+, 1.\d+\), off "
     r"that pixel's centre")),
    ("04-get-ray", "camera_rays",
     [("    per_sample = jax.vmap(",
       ("    keys = jax.vmap(jax.vmap(lambda n: jax.random.split(jax.random.fold_in(key, n), "
       "samples_per_pixel)))(rows + columns)\n    per_sample = jax.vmap("))],
     r"pixels \(i=1, j=0\) and \(i=0, j=1\) got the same jitter in every sample"),
    ("04-get-ray", "camera_rays",
     [("jax.random.split(key, (height, width, samples_per_pixel))",
       "jnp.repeat(jax.random.split(key, (height, 1, samples_per_pixel)), width, axis=1)")],
     r"pixels \(i=0, j=0\) and \(i=1, j=0\) got the same jitter"),
    ("04-get-ray", "camera_rays",
     [("jax.random.split(key, (height, width, samples_per_pixel))",
       "jnp.repeat(jax.random.split(key, (height, width, 1)), samples_per_pixel, axis=2)")],
     r"samples 0 and 1 of pixel \(i=0, j=0\) are the same ray"),
    ("04-get-ray", "camera_rays",
     [("per_pixel(camera, keys, columns, rows)", "per_pixel(camera, keys, rows, columns)")],
     (r"ray \[row 0, column 1, sample 0\] crosses the viewport at pixel \([\d.]+, [\d.]+\), "
     r"outside its own pixel")),
    ("05-practice-camera", "upside_down", [("vup=(0.0, -1.0, 0.0)", "vup=(0.766, -0.643, 0.0)")],
     r"the picture is turned 111 degrees anticlockwise; upside down is 180 \(within 10\)"),
    ("05-practice-camera", "upside_down", [("vup=(0.0, -1.0, 0.0)", "vup=(0.0, 1.0, 0.0)")],
     r"the picture is the right way up"),
    ("05-practice-camera", "upside_down",
     [("lookfrom=(-2.0, 2.0, 1.0), lookat=(0.0, 0.0, -1.0)", "lookfrom=(0.0, 0.0, -1.0), lookat=(-2.0, 2.0, 1.0)")],
     r"lookfrom \(0, 0, -1\) is inside the blue ball"),
    ("05-practice-camera", "metal_ball_fills_80_percent", [("math.asin(0.5 / d)", "math.asin(1.0 / d)")],
     r"the metal ball fills [\d.]+% of the image height, outside 77% to 83%"),
    ("05-practice-camera", "centre_the_glass_ball",
     [("lookat=(-1.0, 0.0, -1.0), vfov=30.0", "lookat=(0.0, 0.0, -1.2), vfov=30.0")],
     r"the glass ball's centre lands at pixel \([\d.]+, [\d.]+\); the image centre is \(200, 112.5\)",
     "not centred"),
    ("05-practice-camera", "frame_all_three_balls", [("lookfrom=(0.0, 2.0, 3.0)", "lookfrom=(0.0, 0.5, 0.2)")],
     r"cut off by an edge: the blue ball, .*\(the \w+ ball spans x -?\d+\.\.-?\d+, y"),
    ("06-defocus-blur", "defocus_disk", [("defocus_radius * u, defocus_radius * v", "u, v")],
     r"the length of defocus_disk_u for defocus_angle 10 at focus_dist 3.4 is"),
    ("06-defocus-blur", "defocus_disk", [("defocus_radius * u, defocus_radius * v", "defocus_radius * u, defocus_radius * u")],
     r"defocus_disk_v for defocus_angle 10 at focus_dist 3.4 is 90 degrees away from the line of v"),
    ("06-defocus-blur", "defocus_ray",
     [("p = rt.sampling.random_in_unit_disk(key_lens)", "p = offset")],
     r"76% of the ray origins lie within half the disk's radius"),
    ("06-defocus-blur", "defocus_ray",
     [("key_pixel, key_lens = jax.random.split(key)", "key_pixel, key_lens = key, key")],
     r"the lens point follows the pixel jitter"),
    ("06-defocus-blur", "defocus_ray",
     [("offset = jax.random.uniform(key_pixel, (2,), minval=-0.5, maxval=0.5)", "offset = jnp.zeros(2)")],
     r"where the rays cross the focus plane, the jitter across \(in pixels\) is always 0"),
    ("06-defocus-blur", "defocus_ray",
     [("(key_pixel, (2,), minval=-0.5, maxval=0.5)", "(key_pixel, (2,), minval=-0.25, maxval=0.25)")],
     r"the jitter across \(in pixels\) never goes below -0.2\d* and never goes above 0.2"),
    ("06-defocus-blur", "defocus_ray",
     [("(key_pixel, (2,), minval=-0.5, maxval=0.5)", "(key_pixel, (2,), minval=0.0, maxval=1.0)")],
     r"\d+% of the rays for pixel \(i=2, j=1\) cross the focus plane outside that pixel"),
    ("06-defocus-blur", "defocus_ray",
     [("ray_origin = camera.center + p[0]", "ray_origin = camera.center + 0.3 * camera.w + p[0]")],
     r"the ray origins are up to 0.3 units off the lens plane"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("exercise", "name", "edits", "pattern", "whole"), [(*m, None)[:5] for m in SYMPTOMS],
    ids=[f"{m[1]}: {m[2][0][1][:40]}" for m in SYMPTOMS],
)  # fmt: skip
def test_each_unnamed_mistake_loses_points_and_says_what_it_did(exercise, name, edits, pattern,
                                                                 whole):  # fmt: skip
    result = grade(exercise, namespace(exercise, edits), only=name)[name]
    assert result.points < result.max_points, result.feedback()
    assert re.search(pattern, first_message(result)), result.feedback()
    assert_no_code(result.feedback())
    assert_charged_once(exercise, name, result, whole)


def test_a_camera_below_the_ground_loses_one_check():
    """Below the ground but upside down: only the ground check fails (not the valid-settings
    check as well)."""
    edits = [("lookfrom=(-2.0, 2.0, 1.0), lookat=(0.0, 0.0, -1.0), vup=(0.0, -1.0, 0.0)",
              "lookfrom=(-2.0, -2.0, 1.0), lookat=(0.0, 0.0, -1.0), vup=(0.0, -1.0, 0.0)")]  # fmt: skip
    result = grade("05-practice-camera", namespace("05-practice-camera", edits), only="upside_down")
    failed = [c.name for c in result["upside_down"].checks if not c.passed]
    assert failed == ["the camera stays above the ground"], result["upside_down"].feedback()
    assert "lookfrom (-2, -2, 1) is below the ground" in result["upside_down"].feedback()


def test_the_jit_check_judges_jit_only():
    """A wrong get_ray that jits fine passes the jit check; a right one that does not jit fails
    only the jit check."""
    jit = "works under jax.jit, as without it (traced i and j)"
    swapped = [("(i + offset[0]) * camera.pixel_delta_u", "(j + offset[0]) * camera.pixel_delta_u"),
               ("(j + offset[1]) * camera.pixel_delta_v", "(i + offset[1]) * camera.pixel_delta_v")]  # fmt: skip
    result = grade("04-get-ray", namespace("04-get-ray", swapped), only="get_ray")["get_ray"]
    assert result.points < result.max_points
    assert next(c for c in result.checks if c.name == jit).passed, result.feedback()
    concrete = [("(i + offset[0])", "(int(i) + offset[0])")]
    result = grade("04-get-ray", namespace("04-get-ray", concrete), only="get_ray")["get_ray"]
    assert [c.name for c in result.checks if not c.passed] == [jit], result.feedback()


def test_lens_points_off_the_plane_are_not_called_a_non_uniform_disk():
    edits = [
        ("ray_origin = camera.center + p[0]", "ray_origin = camera.center + 0.3 * camera.w + p[0]")
    ]
    result = grade("06-defocus-blur", namespace("06-defocus-blur", edits), only="defocus_ray")
    assert not result["defocus_ray"].mistakes, result["defocus_ray"].feedback()


def test_no_hint_or_check_name_holds_code_a_student_could_paste():
    for q in registry.QUESTIONS.values():
        assert_no_code(q.title)
        for check in q.checks:
            assert_no_code(check.name)
        for mistake in q.mistakes:
            assert_no_code(mistake.hint)
    for bad in ("Use u = unit(cross(vup, w))", "use minval=-0.5", "expected [0.7071, -0., 0.7071]",
                "got np.float64(3.0)", "Subtract 0.5", "viewport_height * -v",
                "chi-square 964001003.3 on 9 degrees of freedom"):  # fmt: skip
        assert CODE_LIKE.search(bad), bad


def test_numbers_print_as_a_student_writes_them():
    import numpy as np

    from raytrace.grading.probe import fmt

    assert fmt(np.float64(3.0)) == "3"
    assert fmt((np.float64(-2.0), np.float32(0.5), -0.0)) == "(-2, 0.5, 0)"
    assert fmt(np.array([[1.0, 2.0], [3.0, 4.0]])) == "((1, 2), (3, 4))"
    assert fmt("x") == "'x'" and fmt(object()) == "object"


@pytest.mark.parametrize(
    ("exercise", "name", "edits", "mistake", "whole"), [(*m, None)[:5] for m in MISTAKES],
    ids=[f"{m[1]}: {m[3]}" for m in MISTAKES],
)  # fmt: skip
def test_each_known_mistake_loses_points_and_gets_its_hint(exercise, name, edits, mistake, whole):
    result = grade(exercise, namespace(exercise, edits), only=name)[name]
    assert result.points < result.max_points, result.feedback()
    assert mistake in result.mistakes, result.feedback()
    assert result.hints[result.mistakes.index(mistake)] in result.feedback()
    assert_no_code(result.feedback())
    assert first_message(result), result.feedback()
    assert_charged_once(exercise, name, result, whole)


@pytest.mark.parametrize(
    ("exercise", "edits", "at_fault", "graded_with"),
    [("04-get-ray", [("minval=-0.5, maxval=0.5", "minval=0.0, maxval=1.0")], "sample_square",
      {"get_ray": "rays for pixel (i, j) aim at that pixel's centre",
       "camera_rays": "every ray crosses the viewport inside its own pixel"}),
     ("04-get-ray", [("(i + offset[0]) * camera.pixel_delta_u", "(j + offset[0]) * camera.pixel_delta_u"),
       ("(j + offset[1]) * camera.pixel_delta_v", "(i + offset[1]) * camera.pixel_delta_v")], "get_ray",
      {"camera_rays": "every ray crosses the viewport inside its own pixel"}),
     ("02-field-of-view", [("max(1, int(image_width / aspect_ratio))", "max(1, math.ceil(image_width / aspect_ratio))")],
      "image_height_for", {"viewport_size": "the width over the height is the image's real ratio"}),
     ("06-defocus-blur", [("jnp.tan(jnp.deg2rad(defocus_angle) / 2)", "jnp.tan(defocus_angle / 2)")],
      "defocus_disk", {})],
    ids=["sample_square", "get_ray", "image_height_for", "defocus_disk"],
)  # fmt: skip
def test_one_mistake_costs_one_question(exercise, edits, at_fault, graded_with):
    """A function that calls an earlier one is graded with a correct version of it, and the
    feedback says where the student's own helper would have made it fail."""
    results = grade(exercise, namespace(exercise, edits))
    for name, result in results.items():
        if name == at_fault:
            assert result.points < result.max_points, name
        else:
            assert result.points == result.max_points, result.feedback()
        if name in graded_with:
            helpers = " and ".join(registry.question(name).helpers)
            assert f"checked with a correct {helpers}" in result.note, result.feedback()
            assert f"would fail '{graded_with[name]}" in result.note, result.feedback()
        else:
            assert "checked with a correct" not in result.note, result.feedback()
        assert_no_code(result.feedback())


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
    "upside_down tilted 5 degrees": """
def upside_down():
    return dict(lookfrom=(-2.0, 2.0, 1.0), lookat=(0.0, 0.0, -1.0), vup=(0.09, -1.0, 0.0))
""",
    "metal_ball_fills_80_percent from far": """
import math
def metal_ball_fills_80_percent():
    lookfrom, lookat = (6.0, 4.0, 5.0), (1.0, 0.0, -1.0)
    s = 0.5 / math.dist(lookfrom, lookat)
    return dict(lookfrom=lookfrom, lookat=lookat, vfov=math.degrees(2 * math.atan(s / math.sqrt(1 - s * s) / 0.8)))
""",
    # The fix lesson 03 teaches: one key for each draw. get_ray is graded with a correct
    # sample_square, then run with this one for the "with your own" note, which must stay empty.
    "get_ray with a sample_square that splits its key": """
import jax, jax.numpy as jnp
import raytrace as rt
def sample_square(key):
    kx, ky = jax.random.split(key)
    return jnp.array([jax.random.uniform(kx, minval=-0.5, maxval=0.5),
                      jax.random.uniform(ky, minval=-0.5, maxval=0.5)])
def get_ray(camera, key, i, j):
    offset = sample_square(key)
    target = camera.pixel00_loc + (i + offset[0]) * camera.pixel_delta_u + (j + offset[1]) * camera.pixel_delta_v
    return rt.Ray(camera.center, target - camera.center)
""",
    # As JAX's documentation writes them: jitted functions, jax.random.ball, jax.tree.map.
    "sample_square jitted": """
import jax
sample_square = jax.jit(lambda key: jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5))
""",
    "get_ray jitted": """
import jax
import raytrace as rt
@jax.jit
def get_ray(camera, key, i, j):
    offset = jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)
    target = camera.pixel00_loc + (i + offset[0]) * camera.pixel_delta_u + (j + offset[1]) * camera.pixel_delta_v
    return rt.Ray(camera.center, target - camera.center)
""",
    "defocus_ray with jax.random.ball": """
import jax
import raytrace as rt
def defocus_ray(camera, key, i, j):
    k_pixel, k_lens = jax.random.split(key)
    dx, dy = jax.random.uniform(k_pixel, (2,), minval=-0.5, maxval=0.5)
    p = jax.random.ball(k_lens, 2)
    origin = camera.center + p[0] * camera.defocus_disk_u + p[1] * camera.defocus_disk_v
    target = camera.pixel00_loc + (i + dx) * camera.pixel_delta_u + (j + dy) * camera.pixel_delta_v
    return rt.Ray(origin, target - origin)
""",
    "camera_rays with jax.tree.map": """
import jax, jax.numpy as jnp
import raytrace as rt
def camera_rays(camera, key, samples_per_pixel):
    h, w = camera.image_height, camera.image_width
    keys = jax.random.split(key, h * w * samples_per_pixel)
    n = jnp.arange(h * w * samples_per_pixel) // samples_per_pixel
    def one(k, n):
        off = jax.random.uniform(k, (2,), minval=-0.5, maxval=0.5)
        p = camera.pixel00_loc + (n % w + off[0]) * camera.pixel_delta_u + (n // w + off[1]) * camera.pixel_delta_v
        return rt.Ray(camera.center, p - camera.center)
    rays = jax.vmap(one)(keys, n)
    return jax.tree.map(lambda x: x.reshape(h, w, samples_per_pixel, 3), rays)
""",
    "image_height_for by floor division": """
import math
def image_height_for(image_width, aspect_ratio):
    return max(1, math.floor(image_width / aspect_ratio))
""",
}


def test_an_answer_in_jax_scalars_gets_full_marks():
    ns: dict = {}
    exec(  # noqa: S102
        "import jax.numpy as jnp\n"
        "def viewport_size(vfov, focus_dist, image_width, aspect_ratio):\n"
        "    h = 2 * jnp.tan(jnp.deg2rad(vfov) / 2) * focus_dist\n"
        "    return h * image_width / max(1, int(image_width / aspect_ratio)), h\n",
        ns,
    )
    result = run_question(registry.question("viewport_size"), ns["viewport_size"])
    assert result.points == result.max_points, result.feedback()


@pytest.mark.parametrize("label", list(EQUIVALENT))
def test_equivalent_answers_get_full_marks(label):
    name = label.split()[0]
    ns: dict = {}
    exec(EQUIVALENT[label], ns)  # noqa: S102
    result = run_question(registry.question(name), ns[name])
    if "not vmappable" in label:  # every mark but the one for working under jit
        failed = [c.name for c in result.checks if not c.passed]
        assert failed == ["works under jax.jit, as without it (traced i and j)"], result.feedback()
        return
    assert result.points == result.max_points, result.feedback()
    assert "would fail" not in result.note, result.feedback()  # no false alarm on a helper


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


def test_a_failed_hidden_check_says_what_the_function_did_without_naming_the_check():
    """Right near the origin, wrong far from it: only a hidden check sees it, and the feedback
    still says what went wrong there."""
    import jax.numpy as jnp

    def wrong_far_away(lookfrom, lookat, vup):
        lookfrom, lookat = jnp.asarray(lookfrom, float), jnp.asarray(lookat, float)
        w = lookfrom - lookat
        w = w / jnp.linalg.norm(w)
        u = jnp.cross(jnp.asarray(vup, float), w)
        u = u / jnp.linalg.norm(u)
        v = jnp.cross(w, u) * jnp.where(jnp.abs(lookfrom).max() > 100, 2.0, 1.0)
        return u, v, w

    question = registry.question("camera_basis")
    result = run_question(question, wrong_far_away)
    public = [c for c in result.checks if not c.hidden]
    assert all(c.passed for c in public) and result.points < result.max_points
    text = result.feedback()
    assert re.search(r"on an input of this run: v .* is 2 long", text), text
    for check in question.checks:
        if check.hidden:
            assert check.name not in text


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
    from raytrace.grading.submissions import Entry, exercise_of, parse

    entry = Entry(Path(name), name)
    nb = parse(json.dumps({"cells": [], "metadata": metadata}).encode())
    assert exercise_of(nb, entry, None)[0] == expected
    assert exercise_of(nb, entry, "01-camera-basis")[0] == (
        "01-camera-basis"
    )  # the instructor's word wins


def mistake_table() -> str:
    """The closing note's table: every mistake tried, its points and the first line of its
    feedback (the first failing check's message, and the hint where one is named). Print it with
    ``.venv/bin/python tests/test_exercises.py``."""
    rows = ["| exercise | question | mistake (edit to the solution) | points | first line of feedback |",
            "|---|---|---|---|---|"]  # fmt: skip
    for exercise, name, edits, label, whole in [(*m, None)[:5] for m in [*MISTAKES, *SYMPTOMS]]:
        result = grade(exercise, namespace(exercise, edits), only=name)[name]
        edit = "; ".join(f"`{old}` -> `{new}`" for old, new in edits)
        edit = edit if len(edit) < 140 else edit[:137] + "..."
        named = label if label in result.mistakes else ""
        first = first_message(result) if result.points < result.max_points else "(full marks!)"
        hint = f" Hint: {result.hints[0]}" if result.hints else ""
        text = f"{first}{hint}".replace("|", "\\|")
        what = f"{named}: {edit}" if named else edit
        points = f"{result.points}/{result.max_points}" + (f" (whole question: {whole})" if whole else "")
        rows.append(f"| {exercise} | {name} | {what.replace('|', '/')} | {points} | {text} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(mistake_table())
