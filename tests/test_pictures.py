"""The exercises' pictures measure what a student's function did, and say it under the panel.

No rendering here: the panels that show a mistake a render hides (sample points in pixel squares,
lens points, the practice tasks' targets) are computed from a few hundred rays, so these run in
seconds. The notebooks' own runs (tests/test_notebooks.py) draw every picture end to end.
"""

import math
import re

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import raytrace as rt
from raytrace.grading import GRADING_ENV, pictures


def shifted_get_ray(shift):
    """The library's get_ray with the jitter moved by ``shift`` pixels: 0.5 is a [0, 1) jitter."""

    def get_ray(camera, key, i, j):
        offset = jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5) + shift
        target = (
            camera.pixel00_loc
            + (i + offset[0]) * camera.pixel_delta_u
            + (j + offset[1]) * camera.pixel_delta_v
        )
        return rt.Ray(camera.center, target - camera.center)

    return get_ray


def offset_range(note: str, axis: str) -> tuple[float, float]:
    low, high = re.search(rf"{axis} ([+-]\d\.\d\d) to ([+-]\d\.\d\d)", note).groups()
    return float(low), float(high)


def test_rays_are_found_in_the_pixel_they_were_made_for():
    camera = pictures.grid_camera()
    origin, direction = pictures._pixel_rays(rt.get_ray, camera, samples=16)
    xy = pictures.on_viewport(camera, origin, direction)
    rows, columns = np.meshgrid(np.arange(camera.image_height), np.arange(camera.image_width),
                                indexing="ij")  # fmt: skip
    np.testing.assert_array_equal(
        np.floor(xy[..., 0]), np.broadcast_to(columns[..., None], (3, 5, 16))
    )
    np.testing.assert_array_equal(
        np.floor(xy[..., 1]), np.broadcast_to(rows[..., None], (3, 5, 16))
    )
    # A normalised direction crosses the viewport at the same place.
    unit = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    np.testing.assert_allclose(pictures.on_viewport(camera, origin, unit), xy, atol=1e-4)


@pytest.mark.parametrize("shift", [0.0, 0.5, -0.25])
def test_the_samples_panel_measures_the_jitter(shift):
    camera = pictures.grid_camera()
    note = pictures.samples_panel(
        camera, *pictures._pixel_rays(shifted_get_ray(shift), camera)
    ).note
    for axis in "xy":
        low, high = offset_range(note, axis)
        assert low == pytest.approx(-0.5 + shift, abs=0.05) and low >= -0.5 + shift - 1e-3
        assert high == pytest.approx(0.5 + shift, abs=0.05) and high <= 0.5 + shift + 1e-3
    assert "keys shared" not in note


def test_the_samples_panel_says_when_pixels_share_keys():
    camera = pictures.grid_camera()
    bits = jax.random.key_data(jax.random.split(jax.random.key(4), 16))
    per_key = jax.vmap(rt.get_ray, in_axes=(None, 0, None, None))
    # Every pixel gets the same 16 keys (new key objects with the same bits: the bug, on purpose).
    rays = [[per_key(camera, jax.random.wrap_key_data(bits), i, j) for i in range(5)]
            for j in range(3)]  # fmt: skip
    origin = np.array([[np.broadcast_to(r.origin, r.direction.shape) for r in row] for row in rays])
    direction = np.array([[r.direction for r in row] for row in rays])
    note = pictures.samples_panel(camera, origin, direction).note
    assert "only 1 different patterns of offsets for 15 pixels" in note


def test_the_samples_panel_names_a_wrong_shape():
    camera = pictures.grid_camera()
    with pytest.raises(ValueError, match=r"expected rays of shape \(3, 5, samples, 3\)"):
        pictures.samples_panel(camera, np.zeros(3), np.ones((5, 3, 4, 3)))


def test_the_lens_panel_measures_the_disk_and_the_lens_plane():
    camera = pictures.grid_camera(**pictures.LENS)
    assert camera.defocus
    origin, direction = pictures._pixel_rays(rt.get_ray, camera, samples=200)
    note = pictures.lens_panel(camera, origin, direction).note
    biggest, mean_r2 = map(float, re.search(r"\|p\| up to (\d\.\d\d), mean \|p\|² (\d\.\d\d)",
                                            note).groups())  # fmt: skip
    assert biggest <= 1.0 and mean_r2 == pytest.approx(0.5, abs=0.03)
    off = float(re.search(r"off the lens plane by up to ([\d.e+-]+);", note).group(1))
    assert off < 1e-4
    # Origins 0.3 behind the lens: said, in those numbers.
    behind = origin + 0.3 * np.asarray(camera.w)
    note = pictures.lens_panel(camera, behind, direction).note
    assert float(re.search(r"off the lens plane by up to ([\d.e+-]+);", note).group(1)) == (
        pytest.approx(0.3, rel=1e-3)
    )


def metal_fill(settings) -> float:
    camera = pictures.reference_camera(pictures.IMAGE_WIDTH, pictures.IMAGE_HEIGHT, **settings)
    _, note = pictures.practice_overlay("metal_ball_fills_80_percent", camera)
    return float(re.search(r"are (\d+\.\d)% of the height", note).group(1))


def test_the_80_percent_picture_measures_what_exercise_05_says():
    """The exercise's text: heights go as the tangent, so the angle rule is wrong close up."""
    lookat = (1.0, 0.0, -1.0)
    for lookfrom, angle_rule in (((1.0, 0.3, 0.0), (74.0, 77.0)), ((1.0, 1.0, 2.0), (79.0, 80.5))):
        d = math.dist(lookfrom, lookat)
        angle = math.asin(0.5 / d)
        wrong = math.degrees(2 * angle / 0.8)
        right = 2 * math.degrees(math.atan(math.tan(angle) / 0.8))
        assert metal_fill({"lookfrom": lookfrom, "lookat": lookat, "vfov": right}) == (
            pytest.approx(80.0, abs=0.1)
        )
        low, high = angle_rule
        assert low < metal_fill({"lookfrom": lookfrom, "lookat": lookat, "vfov": wrong}) < high


def test_the_centring_picture_measures_the_offset():
    settings = {"lookfrom": (-2.0, 2.0, 1.0), "lookat": (-1.0, 0.0, -1.0), "vfov": 40.0}
    camera = pictures.reference_camera(pictures.IMAGE_WIDTH, pictures.IMAGE_HEIGHT, **settings)
    assert "is 0.0 pixels" in pictures.practice_overlay("centre_the_glass_ball", camera)[1]
    camera = pictures.reference_camera(pictures.IMAGE_WIDTH, pictures.IMAGE_HEIGHT,
                                       **{**settings, "lookat": (0.0, 0.0, -1.0)})  # fmt: skip
    pixels = float(re.search(r"is (\d+\.\d) pixels", pictures.practice_overlay(
        "centre_the_glass_ball", camera)[1]).group(1))  # fmt: skip
    assert pixels > 20


def test_the_framing_picture_names_the_ball_cut_off():
    camera = pictures.reference_camera(pictures.IMAGE_WIDTH, pictures.IMAGE_HEIGHT,
                                       lookfrom=(0.0, 1.5, 2.5), lookat=(1.0, 0.0, -1.0),
                                       vfov=30.0)  # fmt: skip
    note = pictures.practice_overlay("frame_all_three_balls", camera)[1]
    assert note.startswith("cut off by an edge: ") and "glass" in note


def test_pictures_draw_nothing_in_the_grader(monkeypatch):
    monkeypatch.setenv(GRADING_ENV, "1")

    def must_not_run(*args):
        raise AssertionError("a picture was computed inside the grader")

    pictures.show_sample_square(must_not_run)
    pictures.show_get_ray(must_not_run)


def test_a_failing_function_gets_a_panel_not_an_exception(monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.delenv(GRADING_ENV, raising=False)
    shown = []
    monkeypatch.setattr(plt, "show", lambda: shown.append(
        [t.get_text() for ax in plt.gcf().axes for t in ax.texts]))  # fmt: skip

    def unwritten(key):
        raise NotImplementedError

    def broken(key):
        return jnp.zeros(3)  # three numbers, not two

    pictures.show_sample_square(unwritten)
    pictures.show_sample_square(broken)
    assert "not written yet" in shown[0]
    assert any("expected two numbers per key" in text for text in shown[1])


# --- every named mistake shows in its check cell's picture -------------------------------------
#
# Each named mistake of tests/test_exercises.py is drawn by the picture its notebook shows after
# that question's check cell, and each of its panels ("yours", the left column) is compared with
# the solution's, pixel by pixel with every text hidden: the drawing itself must differ, by
# more than a correct answer drawn from other random numbers differs. The scatter panels are
# drawn with 1,200 rays per pixel instead of 48 here, so that where the dots are dense, not where
# each one fell, is compared. The renders are shaded by first hit (which object each ray of the
# student's camera meets, no bounces): a mistake that moves what a pixel sees shows there, and
# the renderer's minute of compiling is not spent. The real renderer draws every picture in
# tests/test_notebooks.py.

from test_exercises import MISTAKES, SOURCE, namespace

from raytrace.grading import notebooks

# A correct answer with other random numbers: how much a picture of random draws varies.
OTHER_DRAWS = {
    "04-get-ray": [("jax.random.uniform(key, (2,)", "jax.random.uniform(jax.random.fold_in(key, 9), (2,)"),
                   ("jax.random.split(key, (height", "jax.random.split(jax.random.fold_in(key, 9), (height")],
    "06-defocus-blur": [("jax.random.split(key)", "jax.random.split(jax.random.fold_in(key, 9))")],
}  # fmt: skip
VISIBLE = 0.02  # the share of a panel's squares a mistake must change, at the least
SCALES = (8, 24, 64)  # the squares' sides: a few pixels, a few dots' spread, an eighth of a panel


def picture_call(exercise: str, question: str) -> str:
    """The picture cell that follows ``question``'s check cell in the exercise's notebook."""
    cells = [text for kind, text in notebooks.parse((SOURCE / f"{exercise}.py").read_text())
             if kind == "code"]  # fmt: skip
    start = next(n for n, text in enumerate(cells) if f'check("{question}"' in text)
    for text in cells[start:]:
        found = re.search(r"^(show_\w+\(.*\))$", text, re.MULTILINE)
        if found:
            return found.group(1)
    raise AssertionError(f"no picture after {question}'s check cell")


def first_hit(rays, seed: int = 0) -> np.ndarray:
    """Camera rays ``[H, W, S, 3]`` shaded by the lesson scene's object each meets first, averaged
    over the samples: the geometry of a render without its light transport."""
    from raytrace.grading.rayprobe import ray_parts

    origin, direction = ray_parts(rays, "the rays")
    origin = np.broadcast_to(origin, direction.shape).reshape(-1, 3)
    d = direction.reshape(-1, 3) / np.linalg.norm(direction.reshape(-1, 3), axis=-1, keepdims=True)
    nearest, colour = np.full(len(d), np.inf), np.empty((len(d), 3))
    colour[:] = 0.5 + 0.5 * np.clip(d[:, 1:2], -1, 1) * np.array([0.3, 0.5, 1.0])  # the sky
    palette = [(0.8, 0.8, 0.2), (0.1, 0.2, 0.9), (0.9, 0.9, 1.0), (0.6, 0.3, 0.3), (0.8, 0.6, 0.2)]
    for k, sphere in enumerate(rt.scene.lesson_camera_scene().spheres):
        oc = origin - np.asarray(sphere.center)
        b = np.sum(oc * d, -1)
        disc = b * b - (np.sum(oc * oc, -1) - sphere.radius**2)
        t = -b - np.sqrt(np.where(disc > 0, disc, np.nan))
        hit = np.isfinite(t) & (t > 1e-3) & (t < nearest)
        normal = (oc + t[:, None] * d) / sphere.radius
        shade = 0.4 + 0.6 * np.clip(normal[:, 1:2], 0, 1)
        colour = np.where(hit[:, None], shade * np.asarray(palette[k % len(palette)]), colour)
        nearest = np.where(hit, t, nearest)
    return colour.reshape(direction.shape).mean(axis=2)


def drawn(exercise: str, question: str, ns: dict, monkeypatch) -> list[np.ndarray]:
    """The panels of ``question``'s picture for the functions of ``ns``, the student's column,
    as RGB pixels with every text hidden; every point drawn must lie inside its axes."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import PathCollection

    monkeypatch.delenv(GRADING_ENV, raising=False)
    monkeypatch.setattr(pictures, "render_rays", first_hit)
    panels = []

    def capture():
        fig = plt.gcf()
        for ax in fig.axes:
            for artist in [*ax.texts, ax.title, ax.xaxis.label, ax.yaxis.label]:
                artist.set_visible(False)
            ax.tick_params(labelbottom=False, labelleft=False)
            x0, x1 = sorted(ax.get_xlim())
            y0, y1 = sorted(ax.get_ylim())
            for item in ax.collections:
                if isinstance(item, PathCollection):
                    xy = np.asarray(item.get_offsets(), np.float64).reshape(-1, 2)
                    xy = xy[np.all(np.isfinite(xy), axis=1)]
                    inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
                    assert inside.all(), f"{(~inside).sum()} points drawn off the axes of {question}"
        if fig._suptitle is not None:
            fig._suptitle.set_visible(False)
        fig.canvas.draw()
        pixels = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255.0
        height = pixels.shape[0]
        for ax in fig.axes:
            box = ax.get_window_extent()
            if box.x0 < fig.bbox.width / 2:  # the student's column
                rows = slice(int(height - box.y1), int(height - box.y0))
                panels.append(pixels[rows, int(box.x0):int(box.x1)])

    monkeypatch.setattr(plt, "show", capture)
    with jax.debug_key_reuse(False):  # as in a student's notebook
        eval(picture_call(exercise, question), {**vars(pictures), **ns})
    assert panels
    return panels


def squares(a: np.ndarray, b: np.ndarray, side: int) -> np.ndarray | None:
    """How much the average colour of each square (``side`` pixels, or a panel's eighth for 64)
    differs between two drawings of a panel (0 to 1); None when the panels are not even the same
    shape (their axes changed). Averaging over squares compares where dots are dense, not where
    each one fell."""
    if a.shape != b.shape:
        return None
    rows, columns = (a.shape[0] // 8, a.shape[1] // 8) if side == 64 else (side, side)
    h, w = (a.shape[0] // rows) * rows, (a.shape[1] // columns) * columns

    def mean(x):
        return x[:h, :w].reshape(h // rows, rows, w // columns, columns, 3).mean(axis=(1, 3))

    return np.abs(mean(a) - mean(b)).max(axis=-1)


_solutions: dict = {}


def solution_pictures(exercise: str, question: str, monkeypatch):
    """The solution's panels and, for each and at each scale, the largest change of a square
    that a correct answer drawn from other random numbers makes (at least 0.05: a change that
    small is not seen)."""
    if (exercise, question) not in _solutions:
        right = drawn(exercise, question, namespace(exercise), monkeypatch)
        edits = OTHER_DRAWS.get(exercise)
        other = drawn(exercise, question, namespace(exercise, edits), monkeypatch) if edits else right
        noise = [[max(0.05, float(squares(a, b, side).max())) for side in SCALES]
                 for a, b in zip(right, other)]  # fmt: skip
        _solutions[exercise, question] = right, noise
    return _solutions[exercise, question]


def changed_panels(wrong, right, noise) -> list[float]:
    """Per panel, the largest share of its squares (at any scale) that the mistake changes by
    more than random draws change any square (1 for a panel whose axes changed shape)."""
    if len(wrong) != len(right):
        return [1.0]
    shares = []
    for a, b, limits in zip(wrong, right, noise):
        diffs = [squares(a, b, side) for side in SCALES]
        shares.append(1.0 if diffs[0] is None else max(
            float(np.mean(d > limit)) for d, limit in zip(diffs, limits)))  # fmt: skip
    return shares


@pytest.mark.xdist_group("mistake-pictures")
@pytest.mark.parametrize(("exercise", "name", "edits", "mistake"), [m[:4] for m in MISTAKES],
                         ids=[f"{m[1]}: {m[3]}" for m in MISTAKES])  # fmt: skip
def test_each_named_mistake_shows_in_its_picture(exercise, name, edits, mistake, monkeypatch):
    right, noise = solution_pictures(exercise, name, monkeypatch)
    wrong = drawn(exercise, name, namespace(exercise, edits), monkeypatch)
    shares = changed_panels(wrong, right, noise)
    assert max(shares) >= VISIBLE, (
        f"{mistake}: its panels change {', '.join(f'{x:.1%}' for x in shares)} of their squares "
        f"beyond what random draws change ({noise})"
    )
