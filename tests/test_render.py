"""The renderer against analytic answers, the book's model, and its own promises."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

import chex
import jax
import numpy as np
import pytest
from helpers import render_prepared
from rtiow_reference import render_reference

import raytrace as rt
from raytrace import wavefront
from raytrace.scene import Lambertian, Scene, Sphere, scene_to_dict


def furnace(width=48, albedo=0.5, distance=4.0, vfov=40.0):
    return rt.scene.white_furnace_scene(
        albedo, image_width=width, lookfrom=(0.0, 0.0, distance), vfov=vfov
    )


def test_white_furnace_ball_is_exactly_its_albedo(key):
    scene = furnace()
    image = np.asarray(rt.render(None, scene, key, 16, 50))
    height, width = image.shape[:2]
    # Angular radius of the ball and its image radius in pixels (the viewport is 2 tan(vfov/2) high).
    alpha = math.asin(1.0 / 4.0)
    radius_px = math.tan(alpha) / (2 * math.tan(math.radians(40.0) / 2) / height)
    jj, ii = np.mgrid[0:height, 0:width]
    dist = np.hypot(ii + 0.5 - width / 2, jj + 0.5 - height / 2)
    inside = dist < radius_px - 1.0
    outside = dist > radius_px + 1.0
    np.testing.assert_allclose(image[inside], 0.5, atol=1e-6)
    np.testing.assert_allclose(image[outside], 1.0, atol=1e-6)
    # The summed darkening is half the disk's area in pixels, up to edge noise.
    darkening = float(np.sum(1.0 - image[..., 0]))
    assert darkening == pytest.approx(0.5 * math.pi * radius_px**2, rel=0.02)


def test_sky_only_image_equals_gradient_formula(key):
    # One tiny ball behind the camera: every camera ray sees the sky.
    settings = rt.CameraSettings(
        image_width=32,
        aspect_ratio=16 / 9,
        vfov=70.0,
        lookfrom=(0.0, 0.0, 0.0),
        lookat=(0.3, 0.4, -1.0),
        max_depth=5,
    )
    scene = Scene(settings, (Sphere((0.0, 0.0, 50.0), 0.1, Lambertian((0.5, 0.5, 0.5))),))
    image = np.asarray(rt.render(None, scene, key, 64, 5))
    # Independent float64 expectation: average the formula over a 16x16 grid inside each pixel.
    cam = rt.camera_from_settings(settings)
    sub = (np.arange(16) + 0.5) / 16 - 0.5
    h, w = settings.image_height, settings.image_width
    jj, ii, sy, sx = np.meshgrid(np.arange(h), np.arange(w), sub, sub, indexing="ij")
    points = (
        cam.pixel00_loc
        + (ii + sx)[..., None] * cam.pixel_delta_u
        + (jj + sy)[..., None] * cam.pixel_delta_v
    )
    d = points - cam.center
    a = 0.5 * (d[..., 1] / np.linalg.norm(d, axis=-1) + 1)
    expected = (1 - a)[..., None] * np.array([1.0, 1.0, 1.0]) + a[..., None] * np.array(
        [0.5, 0.7, 1.0]
    )
    expected = expected.mean(axis=(2, 3))
    np.testing.assert_allclose(image, expected, atol=2e-3)


def test_same_key_same_image_bit_for_bit_and_seeds_independent():
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=40)
    a = np.asarray(rt.render(None, scene, jax.random.key(1), 4, 20))
    b = np.asarray(rt.render(None, scene, jax.random.key(1), 4, 20))
    c = np.asarray(rt.render(None, scene, jax.random.key(2), 4, 20))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # Independent noise: residuals of two seeds around a converged mean are uncorrelated.
    mean = np.asarray(rt.render(None, scene, jax.random.key(3), 64, 20))
    ra, rc = (a - mean).ravel(), (c - mean).ravel()
    assert abs(np.corrcoef(ra, rc)[0, 1]) < 0.1


def test_wavefront_equals_readable_per_ray_renderer(key):
    scene = rt.builtin_scene("lesson_wide").with_camera(image_width=24)
    fast = np.asarray(rt.render(None, scene, key, 3, 30))
    readable, stats = rt.render_with_stats(None, scene, key, 3, 30, renderer="per_ray")
    np.testing.assert_allclose(fast, np.asarray(readable), atol=1e-5)
    # The same samples, traced the same way: the same count of segments.
    assert stats.segments == rt.render_with_stats(None, scene, key, 3, 30)[1].segments


def test_lane_count_does_not_change_the_samples(key):
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=20)
    a = np.asarray(rt.render(None, scene, key, 3, 20, lanes=64))
    b = np.asarray(rt.render(None, scene, key, 3, 20, lanes=1000))
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_jit_and_no_jit_agree(key):
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=4)  # op by op is slow
    fast = np.asarray(rt.render(None, scene, key, 2, 3, lanes=16))
    with jax.disable_jit():  # on one device: op by op, the two shards' exchange costs minutes
        slow = np.asarray(rt.render(None, scene, key, 2, 3, lanes=16, shards=1))
    np.testing.assert_allclose(fast, slow, atol=1e-5)


def _runs(scene, precision, seeds, spp, depth):
    return np.stack(
        [
            np.asarray(
                rt.render(None, scene, jax.random.key(s), spp, depth, precision=precision),
                np.float64,
            )
            for s in seeds
        ]
    )


def _two_sample_block_z(a, b, block=4):
    """z-scores of 4x4-block means of two stacks of independent renders ``[runs, H, W, 3]``."""
    h, w = (s - s % block for s in a.shape[1:3])

    def blocks(x):
        return (
            x[:, :h, :w]
            .reshape(x.shape[0], h // block, block, w // block, block, 3)
            .mean(axis=(2, 4))
        )

    ba, bb = blocks(a), blocks(b)
    var = ba.var(axis=0, ddof=1) / len(ba) + bb.var(axis=0, ddof=1) / len(bb)
    return (ba.mean(axis=0) - bb.mean(axis=0)) / np.sqrt(np.maximum(var, 1e-12))


def test_float32_and_float64_agree_within_noise():
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=32)
    a = _runs(scene, "float32", range(6), 16, 20)
    b = _runs(scene, "float64", range(100, 106), 16, 20)
    z = _two_sample_block_z(a, b)
    z = z[np.isfinite(z)]
    assert np.mean(z**2) < 2.0, f"mean z^2 = {np.mean(z**2):.2f}"
    assert np.max(np.abs(z)) < 6.0


def test_render_returns_linear_float32_image(key):
    scene = rt.builtin_scene("white_furnace").with_camera(image_width=10)
    image = rt.render(None, scene, key, 1, 3)
    chex.assert_shape(image, (10, 10, 3))
    assert image.dtype == np.float32
    chex.assert_tree_all_finite(image)


_COUNTERS: list = []  # the _CompileCounters now active


def _on_duration(event, duration, **kwargs):
    if event == "/jax/core/compile/backend_compile_duration":
        for counter in _COUNTERS:
            counter.count += 1


def _on_event(event, **kwargs):
    if event == "/jax/compilation_cache/cache_hits":
        for counter in _COUNTERS:
            counter.count += 1


# Registered once: jax.monitoring can unregister a listener only from JAX 0.8.1 on.
jax.monitoring.register_event_duration_secs_listener(_on_duration)
jax.monitoring.register_event_listener(_on_event)


class _CompileCounter:
    """Counts the kernels compiled while active: by XLA, or read back from the persistent
    compilation cache (which the tests keep on). In-memory cache hits are not counted."""

    def __enter__(self):
        self.count = 0
        _COUNTERS.append(self)
        return self

    def __exit__(self, *exc):
        _COUNTERS.remove(self)


def test_moving_the_camera_or_recolouring_never_recompiles():
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=16)
    with _CompileCounter():
        rt.render(None, scene, jax.random.key(0), 2, 5)
    moved = scene.with_camera(lookfrom=(-2.0, 1.0, 3.0), vfov=35.0, focus_dist=3.0)
    recoloured = Scene(
        scene.camera,
        (Sphere((0.0, -100.5, -1.0), 90.0, Lambertian((0.2, 0.9, 0.1))),) + scene.spheres[1:],
        rt.ConstantSky((0.3, 0.3, 0.3)),
    )
    with _CompileCounter() as later:
        for s, seed in ((moved, 1), (recoloured, 2), (scene, 3)):
            rt.render(None, s, jax.random.key(seed), 3, 7)
    assert later.count == 0
    # The counter does see compilations: a new image size compiles the kernels again.
    with _CompileCounter() as resized:
        rt.render(None, scene.with_camera(image_width=17), jax.random.key(0), 2, 5)
    assert resized.count >= 2


def test_render_batch_matches_single_renders(key):
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=20)
    cams = [
        rt.camera_from_settings(scene.with_camera(lookfrom=p).camera)
        for p in [(3.0, 3.0, 2.0), (-2.0, 2.0, 1.0), (0.0, 1.0, 3.0)]
    ]
    stacked = jax.tree.map(lambda *x: np.stack(x), *cams)
    batch = np.asarray(rt.render_batch(stacked, scene, key, 16, 10))
    again = np.asarray(rt.render_batch(stacked, scene, jax.random.fold_in(key, 99), 16, 10))
    assert batch.shape == (3, 11, 20, 3)
    for b, cam in enumerate(cams):
        single = np.asarray(rt.render(cam, scene, jax.random.fold_in(key, b), 16, 10))
        if b == 0:  # the batch works in the first camera's frame: the very same samples
            np.testing.assert_allclose(batch[0], single, atol=1e-5)
            continue
        # Other cameras draw the same numbers in a turned frame: the same image up to noise.
        noise = np.mean(np.abs(batch[b] - again[b]))
        assert np.mean(np.abs(batch[b] - single)) < 1.3 * noise
        assert abs(float(np.mean(batch[b]) - np.mean(single))) < 0.01


@pytest.mark.parametrize("spp,depth", [(0, 5), (2, 0), (1.5, 5), (True, 5)])
def test_bad_counts_raise_value_error_naming_the_value(key, spp, depth):
    scene = rt.builtin_scene("white_furnace").with_camera(image_width=4)
    with pytest.raises(ValueError, match="samples_per_pixel|max_depth"):
        rt.render(None, scene, key, spp, depth)


def test_an_older_style_key_renders_what_its_typed_key_does():
    """``jax.random.PRNGKey(seed)`` (two raw uint32 words) is still in most JAX tutorials."""
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=6)
    typed = np.asarray(rt.render(None, scene, jax.random.key(5), 2, 4))
    assert np.array_equal(np.asarray(rt.render(None, scene, jax.random.PRNGKey(5), 2, 4)), typed)


@pytest.mark.parametrize(
    ("key", "scene", "error", "match"),
    [
        (0, "lesson", TypeError, r"key: expected a JAX PRNG key such as jax.random.key\(0\), got int 0"),
        ("split", "lesson", ValueError, r"key: expected one PRNG key .*shape \(2,\)"),
        ("key", "lesson_camera", TypeError, r"scene: expected a raytrace Scene .*got str 'lesson_camera'"),
        ("key", None, TypeError, r"scene: expected a raytrace Scene .*got NoneType None"),
    ],
)  # fmt: skip
def test_a_bad_key_or_scene_is_named_before_anything_is_traced(key, scene, error, match):
    lesson = rt.builtin_scene("lesson_camera").with_camera(image_width=6)
    key = {"split": jax.random.split(jax.random.key(0)), "key": jax.random.key(0)}.get(key, key)
    with pytest.raises(error, match=match):
        rt.render(None, lesson if scene == "lesson" else scene, key, 1, 2)


def test_an_unknown_camera_setting_is_named_with_the_nearest_one():
    with pytest.raises(ValueError, match=r"camera.fov: unknown setting; did you mean 'vfov'\?"):
        rt.builtin_scene("lesson_camera").with_camera(fov=30)


def test_bad_precision_is_rejected(key):
    with pytest.raises(ValueError, match="float16"):
        rt.render(None, rt.builtin_scene("white_furnace"), key, 1, 1, precision="float16")


def test_a_sphere_too_big_for_the_precision_is_refused_not_left_out(key):
    """In float32 a radius of 1e30 squares to inf and the sphere would silently vanish (the
    camera inside it would see sky); the error names the sphere, and float64 renders it (black:
    the camera is inside a lambertian ball that no light enters)."""
    lesson = rt.builtin_scene("lesson_camera").with_camera(image_width=8)
    huge = Sphere((0.0, 0.0, -1.2), 1e30, Lambertian((0.5, 0.5, 0.5)))
    scene = Scene(lesson.camera, (lesson.spheres[0], huge))
    with pytest.raises(ValueError, match=r"radius 1e\+30.*float32 can square.*float64"):
        rt.render(None, scene, key, 1, 3)
    near = Scene(lesson.camera, (lesson.spheres[0], Sphere((0.0, 0.0, -1.2), 1e12, huge.material)))
    assert np.all(np.asarray(rt.render(None, near, key, 1, 3)) == 0)  # big, but in range
    assert np.all(np.asarray(rt.render(None, scene, key, 1, 3, precision="float64")) == 0)


# Memory for a very large image (1080p: the peak above a 1x1 render within 160 bytes a pixel, in
# a fresh process) is `raytrace stress`'s "large image" case; tests/test_stress.py tests the case.


# --- the book's model, statistically ------------------------------------------------------


def _block_z(runs, ref_mean, ref_var, spp_ref, block):
    """z-scores of block means: ours (``runs``: ``[R, H, W, 3]`` independent renders of equal spp)
    against the reference (mean and variance of its mean), with the per-sample variance pooled
    from both sides so that a rare event seen by only one of them is weighed fairly."""
    h, w = (s - s % block for s in runs.shape[1:3])

    def blocks(x):
        return (
            x[..., :h, :w, :]
            .reshape(x.shape[:-3] + (h // block, block, w // block, block, 3))
            .mean(axis=(-4, -2))
        )

    n_runs = runs.shape[0]
    ours = blocks(runs)  # [R, h/b, w/b, 3]
    var_ours_mean = ours.var(axis=0, ddof=1) / n_runs
    var_ref_mean = blocks(ref_var) / block**2
    pooled = 0.5 * (var_ours_mean + var_ref_mean)  # both estimate the same spread when spp match
    return (ours.mean(axis=0) - blocks(ref_mean)) / np.sqrt(np.maximum(2 * pooled, 1e-12))


@pytest.mark.parametrize(
    "name,width,spp,depth",
    [
        ("lesson_camera", 48, 256, 50),
        ("lesson_wide", 48, 256, 50),
        ("white_furnace", 32, 128, 50),
        ("final_cover", 40, 48, 50),
    ],
)
def test_converged_image_matches_the_books_renderer(name, width, spp, depth):
    scene = rt.builtin_scene(name).with_camera(image_width=width)
    ref_mean, ref_var = render_reference(scene_to_dict(scene), spp, depth, seed=11)
    runs = np.stack(
        [
            np.asarray(rt.render(None, scene, jax.random.key(seed), spp // 4, depth), np.float64)
            for seed in range(4)
        ]
    )
    z = _block_z(runs, ref_mean, ref_var, spp, block=4)
    z = z[np.isfinite(z)]
    assert np.mean(z**2) < 1.6, f"mean z^2 = {np.mean(z**2):.2f}"
    assert np.max(np.abs(z)) < 6.0, f"max |z| = {np.max(np.abs(z)):.2f}"


def test_scene_dict_round_trip_through_json():
    scene = rt.builtin_scene("final_cover")
    assert rt.scene.scene_from_dict(json.loads(json.dumps(scene_to_dict(scene)))) == scene


def test_renderer_state_does_not_grow_with_samples_per_pixel():
    # Memory is the lanes in flight plus one image, whatever the sample count.
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=64)
    camera, world = rt.prepare(scene)
    camera = jax.tree.map(lambda x: x[None], camera)
    start = wavefront.kernels(1, 256, "threefry2x32").start
    key = jax.random.key_data(jax.random.key(0))[None]

    def state_bytes(spp):
        shapes = jax.eval_shape(start, camera, world, key, spp, 50, np.arange(1, dtype=np.int32))
        return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(shapes))

    assert state_bytes(1) == state_bytes(10_000)
    assert state_bytes(1) < 64 * 36 * 3 * 4 + 256 * 200  # the image plus ~200 bytes per lane


@pytest.mark.parametrize(
    "lanes,slots,depth",
    [
        (64, 8, 1),  # every path ends at every step: always more than the 8 slots
        # a mixture: steps that fit in 24 slots and steps that do not (.ci/slow)
        pytest.param(64, 24, 30, marks=pytest.mark.slow),
        (37, 5, 6),  # lanes not a multiple of anything
    ],
)
def test_bounded_refill_gives_the_per_ray_image(key, lanes, slots, depth):
    # Samples drawn ahead in a few slots (the rest drawn on the spot) or for every lane (a step
    # never refills more lanes than there are): the same numbers either way.
    scene = rt.builtin_scene("lesson_wide").with_camera(image_width=12)
    camera, world = rt.prepare(scene)
    bounded, stats = render_prepared(
        camera, world, key, 3, depth, lanes=lanes, slots=slots
    )
    every_lane, every_stats = render_prepared(
        camera, world, key, 3, depth, lanes=lanes, slots=lanes
    )
    # The same samples on the same lanes in the same order: the same image, bit for bit.
    assert np.array_equal(np.asarray(bounded), np.asarray(every_lane))
    assert stats.segments == every_stats.segments
    readable = np.asarray(rt.render(None, scene, key, 3, depth, renderer="per_ray"))
    np.testing.assert_allclose(np.asarray(bounded), readable, atol=1e-5)


def test_bounded_refill_keeps_each_camera_of_a_batch(key):
    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=10)
    cams = [
        rt.camera_from_settings(scene.with_camera(lookfrom=p).camera)
        for p in [(3.0, 3.0, 2.0), (-2.0, 2.0, 1.0)]
    ]
    camera, world = rt.prepare(scene, jax.tree.map(lambda *x: np.stack(x), *cams))
    keys = jax.vmap(lambda b: jax.random.fold_in(key, b))(jax.numpy.arange(2))
    images = [
        np.asarray(wavefront.trace_prepared(camera, world, keys, 2, 8, lanes=48, slots=slots)[0])
        for slots in (6, 48)
    ]
    assert images[0].shape == (2, 5, 10, 3)
    assert np.array_equal(images[0], images[1])
    assert not np.array_equal(images[0][0], images[0][1])  # two cameras, two pictures


_KEPT_SCRIPT = """
import sys
from unittest import mock
import jax, numpy as np
import raytrace as rt
from raytrace import cache, wavefront
rt.enable_compilation_cache()
mode, out = sys.argv[1], sys.argv[2]
scene = rt.builtin_scene("lesson_camera").with_camera(image_width=12)
patches = []
if mode == "as-before":  # what cache.compiled did before: keep what JAX's cache gave
    patches.append(mock.patch.object(cache, "_compile_here", lambda j, a: j.lower(*a).compile()))
if mode == "untraced":  # a kept kernel that loads and runs: nothing is traced
    def traced(*args, **kwargs):
        raise AssertionError("the kernel was traced again")
    patches.append(mock.patch.object(wavefront, "step", traced))
for p in patches:
    p.start()
np.save(out, np.asarray(rt.render(None, scene, jax.random.key(3), 2, 6)))
"""


def test_kept_kernels_work_in_a_later_process_even_when_jax_had_them_cached(tmp_path):
    """Across processes, as users meet it: an executable JAX loaded from its own cache lacks
    its kernels' code when serialized again, so keeping it would make every later process fail
    ("Function ... not found"). A kept kernel is compiled afresh (``cache._compile_here``), and
    a kept file that loads but does not run is replaced (the probe), not trusted."""
    script = tmp_path / "kept.py"
    script.write_text(_KEPT_SCRIPT)
    root = str(Path(rt.__file__).parents[1])
    env = dict(os.environ, RAYTRACE_CACHE_DIR=str(tmp_path / "cache"), RAYTRACE_CPU_DEVICES="1",
               PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
    kept = tmp_path / "cache" / "raytrace-executables"

    def run(mode, name):
        out = tmp_path / f"{name}.npy"
        done = subprocess.run([sys.executable, str(script), mode, str(out)], env=env,
                              capture_output=True, text=True, timeout=300, check=False)
        assert done.returncode == 0, done.stderr[-3000:]
        return np.load(out)

    first = run("as-before", "first")  # compiles: JAX's cache and the kept kernels filled
    for f in kept.glob("*.bin"):
        f.unlink()
    # JAX's cache answers now; kept as before, these files load and then fail to run.
    assert np.array_equal(run("as-before", "stale"), first)
    assert np.array_equal(run("plain", "probed"), first)  # found out, compiled afresh
    assert np.array_equal(run("untraced", "loaded"), first)  # and these are whole


def test_a_jax_that_cannot_compile_around_its_cache_keeps_nothing(tmp_path):
    """Without ``reset_cache`` a kernel cannot be compiled afresh for keeping (it might come
    from JAX's cache, and not serialize whole): it is compiled as usual, and not kept."""
    from raytrace import cache

    old = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        with jax.debug_key_reuse(False), mock.patch.dict(
            sys.modules, {"jax.experimental.compilation_cache": None}
        ):
            double = jax.jit(lambda x: 2 * x)
            run = cache.compiled(double, (np.arange(3.0),), ("double",))
            assert np.array_equal(run(np.arange(3.0)), [0.0, 2.0, 4.0])
        assert not list(tmp_path.glob("raytrace-executables/*.bin"))
    finally:
        jax.config.update("jax_compilation_cache_dir", old)


def test_a_kept_kernel_is_loaded_without_tracing_and_renders_the_same_bits(key, tmp_path):
    """With the persistent cache on, a later process loads the renderer's compiled kernel
    instead of tracing it again (``cache.compiled``); here a second render in this process,
    with the step made to fail if it is ever traced, stands for that process."""
    from raytrace import cache

    scene = rt.builtin_scene("lesson_camera").with_camera(image_width=9)
    folder = tmp_path / "cache"
    old = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(folder))
    try:
        with jax.debug_key_reuse(False):  # a checker that works while tracing: never kept
            first = np.asarray(rt.render(None, scene, key, 2, 6))
            kept = sorted((folder / "raytrace-executables").glob("*.bin"))
            assert len(kept) == 2  # the start and the advance kernels

            def traced(*args, **kwargs):
                raise AssertionError("the kernel was traced again")

            with mock.patch.object(wavefront, "step", traced):
                again = np.asarray(rt.render(None, scene, key, 2, 6))
                assert np.array_equal(first, again)
                # Another image size is another kernel: traced, so the patched step runs.
                with pytest.raises(AssertionError, match="traced again"):
                    rt.render(None, scene.with_camera(image_width=10), key, 2, 6)
            kept[-1].write_bytes(b"not an executable")  # unreadable: compiled again, kept anew
            assert np.array_equal(np.asarray(rt.render(None, scene, key, 2, 6)), first)
            # XLA's flags change what it compiles: another key (a kernel compiled with fast
            # math, say, is never loaded by a process without it).
            plain = cache.executable_key((np.zeros(3),), ("x",))
            with mock.patch.dict(os.environ, {"XLA_FLAGS": "--xla_cpu_enable_fast_math=true"}):
                assert cache.executable_key((np.zeros(3),), ("x",)) not in (None, plain)
        with jax.debug_key_reuse(True):
            assert cache.executable_key((np.zeros(3),), ("x",)) is None
    finally:
        jax.config.update("jax_compilation_cache_dir", old)
