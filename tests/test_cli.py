"""The command line: exit codes, one-line errors naming the flag or key, and what gets written."""

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from cli_checks import assert_usage_error

from raytrace import cli
from raytrace.scene import builtin_scene, save_scene, scene_to_dict

TINY = ["--width", "16", "--spp", "2", "--max-depth", "3"]  # lesson_camera: 16x9


def _scene_file(tmp_path: Path, text: str | bytes, name="scene.json") -> str:
    path = tmp_path / "in" / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return str(path)


def _lesson_doc(**camera) -> str:
    doc = scene_to_dict(builtin_scene())
    doc["camera"].update(camera)
    return json.dumps(doc)


def _run(capsys, argv):
    status = cli.main(argv)
    out, err = capsys.readouterr()
    return status, out, err


# --- bad input ------------------------------------------------------------------------------

# (argv, what the error line must name); a callable argv gets tmp_path for input files.
BAD = [
    # scene files
    (lambda t: ["render", str(t / "in" / "missing.json")], "missing.json"),
    (lambda t: ["render", _scene_file(t, b"\xff\xfe\x00")], "cannot read"),
    (lambda t: ["render", _scene_file(t, "{")], "malformed JSON"),
    (
        lambda t: ["render", _scene_file(t, _lesson_doc().replace('"vfov": 20.0', '"vfov": NaN'))],
        "camera.vfov",
    ),
    (
        lambda t: ["render", _scene_file(t, _lesson_doc(lookfron=[1, 2, 3]))],
        "camera.lookfron: unknown key; did you mean 'lookfrom'?",
    ),
    (lambda t: ["render", _scene_file(t, _lesson_doc(vfov="wide"))], "camera.vfov"),
    (lambda t: ["render", _scene_file(t, _lesson_doc(vfov=180))], "camera.vfov"),
    (lambda t: ["render", _scene_file(t, _lesson_doc(image_width=0))], "camera.image_width"),
    # built-in scenes and commands
    (["render", "lesson_camra"], "did you mean 'lesson_camera'?"),
    (["rendr"], "did you mean render?"),
    (["grade"], "give the notebooks or folders to grade"),
    (["grade", "nowhere.ipynb"], "nowhere.ipynb"),
    (["grade", ".", "--timeout", "0"], "--timeout"),
    (["bench", "--quik"], "did you mean --quick?"),
    (["bench", "--quick", "--smoke"], "--smoke"),
    ([], "missing command"),
    (["--spp", "2"], "--spp"),
    # flags argparse rejects
    (["render", "--sp", "2"], "--sp: unknown flag; did you mean --spp?"),
    (["render", "--max-dept=3"], "did you mean --max-depth?"),
    (["render", "--spp"], "--spp"),
    (["render", "lesson_camera", "extra"], "'extra'"),
    # flag values
    (["render", "--vfov", "0"], "--vfov"),
    (["render", "--vfov", "180"], "--vfov"),
    (["render", "--vfov", "nan"], "--vfov"),
    (["render", "--vfov", "wide"], "--vfov"),
    (["render", "--width", "0"], "--width"),
    (["render", "--spp", "0"], "--spp"),
    (["render", "--spp", "2.5"], "--spp"),
    (["render", "--spp", "many"], "--spp"),
    (["render", "--max-depth", "0"], "--max-depth"),
    (["render", "--defocus-angle", "-1"], "--defocus-angle"),
    (["render", "--focus-dist", "0"], "--focus-dist"),
    (["render", "--focus-dist", "-1"], "--focus-dist"),
    (["render", "--seed", "-1"], "--seed"),
    (["render", "--seed", "4294967296"], "--seed"),
    (["render", "--seed", "x"], "--seed"),
    (["render", "--lookat", "3,3,2"], "--lookat"),  # lesson_camera's lookfrom
    (["render", "--lookfrom", "0,0,-1"], "--lookfrom"),  # lesson_camera's lookat
    (["render", "--lookfrom", "-1,2,3", "--lookat", "-1,2,3"], "--lookat"),
    (["render", "--vup", "1,1,1"], "--vup"),  # along lookfrom - lookat
    (["render", "--vup", "0,0,0"], "--vup"),
    (["render", "--lookfrom", "0,5,-1"], "--lookfrom"),  # the view runs along vup
    (["render", "--lookfrom", "1,2"], "--lookfrom"),
    (["render", "--lookfrom", "a,b,c"], "--lookfrom"),
    (["render", "--lookfrom", "nan,0,0"], "--lookfrom"),
    (["render", "--vup", "1,2,3,4"], "--vup"),
    (["render", "--precision", "float16"], "--precision"),
    (["render", "--precision", "float46"], "did you mean float64?"),
    # outputs
    (["render", "--out", "nowhere/x.png"], "--out"),
    (["render", "--linear-out", "nowhere/x.npy"], "--linear-out"),
    (["render", "--out", "."], "--out"),
    (["render", "--out", "same.npy", "--linear-out", "same.npy"], "--linear-out"),
    # the library's own limit, checked before any work
    (["render", "--spp", "100000000"], "2^31"),
    # grading
    (["grade", "."], "no notebooks"),
    (["grade", ".", "--jobs", "0"], "--jobs"),
    (["grade", ".", "--memory", "10"], "--memory"),
    (["grade", ".", "--timeout", "soon"], "--timeout"),
    (["grade", ".", "--exercise", "9"], "--exercise"),
    (["grade", ".", "--csv", "nowhere/x.csv"], "--csv"),
    (["exercises", "--source", "nowhere"], "nowhere"),
]


@pytest.mark.parametrize("argv, names", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(argv, names, run_dir, capsys):
    if callable(argv):
        argv = argv(run_dir.parent)
    status, out, err = _run(capsys, argv)
    assert_usage_error(status, out, err, names)
    assert list(run_dir.iterdir()) == []


def test_help(capsys):
    status, out, _ = _run(capsys, ["--help"])
    assert status == 0 and "render" in out
    status, out, _ = _run(capsys, ["render", "--help"])
    assert status == 0
    for flag in ["--spp", "--max-depth", "--linear-out", "--defocus-angle", "--progress"]:
        assert flag in out


# --- renders --------------------------------------------------------------------------------


def _render(capsys, *argv):
    status, out, err = _run(capsys, ["render", *argv])
    assert status == 0, err
    return out, err


def test_render_writes_png_and_linear(run_dir, capsys):
    out, err = _render(capsys, *TINY, "--out", "a.png", "--linear-out", "a.npy")
    assert out.startswith("wrote a.png and a.npy (16x9, 2 spp; ")
    assert out.count("\n") == 1 and "rays/s;" in out and "compile" in out and "peak memory" in out
    assert err == ""  # stderr is not a terminal: no progress unless asked
    png = matplotlib.image.imread("a.png")
    assert png.shape[:2] == (9, 16)
    linear = np.load("a.npy")
    assert linear.shape == (9, 16, 3) and linear.dtype == np.float32
    assert np.all(np.isfinite(linear)) and linear.max() > 0
    # the PNG is the gamma-corrected linear image
    expected = np.clip(np.sqrt(linear), 0, 0.999)
    np.testing.assert_allclose(png[..., :3], expected, atol=1 / 255 + 1e-6)
    assert sorted(p.name for p in run_dir.iterdir()) == ["a.npy", "a.png"]


def test_default_png_name_and_linear_only(run_dir, capsys):
    out, _ = _render(capsys, *TINY)
    assert out.startswith("wrote lesson_camera.png ")
    assert [p.name for p in run_dir.iterdir()] == ["lesson_camera.png"]
    (run_dir / "lesson_camera.png").unlink()
    out, _ = _render(capsys, *TINY, "--linear-out", "only.npy")
    assert out.startswith("wrote only.npy ")
    assert [p.name for p in run_dir.iterdir()] == ["only.npy"]


def test_seed_decides_the_image(run_dir, capsys):
    _render(capsys, *TINY, "--linear-out", "a.npy")
    _render(capsys, *TINY, "--linear-out", "b.npy", "--seed", "0")
    _render(capsys, *TINY, "--linear-out", "c.npy", "--seed", "1")
    a, b, c = (np.load(f"{name}.npy") for name in "abc")
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_flags_override_the_scene(run_dir, capsys):
    _render(capsys, *TINY, "--linear-out", "base.npy")
    _render(capsys, *TINY, "--linear-out", "vfov.npy", "--vfov", "60")
    _render(capsys, *TINY, "--linear-out", "moved.npy", "--lookfrom", "-2,2,1", "--lookat=0,0,-1")
    base, vfov, moved = (np.load(f"{name}.npy") for name in ("base", "vfov", "moved"))
    assert not np.array_equal(base, vfov)
    assert not np.array_equal(base, moved)
    out, _ = _render(
        capsys, "--width", "8", "--spp", "1", "--max-depth", "2", "--linear-out", "small.npy"
    )
    assert "(8x4, 1 spp; " in out
    assert np.load("small.npy").shape == (4, 8, 3)


def test_scene_file(run_dir, capsys):
    scene = builtin_scene("white_furnace").with_camera(
        image_width=8, samples_per_pixel=3, max_depth=4
    )
    path = run_dir.parent / "in" / "furnace.json"
    save_scene(scene, path)
    out, _ = _render(capsys, str(path))
    assert out.startswith("wrote furnace.png (8x8, 3 spp; ")  # the file's stem names it
    assert matplotlib.image.imread("furnace.png").shape[:2] == (8, 8)
    out, _ = _render(capsys, str(path), "--spp", "1", "--out", "one.png")
    assert "(8x8, 1 spp; " in out


def test_progress(run_dir, capsys):
    _, err = _render(capsys, *TINY, "--progress")
    lines = err.splitlines()
    assert lines and all(line.startswith("render: ") for line in lines)
    assert "288/288 samples (100%)" in lines[-1]
    assert "rays/s" in lines[-1] and "left" in lines[-1]


def test_progress_in_place_on_a_terminal(run_dir, capsys, monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert cli.main(["render", *TINY]) == 0
    text = terminal.getvalue()
    assert text.startswith("\r") and text.endswith("\n") and text.count("\n") == 1
    assert "288/288 samples (100%)" in text.rsplit("\r", 1)[-1]


def test_float64(run_dir, capsys):
    _render(
        capsys,
        "white_furnace",
        "--width",
        "4",
        "--spp",
        "1",
        "--max-depth",
        "2",
        "--precision",
        "float64",
        "--linear-out",
        "x.npy",
    )
    assert np.load("x.npy").dtype == np.float32


def test_interrupt_exits_130_and_leaves_nothing(run_dir, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "render_with_stats", interrupted)
    status, out, err = _run(capsys, ["render", *TINY, "--linear-out", "x.npy", "--out", "x.png"])
    assert status == 130 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("raytrace: ")
    assert list(run_dir.iterdir()) == []


def test_interrupt_between_files_leaves_neither(run_dir, capsys, monkeypatch):
    def interrupted(image, path):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "save_linear", interrupted)
    status, _, _ = _run(capsys, ["render", *TINY, "--linear-out", "x.npy", "--out", "x.png"])
    assert status == 130
    assert list(run_dir.iterdir()) == []


def test_python_m_raytrace(tmp_path):
    root = str(Path(cli.__file__).parents[1])
    path = [root, os.environ.get("PYTHONPATH")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, path)))

    def raytrace(*argv):
        return subprocess.run(
            [sys.executable, "-m", "raytrace", *argv],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )

    result = raytrace("render", *TINY, "--out", "x.png", "--linear-out", "x.npy")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("wrote x.png and x.npy (16x9, 2 spp; ")
    assert np.load(tmp_path / "x.npy").shape == (9, 16, 3)
    assert matplotlib.image.imread(tmp_path / "x.png").shape[:2] == (9, 16)
    result = raytrace("render", "--sp", "2")
    assert result.returncode == 2
    assert result.stderr == "raytrace: error: --sp: unknown flag; did you mean --spp?\n"


def test_failed_write_exits_1_and_leaves_nothing(run_dir, capsys, monkeypatch):
    def disk_full(image, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cli, "save_linear", disk_full)
    status, out, err = _run(capsys, ["render", *TINY, "--linear-out", "x.npy", "--out", "x.png"])
    assert status == 1 and out == ""
    assert err.startswith("raytrace: error: cannot write 'x.npy': ") and err.count("\n") == 1
    assert list(run_dir.iterdir()) == []  # the PNG written first is taken back


def test_render_and_batch_share_their_scene_flags(capsys):
    """The flags both commands take are declared once: each command's help lists them all, and
    a misspelt one is answered with the same suggestion under either command."""
    shared = ["--spp", "--max-depth", "--seed", "--width", "--progress"]
    for command in ("render", "batch"):
        status, out, _ = _run(capsys, [command, "--help"])
        assert status == 0 and all(flag in out for flag in shared), out
        status, out, err = _run(capsys, [command, "--max-dept", "3"])
        assert_usage_error(status, out, err, "did you mean --max-depth?")
    status, out, err = _run(capsys, ["batch", "--vfov", "30"])  # a render-only flag
    assert_usage_error(status, out, err, "--vfov: unknown flag")
