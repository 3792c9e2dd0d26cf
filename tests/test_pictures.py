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
