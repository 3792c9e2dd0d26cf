"""The float32 stress suite's fast cases (``raytrace.stress``; the full set is ``raytrace stress``).

Each case measures raytrace's float32 error against an answer known without a renderer and
passes when the error is within the case's tolerance. Three of them caught lies in raytrace's
first version (a normal that was not unit length, a front face from a rounded dot product,
coincident twin spheres); they now guard the fixes.
"""

import dataclasses
import math

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raytrace import cli, stress
from raytrace.scene import lesson_camera_scene

QUICK = stress.Size.of(True, naive=False)  # small images, few samples, no naive renders


def assert_passed(results):
    failed = [r for r in results if not r.passed]
    assert not failed, "\n" + stress.format_table(failed)


# --- the machinery the answers come from -------------------------------------------------------


def test_ball_masks_agree_with_the_closed_form_disk():
    scene = stress.furnace_ball(1e3, width=48)
    inside, outside = stress.ball_masks(scene.camera, (0.0, 0.0, 0.0), 1.0)
    radius = stress.disk_radius_px(scene.camera, 1e3, 1.0)
    assert radius == pytest.approx(0.6 * 48 / 2)  # furnace_ball fills 60% of the frame
    jj, ii = np.mgrid[0:48, 0:48]
    dist = np.hypot(ii + 0.5 - 24, jj + 0.5 - 24)
    corner = math.sqrt(0.5)  # a pixel's corner is this far from its centre
    np.testing.assert_array_equal(inside[dist < radius - corner - 0.05], True)
    np.testing.assert_array_equal(outside[dist > radius + corner + 0.05], True)
    assert not np.any(inside & (dist > radius - corner)) and not np.any(outside & (dist < radius))


def test_stray_pixels_counts_every_inexact_pixel():
    image = np.full((4, 4, 3), 0.5)
    inside = np.zeros((4, 4), bool)
    inside[:2] = True
    image[0, 0, 2] = 0.5 + 1e-5
    image[3, 3] = 0.0  # neither inside nor outside: not judged
    assert stress.stray_pixels(image, inside, ~inside & (np.arange(4) < 3), 0.5, 0.5) == 1


def test_furnace_errors_see_a_darker_ball():
    scene = stress.furnace_ball(10.0, width=32)
    inside, outside = stress.ball_masks(scene.camera, (0.0, 0.0, 0.0), 1.0)
    exact = np.where(inside[..., None], 0.5, 1.0) * np.ones(3)
    exact[~inside & ~outside] = 1.0 - 0.5 * 0.5  # edge pixels half covered, near enough
    strays, rel, tol = stress.furnace_errors(scene, exact, 16)
    assert strays == 0 and rel < 0.1 and tol > 0
    darker = exact.copy()
    darker[16, 16] = 0.25  # one sample in a path that bounced twice
    assert stress.furnace_errors(scene, darker, 16)[0] == 1



def suite_keeps(values, keep):
    """``values`` as parameters, those not in ``keep`` marked ``slow`` (.ci/slow and
    ``raytrace stress`` run every one; the suite keeps the extremes)."""
    return [v if v in keep else pytest.param(v, marks=pytest.mark.slow) for v in values]

# --- far small spheres, tiny and huge ones ---------------------------------------------------------


@pytest.mark.parametrize("shape", stress.SHAPE_CASES)
@pytest.mark.parametrize("distance", suite_keeps(stress.FAR_DISTANCES, (10.0, 1e5)))
def test_far_small_object_is_its_closed_form_with_no_stray_pixels(distance, shape):
    assert_passed(stress.far_small_sphere(distance, QUICK, shape=shape))


@pytest.mark.parametrize(
    "distance, rays",
    [
        (10.0, 1 << 20),
        # enough bounces that the failure shows well: today about 10, 30 and 110 of them
        pytest.param(1e3, 1 << 23, marks=pytest.mark.slow),
        pytest.param(1e4, 1 << 22, marks=pytest.mark.slow),
        pytest.param(1e5, 1 << 20),
    ],
)
@pytest.mark.parametrize("shape", stress.SHAPE_CASES)
def test_bounces_off_a_far_object_never_reenter_it(distance, rays, shape):
    size = dataclasses.replace(QUICK, rays=rays)
    assert_passed(stress.far_sphere_reentry(distance, size, shape=shape))


@pytest.mark.parametrize("radius", [1e-4, 1e4])
def test_tiny_and_huge_balls_are_exact(radius):
    assert_passed(stress.tiny_and_huge(radius, QUICK))


# --- the world moved far from the origin ----------------------------------------------------------


@pytest.mark.parametrize("distance", suite_keeps(stress.MOVE_DISTANCES, (1e3, 1e6)))
def test_moved_scene_renders_the_same_image(distance):
    results = stress.moved_scene(distance, QUICK)
    assert_passed(results)
    assert results[0].error == 0.0  # the kernel sees the same float32 numbers: bit for bit


def test_translated_moves_spheres_and_camera_alike():
    scene = lesson_camera_scene(image_width=16)
    moved = stress.translated(scene, (1e6, -2e6, 3e6))
    offset = np.subtract(moved.camera.lookfrom, scene.camera.lookfrom)
    np.testing.assert_allclose(offset, [1e6, -2e6, 3e6])
    np.testing.assert_allclose(np.subtract(moved.camera.lookat, scene.camera.lookat), offset)
    for a, b in zip(scene.spheres, moved.spheres):
        np.testing.assert_allclose(np.subtract(b.center, a.center), offset)
        assert (a.radius, a.material) == (b.radius, b.material)


# --- the radius-1000 ground -----------------------------------------------------------------------


def test_ground_has_no_acne_and_no_darkening_toward_the_horizon():
    assert_passed(stress.ground(QUICK))


def test_ground_needs_no_t_min_at_all():
    results = stress.ground_t_min_sweep(QUICK)
    assert [r.case for r in results] == [f"t_min = {t:g}" for t in stress.T_MIN_SWEEP]
    assert_passed(results)


# --- grazing and tangent rays -------------------------------------------------------------------


def test_rays_passing_near_the_silhouette_hit_exactly_when_they_should():
    assert_passed(stress.tangent_rays(QUICK))


def test_tangent_camera_rays_hit_front_faces():
    assert_passed(stress.tangent_hits(QUICK))


# --- glass, metal, overlaps ---------------------------------------------------------------------


def test_camera_inside_glass_sees_exactly_the_total_internal_reflection_cone():
    assert_passed(stress.inside_glass(QUICK))


def test_nested_bubble_under_a_white_sky_is_exactly_white():
    assert_passed(stress.nested_bubble(QUICK))


def test_zero_fuzz_metal_ball_is_exact():
    assert_passed(stress.zero_fuzz_metal(QUICK))


def test_overlapping_balls_render_as_the_one_that_shows():
    assert_passed(stress.overlapping(QUICK))


def test_bounces_off_a_ball_never_hit_its_coincident_twin():
    assert_passed(stress.coincident_twins(QUICK))


def test_intersecting_matte_and_glass_agree_float32_and_float64():
    assert_passed(stress.overlapping_f32_f64(QUICK))


# --- camera extremes ------------------------------------------------------------------------------


def test_vfov_1e_minus_3_is_exact():
    # 64 spp: enough samples that the paths trapped inside the ball show (15 pixels today).
    assert_passed(stress.narrow_vfov(dataclasses.replace(QUICK, spp=64)))


def test_vfov_179_9_over_the_ground_is_exact():
    assert_passed(stress.wide_vfov(QUICK))


def test_vup_a_microradian_from_the_view_is_resolved():
    assert_passed(stress.vup_near_view(QUICK))


def test_one_pixel_image_and_one_sample_per_pixel():
    assert_passed(stress.one_pixel(QUICK) + stress.one_sample(QUICK))


# --- float32 against float64 -----------------------------------------------------------------------


# lesson_camera is tested in test_render.py (test_float32_and_float64_agree_within_noise); the
# cover (48 s here, most of it compiling its float64 kernel) in `raytrace stress`, with the rest.
@pytest.mark.parametrize("name", [  # lesson_wide (the lesson's scene again) in .ci/slow
    n if n != "lesson_wide" else pytest.param(n, marks=pytest.mark.slow)
    for n in stress.BOOK_SCENES if n not in ("lesson_camera", "final_cover")
])  # fmt: skip
def test_book_scene_float32_agrees_with_float64(name):
    assert_passed(stress.book_scene_f32_f64(name, QUICK))


# --- the naive mode fails where raytrace does not ---------------------------------------------------


def test_each_defence_matters_the_naive_mode_fails_the_same_cases():
    size = dataclasses.replace(QUICK, naive=True)
    results = (
        stress.far_small_sphere(1e4, size)  # the textbook discriminant cancels
        + stress.moved_scene(1e5, size)  # world coordinates
        + stress.ground_t_min_sweep(size)  # acne at every t_min
        + stress.tangent_rays(size)[1:2]  # false hits and misses at D = 1e4
    )
    assert_passed(results)
    for r in results:
        assert r.naive is not None and r.naive > r.tolerance, stress.format_table([r])


# --- never a NaN ---------------------------------------------------------------------------------

numbers = st.lists(st.floats(0.0, 1.0), min_size=stress.FUZZ_NUMBERS, max_size=stress.FUZZ_NUMBERS)


# Only raytrace itself: the naive mode's float32 camera can degenerate (a camera 1e6 from the
# origin looking 0.01 ahead has lookfrom == lookat in float32, and renders NaN).
@given(numbers)
def test_fuzzed_scenes_render_finite_images(u):
    assert stress.non_finite_values(stress.fuzzed_scene(u)) == 0


@pytest.mark.slow  # .ci/slow: the finite-image fuzz above stays in the suite
@settings(max_examples=8)
@given(numbers)
def test_fuzzed_scenes_raise_no_nan_under_debug_nans(u):
    scene = stress.fuzzed_scene(u)
    with jax.debug_nans(True):
        assert stress.non_finite_values(scene) == 0


@pytest.mark.slow  # .ci/slow: the finite-image fuzz above stays in the suite
@settings(max_examples=8)
@given(numbers)
def test_fuzzed_scenes_bounce_without_a_nan_under_checkify(u):
    assert stress.checkify_nans(stress.fuzzed_scene(u)) is None


def test_fuzzed_scene_covers_the_extremes():
    low, high = (
        stress.fuzzed_scene([0.0] * stress.FUZZ_NUMBERS),
        stress.fuzzed_scene([1.0] * stress.FUZZ_NUMBERS),
    )
    assert low.camera.vfov == pytest.approx(1e-3) and high.camera.vfov == pytest.approx(179.9)
    radii = [s.radius for s in low.spheres + high.spheres]
    assert min(radii) == pytest.approx(1e-3) and max(radii) == pytest.approx(1e4)
    assert np.linalg.norm(high.spheres[0].center) > 9e5
    view = np.subtract(low.camera.lookat, low.camera.lookfrom)
    cos = np.dot(view, low.camera.vup) / (np.linalg.norm(view) * np.linalg.norm(low.camera.vup))
    assert math.acos(min(1.0, abs(cos))) == pytest.approx(1e-6, rel=1e-3)


def test_gradients_through_the_sphere_test_and_the_path_are_finite():
    assert_passed(stress.gradients(QUICK))


# --- the report and the command -----------------------------------------------------------------


def _results():
    return [
        stress.Result("far sphere", "r=1 at D=10", "stray pixels", 0, 0, 3),
        stress.Result("ground", "t_min = 0", "re-hits", 0.25, 1e-6, None),
    ]


def test_format_table_shows_each_error_its_tolerance_and_the_naive_value():
    table = stress.format_table(_results())
    lines = table.splitlines()
    assert lines[0].split() == ["group", "case", "measure", "float32", "tol", "naive"]
    assert lines[2].split()[-4:] == ["0", "0", "3", "ok"]
    assert lines[3].split()[-4:] == ["0.25", "1e-06", "-", "FAIL"]
    assert lines[-1] == "1 of 2 passed; 1 FAILED"


def test_cases_cover_the_issue_list():
    names = " ".join(name for name, _ in stress.cases(quick=False))
    for word in (
        "far sphere",
        "moved",
        "ground",
        "t_min",
        "tangent",
        "glass",
        "bubble",
        "metal",
        "radius",
        "overlapping",
        "vfov 1e-3",
        "vfov 179.9",
        "vup",
        "1x1",
        "large image",
        "1 spp",
        "f32 vs f64 final_cover",
        "fuzzed",
        "checkify",
        "gradients",
    ):
        assert word in names
    assert "large image" not in " ".join(name for name, _ in stress.cases(quick=True))


@pytest.mark.parametrize("fail, status", [(False, 0), (True, 1)])
def test_stress_command_prints_the_table_and_exits_by_the_result(monkeypatch, capsys, fail, status):
    # The real suite takes minutes (`raytrace stress --quick` about two): this checks the wiring.
    seen = {}

    def run_cases(quick=False, progress=None):
        seen["quick"] = quick
        progress("far sphere 10", 0.5)
        results = _results()[:1]
        return results + _results()[1:] if fail else results

    monkeypatch.setattr(stress, "run_cases", run_cases)
    assert cli.main(["stress", "--quick"]) == status
    out, err = capsys.readouterr()
    assert seen["quick"] is True
    assert out == stress.format_table(run_cases(progress=lambda *a: None)) + "\n"
    assert "stress: far sphere 10 (0.5 s)" in err


def test_stress_command_rejects_unknown_flags(capsys):
    assert cli.main(["stress", "--quik"]) == 2
    assert "--quik" in capsys.readouterr().err


def test_large_image_case_picks_its_size_from_the_budget(monkeypatch):
    calls = []
    fake = lambda w, h, spp: calls.append((w, h, spp)) or 400.0
    monkeypatch.setattr(stress.peak, "peak_mib", fake)
    results = stress.large_image(QUICK)
    assert calls == [(1, 1, 1), (1920, 1080, 1), (1920, 1080, 2)]
    assert all(r.passed for r in results)
