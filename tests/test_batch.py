"""Batches: orbit and JSON cameras, seeds in one call, frames on disk, and ``raytrace batch``."""

import json
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_checks import assert_usage_error
from PIL import Image

import raytrace as rt
from raytrace import batch, bench, cli
from raytrace.image import to_uint8

TINY = ["--width", "16", "--spp", "2", "--max-depth", "3"]  # lesson_camera: 16x9


def tiny_scene(**camera):
    return rt.builtin_scene("lesson_camera").with_camera(image_width=16, **camera)


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _rgb(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


# --- cameras --------------------------------------------------------------------------------


@pytest.mark.parametrize("vup", [(0.0, 1.0, 0.0), (0.3, 1.0, 0.2)])
def test_orbit_circles_lookat_keeping_distance_and_height(vup):
    settings = tiny_scene(vup=vup).camera
    n = 5
    cams = batch.orbit_cameras(settings, n)
    assert cams.center.shape == (n, 3) and cams.center.dtype == np.float64
    assert (cams.image_width, cams.image_height) == (16, 9)
    # The first frame is the scene's own camera, bit for bit.
    own = rt.camera_from_settings(settings)
    for got, want in zip(jax.tree.leaves(cams), jax.tree.leaves(own), strict=True):
        np.testing.assert_array_equal(got[0], want)

    lookat, axis = np.asarray(settings.lookat), _unit(np.asarray(vup))
    offset = cams.center - lookat
    start = np.asarray(settings.lookfrom) - lookat
    distance = np.linalg.norm(offset, axis=-1)
    np.testing.assert_allclose(distance, np.linalg.norm(start), rtol=1e-12)
    np.testing.assert_allclose(offset @ axis, start @ axis, atol=1e-12)
    # Every camera looks at lookat: it lies on the optical axis, -w, at the camera's distance.
    np.testing.assert_allclose(
        cams.center - distance[:, None] * cams.w, np.tile(lookat, (n, 1)), atol=1e-12
    )
    # Evenly spaced about vup, turning one way: consecutive radial parts 2 pi / n apart.
    radial = _unit(offset - (offset @ axis)[:, None] * axis)
    following = np.roll(radial, -1, axis=0)
    np.testing.assert_allclose(np.sum(radial * following, axis=-1), np.cos(2 * np.pi / n))
    np.testing.assert_allclose(np.cross(radial, following) @ axis, np.sin(2 * np.pi / n))


def test_the_orbit_tilts_and_scales_and_survives_looking_along_vup():
    settings = tiny_scene(lookfrom=(1.0, 2.0, 3.0), lookat=(0.0, 0.5, -1.0)).camera
    orbit = batch.Orbit(settings)
    lookat = np.asarray(settings.lookat)
    np.testing.assert_array_equal(orbit.lookfrom(), settings.lookfrom)  # its own view, exactly
    for turn, elevation, distance in ((30.0, 10.0, 2.0), (-150.0, 60.0, 7.5), (90.0, -45.0, 1.0)):
        offset = orbit.lookfrom(turn, elevation, distance) - lookat
        np.testing.assert_allclose(np.linalg.norm(offset), distance, rtol=1e-12)
        np.testing.assert_allclose(np.degrees(np.arcsin(offset[1] / distance)), elevation,
                                   atol=1e-9)  # fmt: skip
    # Looking straight down vup (no scene may, but an elevation slider at its end comes close):
    # no radial part, yet the sliders still tilt it off the axis.
    from types import SimpleNamespace

    above = batch.Orbit(SimpleNamespace(lookfrom=(0.0, 5.0, 0.0), lookat=(0.0, 0.0, 0.0),
                                        vup=(0.0, 1.0, 0.0)))  # fmt: skip
    assert above.elevation == 90.0
    np.testing.assert_array_equal(above.lookfrom(45.0), [0.0, 5.0, 0.0])  # turning: in place
    tilted = above.lookfrom(0.0, 30.0)
    assert np.all(np.isfinite(tilted))
    np.testing.assert_allclose(np.linalg.norm(tilted), 5.0)
    np.testing.assert_allclose(tilted[1], 5.0 * np.sin(np.radians(30.0)), atol=1e-9)


def test_orbit_of_one_and_bad_counts():
    settings = tiny_scene().camera
    one = batch.orbit_cameras(settings, 1)
    np.testing.assert_array_equal(one.center, [settings.lookfrom])
    for n in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="n must be a whole number"):
            batch.orbit_cameras(settings, n)


def test_cameras_from_json_file_and_list(tmp_path):
    base = tiny_scene().camera
    entries = [
        {"lookfrom": [1, 2, 3]},
        {"vfov": 40, "lookat": [0, 0.5, 0]},
        {"defocus_angle": 2.0, "focus_dist": 3.0, "vup": [0, 0, 1]},
    ]
    path = tmp_path / "cams.json"
    path.write_text(json.dumps(entries))
    from_file = batch.cameras_from_json(path, base)
    from_list = batch.cameras_from_json(entries, base)
    for a, b in zip(jax.tree.leaves(from_file), jax.tree.leaves(from_list), strict=True):
        np.testing.assert_array_equal(a, b)
    assert from_file.center.shape == (3, 3)
    np.testing.assert_array_equal(from_file.center[0], [1, 2, 3])
    np.testing.assert_array_equal(from_file.center[1], base.lookfrom)  # from the base
    # One defocus camera makes the stack a defocus stack; the pinholes keep a zero disk.
    assert from_file.defocus
    np.testing.assert_array_equal(from_file.defocus_disk_u[:2], 0.0)
    assert np.all(np.linalg.norm(from_file.defocus_disk_u[2]) > 0)
    view = np.asarray(base.lookfrom) - np.asarray([0.0, 0.5, 0.0])
    np.testing.assert_allclose(from_file.w[1], _unit(view), atol=1e-15)  # its own lookat
    settings = batch.camera_settings_from_json(entries, base)
    assert settings[1].vfov == 40.0 and settings[1].lookat == (0.0, 0.5, 0.0)
    # An image size given for every camera replaces the base's.
    sized = batch.cameras_from_json([{"image_width": 8}, {"image_width": 8, "vfov": 30}], base)
    assert (sized.image_width, sized.image_height) == (8, 4)


BAD_CAMERAS = [
    ([], "cameras: the list is empty"),
    ({"lookfrom": [1, 2, 3]}, "cameras: expected a list"),
    ([3], "cameras[0]: expected a camera object"),
    ([{}, {"vfov": 200}], "cameras[1].vfov: must be between 0 and 180"),
    ([{}, {}, {"vfov": "wide"}], "cameras[2].vfov: expected a number"),
    ([{"lookfron": [1, 2, 3]}], "cameras[0].lookfron: unknown key; did you mean 'lookfrom'?"),
    ([{"lookfrom": 5}], "cameras[0].lookfrom: expected 3 numbers"),
    ([{"lookfrom": [1, 2]}], "cameras[0].lookfrom"),
    ([{"lookat": [3, 3, 2]}], "cameras[0].lookat: equals lookfrom"),
    ([{"vup": [0, 0, 0]}], "cameras[0].vup"),
    ([{"focus_dist": 0}], "cameras[0].focus_dist"),
    ([{"defocus_angle": -1}], "cameras[0].defocus_angle"),
    ([{"samples_per_pixel": 4}], "cameras[0].samples_per_pixel: not a per-camera setting"),
    ([{}, {"image_width": 8}], "cameras[1].image_width: image size 8x4 differs"),
]


@pytest.mark.parametrize("entries, message", BAD_CAMERAS, ids=[m for _, m in BAD_CAMERAS])
def test_bad_camera_entries_name_entry_and_key(entries, message):
    with pytest.raises(rt.SceneError) as err:
        batch.cameras_from_json(entries, tiny_scene().camera)
    assert str(err.value).startswith(message)


def test_bad_cameras_files_name_the_file(tmp_path):
    base = tiny_scene().camera
    with pytest.raises(rt.SceneError, match="missing.json: no such cameras file"):
        batch.cameras_from_json(tmp_path / "missing.json", base)
    (tmp_path / "broken.json").write_text("[{")
    with pytest.raises(rt.SceneError, match="broken.json: malformed JSON at line 1"):
        batch.cameras_from_json(tmp_path / "broken.json", base)
    (tmp_path / "nan.json").write_text('[{"vfov": NaN}]')
    with pytest.raises(rt.SceneError, match=r"nan.json: cameras\[0\].vfov"):
        batch.cameras_from_json(tmp_path / "nan.json", base)


# --- rendering ------------------------------------------------------------------------------


def test_batch_of_an_orbit_equals_single_renders_and_the_loop(key):
    scene = tiny_scene()
    cams = batch.orbit_cameras(scene.camera, 3)
    images = np.asarray(rt.render_batch(cams, scene, key, 8, 10))
    again = np.asarray(rt.render_batch(cams, scene, jax.random.fold_in(key, 99), 8, 10))
    assert images.shape == (3, 9, 16, 3)
    loop = np.asarray(bench.loop_render(cams, scene, key, 8, 10))
    for b in range(3):
        camera = jax.tree.map(lambda x, b=b: x[b], cams)
        single = np.asarray(rt.render(camera, scene, jax.random.fold_in(key, b), 8, 10))
        np.testing.assert_array_equal(loop[b], single)  # the loop is these very renders
        if b == 0:  # the batch traces in the first camera's frame: the very same samples
            np.testing.assert_allclose(images[0], single, atol=1e-5)
            continue
        # The others draw the same numbers in a turned frame: the same image up to noise.
        noise = np.mean(np.abs(images[b] - again[b]))
        assert np.mean(np.abs(images[b] - single)) < 1.3 * noise
        assert abs(float(np.mean(images[b]) - np.mean(single))) < 0.02
        # ... and a different view from the first.
        assert np.mean(np.abs(images[b] - images[0])) > 1.4 * noise


def test_one_camera_under_many_seeds_gives_single_renders_whose_mean_converges():
    scene = tiny_scene()
    seeds = list(range(16))
    images = np.asarray(rt.render_batch(None, scene, None, 2, 10, keys=seeds), np.float64)
    assert images.shape == (16, 9, 16, 3)
    for s in (0, 7, 15):
        single = np.asarray(rt.render(None, scene, jax.random.key(s), 2, 10))
        np.testing.assert_allclose(images[s], single, atol=1e-5)
    keys = jnp.stack([jax.random.key(s) for s in seeds])
    np.testing.assert_allclose(rt.render_batch(None, scene, None, 2, 10, keys=keys), images,
                               atol=1e-6)  # fmt: skip
    # Independent images: the variance of a mean of n of them falls as 1 / n.
    per_image = images.var(axis=0, ddof=1).mean()
    for n in (2, 4, 8):
        means = images.reshape(16 // n, n, *images.shape[1:]).mean(axis=1)
        ratio = per_image / means.var(axis=0, ddof=1).mean()
        assert 0.6 * n < ratio < 1.6 * n, (n, ratio)
    # ... towards the converged image.
    reference = np.asarray(rt.render(None, scene, jax.random.key(99), 64, 10), np.float64)
    mse_one = np.mean((images[0] - reference) ** 2)
    mse_mean = np.mean((images.mean(axis=0) - reference) ** 2)
    assert mse_mean < mse_one / 5


def test_bad_seeds_and_keys_are_rejected(key):
    scene = tiny_scene()
    for bad in ([], [1.5], [-1], [2**32], 3):
        with pytest.raises(ValueError, match="seeds"):
            rt.render_batch(None, scene, None, 1, 1, keys=bad)
    cams = batch.orbit_cameras(scene.camera, 3)
    with pytest.raises(ValueError, match=r"one key per camera \(3\), got 2"):
        rt.render_batch(cams, scene, None, 1, 1, keys=jnp.stack([key, key]))
    with pytest.raises(ValueError, match="one camera needs keys"):
        rt.render_batch(None, scene, key, 1, 1)


# --- frames on disk -------------------------------------------------------------------------


@pytest.mark.parametrize("n, grid", [(1, (1, 1)), (2, (1, 2)), (3, (2, 2)), (5, (2, 3))])
def test_sheet_grid(n, grid):
    assert batch.sheet_grid(n) == grid


def test_write_frames_png_gif_and_sheet(tmp_path):
    rng = np.random.default_rng(0)
    frames = rng.uniform(0.0, 1.2, (5, 4, 6, 3)).astype(np.float32)
    out = tmp_path / "out"
    paths = batch.write_frames(frames, out, "spin")
    assert [p.name for p in paths.frames] == [f"spin_00{k}.png" for k in range(5)]
    assert (paths.gif.name, paths.sheet.name) == ("spin.gif", "spin_sheet.png")
    # Exactly these files: no temporary file left behind.
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [p.name for p in paths.frames] + ["spin.gif", "spin_sheet.png"]
    )
    for frame, path in zip(frames, paths.frames, strict=True):
        np.testing.assert_array_equal(_rgb(path), to_uint8(frame))
    with Image.open(paths.gif) as gif:
        assert gif.n_frames == 5 and gif.size == (6, 4)
        assert gif.info.get("loop") == 0
    sheet = _rgb(paths.sheet)
    assert sheet.shape == (2 * 4, 3 * 6, 3)  # 2 rows of 3
    np.testing.assert_array_equal(sheet[4:8, 0:6], to_uint8(frames[3]))
    np.testing.assert_array_equal(sheet[0:4, 12:18], to_uint8(frames[2]))
    np.testing.assert_array_equal(sheet[4:8, 12:18], 0)  # past the last frame: black
    # Writing again replaces the files in place.
    batch.write_frames(frames[::-1], out, "spin")
    np.testing.assert_array_equal(_rgb(out / "spin_000.png"), to_uint8(frames[4]))
    assert len(list(out.iterdir())) == 7


def test_write_frames_linear_and_only_what_is_asked(tmp_path):
    import OpenEXR

    rng = np.random.default_rng(1)
    frames = rng.uniform(0.0, 3.0, (2, 4, 6, 3)).astype(np.float32)  # linear: above 1 too
    paths = batch.write_frames(
        frames, tmp_path, "f", png=False, gif=False, sheet=False, linear=("npy", "exr")
    )
    assert paths.frames == () and paths.gif is None and paths.sheet is None
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["f_000.npy", "f_001.npy", "f_000.exr", "f_001.exr"]
    )
    for k in range(2):
        np.testing.assert_array_equal(np.load(tmp_path / f"f_{k:03d}.npy"), frames[k])
        with OpenEXR.File(str(tmp_path / f"f_{k:03d}.exr")) as exr:
            np.testing.assert_array_equal(exr.channels()["RGB"].pixels, frames[k])
    with pytest.raises(ValueError, match="'png'"):
        batch.write_frames(frames, tmp_path, "g", linear=("png",))


def test_manifest_round_trips_and_names_every_file(tmp_path):
    scene = tiny_scene(samples_per_pixel=2, max_depth=3)
    settings = batch.orbit_settings(scene.camera, 3)
    frames, stats = batch.run_batch(scene, "spin", settings, tmp_path, seed=7, linear=("npy",))
    manifest = batch.read_manifest(frames.manifest)
    again = tmp_path / "again.json"
    batch.write_manifest(manifest, again)
    assert batch.read_manifest(again) == manifest
    assert manifest.format == "raytrace-batch/1"
    assert (manifest.image_width, manifest.image_height, manifest.max_depth) == (16, 9, 3)
    assert (manifest.gif, manifest.sheet) == ("spin.gif", "spin_sheet.png")
    images = rt.render_batch(batch.orbit_cameras(scene.camera, 3), scene, jax.random.key(7))
    for b, record in enumerate(manifest.frames):
        assert record.index == b and record.samples_per_pixel == 2 and record.seed == 7
        assert record.key == f"fold_in(key(7), {b})"
        assert record.camera["lookfrom"] == list(settings[b].lookfrom)
        assert record.camera["vfov"] == settings[b].vfov
        assert record.seconds > 0
        assert (tmp_path / record.png).is_file()
        linear = np.load(tmp_path / record.linear["npy"])
        np.testing.assert_allclose(linear, images[b], atol=1e-5)  # what the manifest says
    assert abs(sum(r.seconds for r in manifest.frames) - stats.seconds) < 1e-6
    (tmp_path / "bad.json").write_text('{"format": "raytrace-scene/1"}')
    with pytest.raises(rt.SceneError, match="raytrace-batch/1"):
        batch.read_manifest(tmp_path / "bad.json")


def test_work_past_the_sample_limit_is_split_by_itself():
    scene = tiny_scene(samples_per_pixel=4, max_depth=3)  # 144 pixels, 576 samples a camera
    settings = batch.orbit_settings(scene.camera, 3)
    cameras = batch.orbit_cameras(scene.camera, 3)
    whole = rt.render_batch(cameras, scene, jax.random.key(5))
    # Groups of whole cameras: frame b still draws from fold_in(key, b).
    assert batch.plan_chunks(3, 144, 4, max_samples=1200) == [
        batch.Chunk((0, 1), 4),
        batch.Chunk((2,), 4),
    ]
    grouped, stats = rt.render_batch(
        cameras, scene, jax.random.key(5), max_samples=1200, with_stats=True
    )
    seconds = stats.frame_seconds
    np.testing.assert_allclose(grouped[:2], whole[:2], atol=1e-5)
    # A group is traced in its first camera's frame: frame 2 is camera 2 rendered alone.
    alone = rt.render(rt.camera_from_settings(settings[2]), scene,
                      jax.random.fold_in(jax.random.key(5), 2))  # fmt: skip
    np.testing.assert_allclose(grouped[2], alone, atol=1e-5)
    assert stats.samples == 3 * 576 and len(seconds) == 3
    # A camera too big for one call: parts of fewer samples, averaged by their weight.
    assert batch.plan_chunks(1, 144, 4, max_samples=300) == [
        batch.Chunk((0,), 2, 0),
        batch.Chunk((0,), 2, 1),
    ]
    cams = batch.stack_cameras([rt.camera_from_settings(settings[0])])
    split, stats = rt.render_batch(
        cams, scene, jax.random.key(5), max_samples=300, with_stats=True
    )
    key = jax.random.fold_in(jax.random.key(5), 0)
    parts = [
        rt.render_batch(cams, scene, None, 2, 3, keys=jax.random.fold_in(key, k)[None])[0]
        for k in range(2)
    ]
    np.testing.assert_allclose(split[0], (parts[0] + parts[1]) / 2, atol=1e-6)
    assert stats.samples == 576


def test_cameras_as_json_lines_from_a_file_or_stdin(tmp_path, monkeypatch):
    import io

    base = tiny_scene().camera
    lines = '{"lookfrom": [3, 3, 2]}\n\n{"vfov": 40}\n'
    path = tmp_path / "cams.jsonl"
    path.write_text(lines)
    from_file = batch.camera_settings_from_json(path, base)
    monkeypatch.setattr("sys.stdin", io.StringIO(lines))
    from_stdin = batch.camera_settings_from_json("-", base)
    assert from_file == from_stdin
    assert [s.vfov for s in from_file] == [base.vfov, 40.0]
    assert from_file[0].lookfrom == (3.0, 3.0, 2.0)
    monkeypatch.setattr("sys.stdin", io.StringIO('{"vfov": 30}\n[1, 2\n'))
    with pytest.raises(rt.SceneError, match="<stdin>: line 2"):
        batch.camera_settings_from_json("-", base)


def test_write_frames_all_or_nothing(tmp_path, monkeypatch):
    frames = np.full((3, 2, 2, 3), 0.5, np.float32)

    def broken(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(batch, "_gif_bytes", broken)
    with pytest.raises(OSError):
        batch.write_frames(frames, tmp_path, "x")
    assert list(tmp_path.iterdir()) == []
    for bad in (frames[0], np.zeros((0, 2, 2, 3)), np.full((1, 2, 2, 3), np.nan)):
        with pytest.raises(ValueError):
            batch.write_frames(bad, tmp_path, "x")
    assert list(tmp_path.iterdir()) == []


# --- the command line -----------------------------------------------------------------------


def _cameras_file(tmp_path: Path, entries, name="cams.json") -> str:
    path = tmp_path / "in" / name
    path.write_text(entries if isinstance(entries, str) else json.dumps(entries))
    return str(path)


def _run(capsys, argv):
    status = cli.main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def _names(folder: Path, n: int, name="lesson_camera"):
    frames = [f"{name}_{k:03d}.png" for k in range(n)]
    return sorted(frames + [f"{name}.gif", f"{name}_sheet.png", f"{name}.json"])


def test_batch_orbit_writes_frames_gif_and_sheet(run_dir, capsys):
    status, out, err = _run(capsys, ["batch", "--orbit", "3", *TINY, "--out", "spin"])
    assert status == 0, err
    assert err == ""  # not a terminal: no progress unless asked
    assert out.count("\n") == 1
    assert out.startswith(
        "wrote 3 frames spin/lesson_camera_000.png ... spin/lesson_camera_002.png"
    )
    assert (
        "spin/lesson_camera.gif, spin/lesson_camera_sheet.png and spin/lesson_camera.json "
        "(16x9, 2 spp; render " in out
    )
    assert "rays/s" in out
    folder = run_dir / "spin"
    assert sorted(p.name for p in folder.iterdir()) == _names(folder, 3)
    scene = tiny_scene(samples_per_pixel=2, max_depth=3)
    expected = rt.render_batch(batch.orbit_cameras(scene.camera, 3), scene, jax.random.key(0))
    for k in range(3):
        np.testing.assert_array_equal(
            _rgb(folder / f"lesson_camera_{k:03d}.png"), to_uint8(expected[k])
        )
    with Image.open(folder / "lesson_camera.gif") as gif:
        assert gif.n_frames == 3
    assert _rgb(folder / "lesson_camera_sheet.png").shape == (18, 32, 3)


def test_batch_cameras_file_default_folder_and_progress(run_dir, capsys):
    cams = _cameras_file(
        run_dir.parent, [{"lookfrom": [3, 3, 2]}, {"lookfrom": [-2, 2, 1]}, {"vfov": 40}]
    )
    status, out, err = _run(capsys, ["batch", "--cameras", cams, *TINY, "--progress"])
    assert status == 0, err
    assert out.startswith("wrote 3 frames lesson_camera_frames/lesson_camera_000.png ")
    lines = err.splitlines()
    assert lines and all(line.startswith("render: ") for line in lines)
    done = re.search(r"(\d+)/(\d+) samples \(100%\)", lines[-1])
    assert done and done[1] == done[2] and int(done[2]) % 288 == 0  # 16x9 at 2 spp a camera
    folder = run_dir / "lesson_camera_frames"
    assert [p.name for p in run_dir.iterdir()] == [folder.name]
    assert sorted(p.name for p in folder.iterdir()) == _names(folder, 3)


def test_batch_for_a_pipeline_stdin_cameras_linear_frames_no_gif_or_sheet(
    run_dir, capsys, monkeypatch
):
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO('{"lookfrom": [3, 3, 2]}\n{"vfov": 40}\n'))
    argv = ["batch", "--cameras", "-", *TINY, "--linear", "npy", "--no-gif", "--no-sheet"]
    status, out, err = _run(capsys, [*argv, "--out", "f"])
    assert status == 0, err
    assert out.startswith(
        "wrote 2 frames f/lesson_camera_000.png ... f/lesson_camera_001.png, 2 linear files "
        "f/lesson_camera_000.npy ... f/lesson_camera_001.npy and f/lesson_camera.json (16x9"
    )
    names = sorted(p.name for p in (run_dir / "f").iterdir())
    assert names == sorted(
        [f"lesson_camera_00{k}.{ext}" for k in range(2) for ext in ("png", "npy")]
        + ["lesson_camera.json"]
    )
    manifest = batch.read_manifest(run_dir / "f" / "lesson_camera.json")
    assert [f.camera["vfov"] for f in manifest.frames] == [20.0, 40.0]
    assert manifest.gif is None and manifest.sheet is None


# (argv, what the error line must name); a callable argv gets tmp_path for input files.
BAD = [
    (["batch", "--orbit", "0"], "--orbit: expected a whole number >= 1"),
    (["batch", "--orbit", "-2"], "--orbit"),
    (["batch", "--orbit", "x"], "--orbit"),
    (["batch", "--orbit", "2.5"], "--orbit"),
    (lambda t: ["batch", "--orbit", "3", "--cameras", _cameras_file(t, [{}])], "--cameras"),
    (["batch"], "--orbit/--cameras"),
    (["batch", *TINY], "--orbit/--cameras"),
    (lambda t: ["batch", "--cameras", str(t / "in" / "missing.json")], "no such cameras file"),
    (lambda t: ["batch", "--cameras", _cameras_file(t, "[{")], "malformed JSON"),
    (lambda t: ["batch", "--cameras", _cameras_file(t, [])], "the list is empty"),
    (
        lambda t: ["batch", "--cameras", _cameras_file(t, [{}, {"vfov": 200}])],
        "--cameras: ",
    ),
    (lambda t: ["batch", "--cameras", _cameras_file(t, [{}, {"vfov": 200}])], "cameras[1].vfov"),
    (
        lambda t: ["batch", "--cameras", _cameras_file(t, [{"lookfron": [1, 2, 3]}])],
        "cameras[0].lookfron: unknown key; did you mean 'lookfrom'?",
    ),
    (
        lambda t: ["batch", "--cameras", _cameras_file(t, [{}, {"image_width": 8}])],
        "cameras[1].image_width",
    ),
    (["batch", "--orbit", "3", "--vfov", "30"], "--vfov: unknown flag"),
    (["batch", "--orbits", "3"], "--orbits: unknown flag; did you mean --orbit?"),
    (["batch", "lesson_camera", "--orbit", "3", "extra"], "'extra'"),
    (["batch", "--orbit", "3", "--spp", "0"], "--spp"),
    (["batch", "--orbit", "3", "--spp", "2.5"], "--spp"),
    (["batch", "--orbit", "3", "--max-depth", "0"], "--max-depth"),
    (["batch", "--orbit", "3", "--width", "0"], "--width"),
    (["batch", "--orbit", "3", "--seed", "-1"], "--seed"),
    (["batch", "lesson_camra", "--orbit", "3"], "did you mean 'lesson_camera'?"),
    (["batch", "--orbit", "3", "--out", "nowhere/frames"], "--out"),
    (lambda t: ["batch", "--orbit", "3", "--out", _cameras_file(t, [{}])], "--out"),
    (["batch", "--orbit", "3", "--linear", "tiff"], "--linear: unknown format 'tiff'"),
    (["batch", "--orbit", "3", "--linear", ","], "--linear"),
    (
        ["batch", "--orbit", "3", "--no-png", "--no-gif", "--no-sheet", "--no-manifest"],
        "nothing left to write",
    ),
    (
        lambda t: ["batch", "--cameras", _cameras_file(t, '{"vfov": 30}\n{"vfov"', "c.jsonl")],
        "line 2",
    ),
]


@pytest.mark.parametrize("argv, names", BAD, ids=[str(i) for i in range(len(BAD))])
def test_batch_bad_input_is_one_line_exit_2_and_writes_nothing(argv, names, run_dir, capsys):
    if callable(argv):
        argv = argv(run_dir.parent)
    inputs = sorted((run_dir.parent / "in").iterdir())
    status, out, err = _run(capsys, argv)
    assert_usage_error(status, out, err, names)
    assert list(run_dir.iterdir()) == []
    assert sorted((run_dir.parent / "in").iterdir()) == inputs


def test_batch_interrupted_or_failing_write_leaves_nothing(run_dir, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(batch, "trace_prepared", interrupted)
        status, out, err = _run(capsys, ["batch", "--orbit", "3", *TINY])
    assert status == 130 and out == "" and len(err.splitlines()) == 1
    assert list(run_dir.iterdir()) == []

    def disk_full(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(batch, "_gif_bytes", disk_full)  # after the frames' PNGs are written
    status, out, err = _run(capsys, ["batch", "--orbit", "3", *TINY])
    assert status == 1 and out == ""
    assert err.startswith("raytrace: error: cannot write in 'lesson_camera_frames': ")
    assert err.count("\n") == 1
    assert list(run_dir.iterdir()) == []


def test_batch_help(capsys):
    status, out, _ = _run(capsys, ["batch", "--help"])
    assert status == 0
    for flag in ["--orbit", "--cameras", "--spp", "--max-depth", "--seed", "--width", "--out"]:
        assert flag in out
    status, out, _ = _run(capsys, ["--help"])
    assert status == 0 and "batch" in out
