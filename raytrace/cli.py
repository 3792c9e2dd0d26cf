"""The command line: ``raytrace render [SCENE] [flags]``, ``raytrace batch [SCENE] [flags]``.

Argument parsing, validation and exit codes only; the work is done by library functions
(``scene.builtin_scene``/``load_scene``, ``Scene.with_camera``, ``rendering.render_with_stats``,
``image.save_png``/``save_linear``). Exit status: 0 done, 2 bad input (one line on stderr, nothing
written), 1 an output could not be written, 130 interrupted.
"""

from __future__ import annotations

import argparse
import difflib
import math
import os
import re
import sys
from pathlib import Path

import jax

from . import __version__
from ._devices import use_all_cpu_cores
from .batch import (
    camera_settings_from_json,
    linear_formats,
    make_manifest,
    orbit_settings,
    render_batch,
    stack_cameras,
    write_frames,
)
from .cache import enable_compilation_cache
from .files import write_atomic
from .image import save_linear, save_png
from .progress import TerminalLine, per_second
from .rendering import render_with_stats
from .scene import (
    BUILTIN_SCENES,
    DEFAULT_SCENE,
    Scene,
    SceneError,
    builtin_scene,
    load_scene,
)
from .validate import whole_at_least
from .world import camera_from_settings

PRECISIONS = ("float32", "float64")

# Camera flags and the scene keys (``camera.<key>``) they set.
CAMERA_FLAGS = {
    "--spp": "samples_per_pixel",
    "--max-depth": "max_depth",
    "--width": "image_width",
    "--lookfrom": "lookfrom",
    "--lookat": "lookat",
    "--vup": "vup",
    "--vfov": "vfov",
    "--defocus-angle": "defocus_angle",
    "--focus-dist": "focus_dist",
}
INT_FLAGS = {"--spp", "--max-depth", "--width"}
VECTOR_FLAGS = ("--lookfrom", "--lookat", "--vup")
_NEGATIVE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)  # a value, not a flag


class UsageError(Exception):
    """Bad input: reported as one ``raytrace: error: ...`` line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors, and the flags it declares written down (``flags``), so an
    unknown flag can be answered with the nearest known one. Flags from ``parents`` count."""

    def __init__(self, *args, parents=(), **kwargs):
        self.flags: set[str] = set()  # before __init__, which declares --help
        super().__init__(*args, parents=parents, **kwargs)
        for parent in parents:
            self.flags |= parent.flags

    def add_argument(self, *names, **kwargs):
        action = super().add_argument(*names, **kwargs)
        self.flags.update(action.option_strings)
        return action

    def add_mutually_exclusive_group(self, **kwargs):
        group = super().add_mutually_exclusive_group(**kwargs)
        add = group.add_argument

        def add_argument(*names, **kw):
            action = add(*names, **kw)
            self.flags.update(action.option_strings)
            return action

        group.add_argument = add_argument
        return group

    def error(self, message):  # argparse's own errors: one line, no usage dump
        raise UsageError(message.removeprefix("argument "))


def _near(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""


# --- flags shared by several commands, declared once (argparse parent parsers) ----------------


def _scene_flags() -> _Parser:
    """``SCENE``, ``--spp``, ``--max-depth``, ``--seed``, ``--width``, ``--progress``: what every
    rendering command takes."""
    common = _Parser(add_help=False)
    common.add_argument(
        "scene",
        nargs="?",
        default=DEFAULT_SCENE,
        metavar="SCENE",
        help=f"a built-in scene ({', '.join(BUILTIN_SCENES)}; default "
        f"{DEFAULT_SCENE}) or a scene file",
    )
    common.add_argument("--spp", metavar="N", help="samples per pixel")
    common.add_argument("--max-depth", metavar="D", help="ray bounces before a path returns black")
    common.add_argument("--seed", metavar="S", default="0", help="PRNG seed, 0 <= S < 2^32 (0)")
    common.add_argument("--width", metavar="W", help="image width, keeping the aspect ratio")
    common.add_argument(
        "--progress",
        action="store_true",
        help="report progress on stderr (on by default when it is a terminal)",
    )
    return common


def _camera_flags() -> _Parser:
    """The camera's position and lens: each flag sets the scene key ``CAMERA_FLAGS`` names."""
    camera = _Parser(add_help=False)
    camera.add_argument("--lookfrom", metavar="X,Y,Z", help="camera position")
    camera.add_argument("--lookat", metavar="X,Y,Z", help="the point the camera looks at")
    camera.add_argument("--vup", metavar="X,Y,Z", help="the camera's 'up' direction")
    camera.add_argument("--vfov", metavar="DEG", help="vertical field of view, degrees")
    camera.add_argument("--defocus-angle", metavar="DEG", help="defocus cone angle, degrees")
    camera.add_argument("--focus-dist", metavar="D", help="distance to the plane of focus")
    return camera


# --- one function per command's parser -------------------------------------------------------


def _build_parser() -> tuple[_Parser, dict[str, _Parser]]:
    """The top-level parser and each command's own, by name (in the order of ``--help``)."""
    parser = _Parser(
        prog="raytrace", description="Ray Tracing in One Weekend, in JAX.", allow_abbrev=False
    )
    parser.add_argument("--version", action="version", version=f"raytrace {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    scene_flags, camera_flags = _scene_flags(), _camera_flags()
    built = [
        _add_render_parser(commands, scene_flags, camera_flags),
        _add_batch_parser(commands, scene_flags),
        _add_bench_parser(commands),
        _add_stress_parser(commands),
        _add_grade_parser(commands),
        _add_exercises_parser(commands),
        _add_kit_parser(commands),
    ]
    return parser, {p.prog.split()[-1]: p for p in built}


def _add_render_parser(commands, scene_flags, camera_flags) -> _Parser:
    render = commands.add_parser(
        "render",
        parents=[scene_flags, camera_flags],
        allow_abbrev=False,
        help="render a scene to a PNG and/or a linear .npy",
        description="Render a built-in scene or a scene file. Defaults come from the scene; "
        "flags override them. Vectors are X,Y,Z (write --lookfrom=-2,2,1 for a leading minus).",
    )
    render.add_argument(
        "--out",
        metavar="FILE.png",
        help="the gamma-corrected PNG (default: <scene name>.png, unless only "
        "--linear-out is given)",
    )
    render.add_argument(
        "--linear-out",
        metavar="FILE.npy",
        help="the linear float32 (H, W, 3) per-pixel average, row 0 the top",
    )
    render.add_argument(
        "--precision",
        default="float32",
        metavar="|".join(PRECISIONS),
        help="float type traced by the kernel (float32)",
    )
    render.set_defaults(func=_render)
    return render


def _add_grade_parser(commands) -> _Parser:
    grade = commands.add_parser(
        "grade",
        allow_abbrev=False,
        help="grade exercise notebooks: scores, hints and feedback per student, a class summary",
        description="Run each submission (a notebook, or every notebook in a folder) in its own "
        "Jupyter kernel with a time and memory limit, score every question with the same checks "
        "as the notebook's check cells, and write OUT/feedback/NAME.txt per student and "
        "OUT/summary.csv and OUT/summary.json for the class. A notebook that fails, hangs or "
        "misbehaves loses the points of what it broke and never stops the batch.",
    )
    grade.add_argument("submissions", nargs="*", metavar="SUBMISSION", help="notebooks or folders")
    grade.add_argument("--json", metavar="FILE", help="also write the class summary JSON here")
    grade.add_argument("--csv", metavar="FILE", help="also write the class summary CSV here")
    grade.add_argument("--out", metavar="DIR", default="grades", help="output folder (grades)")
    grade.add_argument(
        "--timeout", metavar="SECONDS", default="60",
        help="CPU seconds each cell and call may use (60; by the clock, 4 times that)"
    )
    grade.add_argument(
        "--memory", metavar="MB", default="3072",
        help="memory limit of each submission's processes together (3072 MB)",
    )  # fmt: skip
    grade.add_argument(
        "--submission-timeout", metavar="SECONDS", default="900",
        help="the most one submission may take, cells and checks together (900)",
    )  # fmt: skip
    grade.add_argument("--jobs", metavar="N", default="2", help="notebooks graded at once (2)")
    grade.add_argument(
        "--exercise", metavar="NAME", help="the exercise (01..07); wins over the notebooks' own"
    )
    _add_exercises_flag(grade)
    grade.add_argument(
        "--roster", metavar="FILE.csv",
        help="who handed in what: a Canvas gradebook export (its file comes back in OUT with the "
        "assignment's column filled, matched by the user ids of Canvas's submission downloads), "
        "or a CSV of 'pattern,student_id' rows",
    )  # fmt: skip
    grade.add_argument(
        "--canvas-column", metavar="'TITLE (ID)'",
        help="the Canvas gradebook's assignment column to fill (default: the one naming the exercise)",
    )  # fmt: skip
    grade.add_argument(
        "--marks", metavar="FILE.csv",
        help="the written answers' marks (OUT/marks.csv, filled in); with --resume only the "
        "reports are written again",
    )  # fmt: skip
    grade.add_argument(
        "--resume", action="store_true",
        help="keep the results already in OUT for submissions whose content has not changed",
    )  # fmt: skip
    grade.add_argument(
        "--no-sandbox", action="store_true",
        help="run submissions without a sandbox (where none is possible; see the README)",
    )  # fmt: skip
    grade.add_argument(
        "--gradescope", action="store_true",
        help="inside Gradescope's container: grade /autograder/submission (or SUBMISSION) and "
        "write results.json to /autograder/results (or --out)",
    )  # fmt: skip
    grade.set_defaults(func=_grade)
    return grade


def _add_exercises_parser(commands) -> _Parser:
    ex = commands.add_parser(
        "exercises",
        allow_abbrev=False,
        help="build the student notebooks from exercises/source (solutions removed)",
        description="Build exercises/NN-name.ipynb from each exercises/source/NN-name.py: the "
        "solutions replaced by `raise NotImplementedError()`, outputs cleared. --check only "
        "reports stale notebooks (exit status 1); --solutions DIR also writes the solved ones.",
    )
    ex.add_argument("--source", metavar="DIR", default="exercises/source",
                    help="the exercise sources, with their solutions (exercises/source)")  # fmt: skip
    ex.add_argument("--out", metavar="DIR", default="exercises",
                    help="where the student notebooks go (exercises; made if missing)")  # fmt: skip
    ex.add_argument(
        "--install-source", metavar="SPEC",
        help="what each notebook's setup cell installs raytrace from where it is missing (Colab): "
        "anything pip installs, e.g. your course's repository (git+https://...) or a wheel's URL",
    )  # fmt: skip
    ex.add_argument("--solutions", metavar="DIR", help="also write the solution notebooks here")
    ex.add_argument("--check", action="store_true", help="only check that they are up to date")
    _add_exercises_flag(ex)
    ex.set_defaults(func=_exercises)
    return ex


def _add_exercises_flag(parser) -> None:
    parser.add_argument(
        "--exercises", metavar="DIR", action="append", default=[],
        help="an instructor's exercise folder (DIR/source, DIR/checks; docs/authoring.md), "
        "besides the built-in exercises; with 'exercises', the sources and notebooks default to "
        "DIR/source and DIR",
    )  # fmt: skip


def _use_exercises(folders) -> list[str]:
    """Register the instructors' exercise folders named by --exercises; their exercises."""
    from .grading import registry

    names = []
    for folder in folders:
        try:
            names += registry.add_folder(folder)
        except registry.FolderError as err:
            raise UsageError(f"--exercises: {err}") from None
    return names


def _add_kit_parser(commands) -> _Parser:
    kit = commands.add_parser(
        "gradescope-kit",
        allow_abbrev=False,
        help="the zip a Gradescope assignment uploads: setup.sh, run_autograder, the pin, a wheel",
        description="Write KIT.zip for exercise NN: setup.sh (a Python raytrace supports, a venv, "
        "this raytrace as a wheel under the course pin), run_autograder (grades the submission "
        "with the sandbox the container allows) and the course pin. The wheel holds no exercise "
        "sources, so the image holds no solution.",
    )
    kit.add_argument("exercise", metavar="NN",
                     help="the exercise (01..07, or one of an --exercises folder)")  # fmt: skip
    kit.add_argument("--out", metavar="KIT.zip", required=True, help="the zip to write")
    kit.add_argument("--timeout", metavar="SECONDS", default="60",
                     help="CPU seconds each cell and call may use (60)")  # fmt: skip
    kit.add_argument(
        "--submission-timeout", metavar="SECONDS", default="540",
        help="the most one submission may take (540: inside Gradescope's default 600)",
    )  # fmt: skip
    _add_exercises_flag(kit)
    kit.set_defaults(func=_kit)
    return kit


def _add_bench_parser(commands) -> _Parser:
    bench = commands.add_parser(
        "bench",
        allow_abbrev=False,
        help="time against error: the renderer and its variants, measured side by side",
        description="Render lesson_camera and final_cover at 400x225 with increasing spp, with "
        "the production wavefront and its variants (per-ray vmap, float64, general kernel, "
        "batch against loop), and write DIR/time_vs_error.json, .md and .png.",
    )
    size = bench.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="fewer samples: within 5 minutes")
    size.add_argument("--smoke", action="store_true", help="tiny images: a check that it runs")
    bench.add_argument("--out", metavar="DIR", default="bench", help="output folder (bench)")
    bench.add_argument(
        "--scaling",
        action="store_true",
        help="instead: time against sphere count, 40 to about 100,000 spheres, brute force beside the "
        "clusters (DIR/scaling.json, .md, .png)",
    )
    bench.add_argument(
        "--device",
        action="store_true",
        help="instead: rays/s of the cover and the 8,100-sphere scene on the device JAX sees",
    )
    bench.set_defaults(func=_bench)
    return bench


def _add_stress_parser(commands) -> _Parser:
    stress = commands.add_parser(
        "stress",
        allow_abbrev=False,
        help="the float32 stress suite: a table of each case's measured error",
        description="Render and trace cases whose answers are known exactly (far, tiny and huge "
        "spheres, the moved scene, the radius-1000 ground, grazing rays, glass, camera extremes, "
        "float32 against float64, fuzzed scenes, gradients) and print each measured error beside "
        "its tolerance and the naive mode's. Exit status 0 if every case passes, else 1.",
    )
    stress.add_argument("--quick", action="store_true", help="smaller images, no large image")
    stress.set_defaults(func=_stress)
    return stress


def _add_batch_parser(commands, scene_flags) -> _Parser:
    batch = commands.add_parser(
        "batch",
        parents=[scene_flags],
        allow_abbrev=False,
        help="render many views of a scene in one call: PNG frames, a GIF and a contact sheet",
        description="Render a built-in scene or a scene file through many cameras in one call: "
        "an orbit around the scene's lookat, or the cameras of a JSON file (a list of objects "
        "with the scene format's camera keys lookfrom, lookat, vup, vfov, defocus_angle, "
        "focus_dist; an image size there wins over --width). Writes DIR/<scene>_000.png ..., "
        "DIR/<scene>.gif, DIR/<scene>_sheet.png and the manifest DIR/<scene>.json. A batch of "
        "more than 2^31 samples is rendered in several calls by itself.",
    )
    views = batch.add_mutually_exclusive_group()
    views.add_argument(
        "--orbit",
        metavar="N",
        help="N views circling the scene's lookat about vup, at its camera's distance and height",
    )
    views.add_argument(
        "--cameras",
        metavar="FILE",
        help="the views of a JSON list of cameras, or of JSON Lines (one camera object a line; "
        "'-' reads them from standard input)",
    )
    batch.add_argument("--out", metavar="DIR", help="the folder to write (default <scene>_frames)")
    batch.add_argument(
        "--linear",
        metavar="FORMATS",
        help="also write each frame's linear radiance: npy (float32 [H, W, 3]) and/or exr "
        "(float32 OpenEXR, the exr extra), e.g. --linear npy,exr",
    )
    batch.add_argument("--no-png", action="store_true", help="write no per-frame PNGs")
    batch.add_argument("--no-gif", action="store_true", help="write no animated GIF")
    batch.add_argument("--no-sheet", action="store_true", help="write no contact sheet")
    batch.add_argument(
        "--no-manifest",
        action="store_true",
        help="write no DIR/<scene>.json (each frame's files, camera, spp, seed and seconds)",
    )
    batch.set_defaults(func=_batch)
    return batch


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--lookfrom -2,2,1`` as ``--lookfrom=-2,2,1``: argparse takes ``-2,2,1`` for a flag.
    (A flag that takes no value then reports the value it was given.)"""
    out: list[str] = []
    for arg in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and _NEGATIVE.match(arg):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def _parse(argv: list[str]) -> argparse.Namespace | int:
    parser, commands = _build_parser()
    names = tuple(commands)
    if not argv:
        raise UsageError(f"missing command ({', '.join(names)}); see raytrace --help")
    first = argv[0]
    if first not in commands and not first.startswith("-"):
        raise UsageError(f"{first}: unknown command{_near(first, names)}")
    flag = first.split("=", 1)[0]
    owners = [name for name, sub in commands.items() if flag in sub.flags]
    if owners and flag not in parser.flags:
        raise UsageError(f"{flag}: flags go after the command (raytrace {owners[0]} {flag} ...)")
    try:
        args, extras = parser.parse_known_args(_join_negative_values(argv))
    except SystemExit as done:  # --help, --version
        return done.code or 0
    if extras:
        word = extras[0]
        if not word.startswith("-"):
            raise UsageError(f"unexpected argument {word!r}")
        known = commands[args.command].flags if args.command else parser.flags
        flag = word.split("=", 1)[0]
        raise UsageError(f"{flag}: unknown flag{_near(flag, known)}")
    if args.command is None:
        raise UsageError(f"missing command ({', '.join(names)}); see raytrace --help")
    return args


# --- flag values ------------------------------------------------------------------------------


def _flag_float(flag: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"{flag}: expected a number, got {text!r}") from None


def _flag_count(flag: str, text: str, minimum: int = 1) -> int:
    """The rule "a whole number >= minimum" for a flag (``3``, ``3.0`` and ``3e0`` are 3)."""
    n = _flag_whole(flag, text)
    if isinstance(n, float) and n.is_integer():
        n = int(n)
    try:
        return whole_at_least(flag, n, minimum)  # the library's one rule
    except ValueError:
        raise UsageError(f"{flag}: expected a whole number >= {minimum}, got {text!r}") from None


def _flag_whole(flag: str, text: str) -> int | float:
    """An int, or a float for the scene's checks to reject (``2.5``) or accept (``1e3``)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"{flag}: expected a whole number, got {text!r}") from None


def _vector(flag: str, text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(x) for x in values):
        raise UsageError(f"{flag}: expected 3 finite numbers X,Y,Z, got {text!r}")
    return values


def _seed(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if not 0 <= seed < 2**32:  # jax.random.key keeps 32 bits: larger seeds would collide
        raise UsageError(f"--seed: expected a whole number in [0, 2^32), got {text!r}")
    return seed


def _camera_changes(args: argparse.Namespace) -> dict[str, tuple[str, object]]:
    """``{scene key: (flag, value)}`` for every camera flag given."""
    changes = {}
    for flag, key in CAMERA_FLAGS.items():
        text = getattr(args, flag[2:].replace("-", "_"), None)  # batch has fewer flags
        if text is None:
            continue
        if flag in VECTOR_FLAGS:
            value = _vector(flag, text)
        elif flag in INT_FLAGS:
            value = _flag_whole(flag, text)
        else:
            value = _flag_float(flag, text)
        changes[key] = (flag, value)
    return changes


def _apply(scene: Scene, changes: dict[str, tuple[str, object]]) -> Scene:
    """``scene.with_camera`` with the given changes; its errors say which flag is at fault."""
    try:
        return scene.with_camera(**{key: value for key, (_, value) in changes.items()})
    except SceneError as err:
        message = str(err)
        match = re.match(r"camera\.(\w+): (.*)", message)
        if match and match.group(1) in changes:
            raise UsageError(f"{changes[match.group(1)][0]}: {match.group(2)}") from None
        # A relation (lookat == lookfrom, vup parallel to the view) broken by the flags given.
        culprits = [flag for flag, _ in changes.values() if flag in VECTOR_FLAGS]
        raise UsageError(f"{'/'.join(culprits)}: {message}" if culprits else message) from None


def _load(name: str) -> tuple[Scene, str]:
    """The scene and its name: a built-in one, or a file (its stem names it)."""
    path = Path(name)
    separators = [os.sep, os.altsep] if os.altsep else [os.sep]
    if any(s in name for s in separators) or name.endswith(".json") or path.is_file():
        try:
            return load_scene(path), path.stem
        except SceneError as err:
            message = str(err)
            if not message.startswith(str(path)):
                message = f"{path}: {message}"  # which file the key is in
            raise UsageError(message) from None
    try:
        return builtin_scene(name), name
    except SceneError as err:
        raise UsageError(str(err)) from None


def _check_output(flag: str, path: Path) -> None:
    folder = path.parent
    if not folder.is_dir():
        raise UsageError(f"{flag}: folder {str(folder)!r} does not exist (for {str(path)!r})")
    if path.is_dir():
        raise UsageError(f"{flag}: {str(path)!r} is a folder")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"{flag}: cannot write in folder {str(folder)!r}")


# --- the command ------------------------------------------------------------------------------


def _peak_memory() -> str:
    """``peak memory N MiB`` of this process (where the platform reports it)."""
    try:
        import resource
    except ImportError:  # Windows
        return "peak memory not measured"
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return f"peak memory {rss / (2**20 if sys.platform == 'darwin' else 1024):.0f} MiB"


def _render(args: argparse.Namespace) -> int:
    scene, name = _load(args.scene)
    scene = _apply(scene, _camera_changes(args))
    seed = _seed(args.seed)
    if args.precision not in PRECISIONS:
        raise UsageError(
            f"--precision: must be {' or '.join(PRECISIONS)}, got "
            f"{args.precision!r}{_near(args.precision, PRECISIONS)}"
        )
    outputs = []  # (flag, path, writer)
    if args.out is not None or args.linear_out is None:
        outputs.append(("--out", Path(f"{name}.png" if args.out is None else args.out), save_png))
    if args.linear_out is not None:
        outputs.append(("--linear-out", Path(args.linear_out), save_linear))
    for flag, path, _ in outputs:
        _check_output(flag, path)
    if len(outputs) == 2 and outputs[0][1].resolve() == outputs[1][1].resolve():
        raise UsageError("--linear-out: same file as --out")

    camera = scene.camera
    progress = TerminalLine(sys.stderr) if args.progress or sys.stderr.isatty() else None
    try:
        image, stats = render_with_stats(
            None,
            scene,
            jax.random.key(seed),
            camera.samples_per_pixel,
            camera.max_depth,
            precision=args.precision,
            progress=progress,
        )
    except ValueError as err:  # a render the library refuses (e.g. over 2^31 samples)
        raise UsageError(str(err)) from None
    except KeyboardInterrupt:
        if progress is not None and progress.in_place and progress.width:
            sys.stderr.write("\n")  # end the progress line the message would overwrite
        raise

    written: list[Path] = []
    try:
        for flag, path, save in outputs:
            save(image, path)
            written.append(path)
    except (OSError, ValueError) as err:
        _remove(written)
        print(f"raytrace: error: cannot write {str(path)!r}: {err}", file=sys.stderr)
        return 1
    except BaseException:  # interrupted between two files: leave neither
        _remove(written)
        raise
    print(
        f"wrote {' and '.join(str(p) for p in written)} ({camera.image_width}x"
        f"{camera.image_height}, {camera.samples_per_pixel} spp; render {stats.seconds:.2f} s, "
        f"{per_second(stats.rays_per_second, 'rays')}; compile {stats.compile_seconds:.2f} s; "
        f"{_peak_memory()})"
    )
    return 0


def _remove(paths: list[Path]) -> None:
    for path in paths:
        try:
            path.unlink()
        except OSError:
            pass


def _batch(args: argparse.Namespace) -> int:
    scene, name = _load(args.scene)
    scene = _apply(scene, _camera_changes(args))
    seed = _seed(args.seed)
    if args.orbit is not None:
        n = _flag_count("--orbit", args.orbit)
        try:
            settings = orbit_settings(scene.camera, n)
        except ValueError as err:
            raise UsageError(f"--orbit: {err}") from None
    elif args.cameras is not None:
        try:
            settings = camera_settings_from_json(args.cameras, scene.camera)
        except SceneError as err:
            raise UsageError(f"--cameras: {err}") from None
    else:
        raise UsageError("--orbit/--cameras: give one of them (--orbit N or --cameras FILE.json)")
    try:
        linear = () if args.linear is None else linear_formats(args.linear)
    except ValueError as err:
        raise UsageError(f"--linear: {err}") from None
    if args.no_png and args.no_gif and args.no_sheet and args.no_manifest and not linear:
        raise UsageError("--no-png/--no-gif/--no-sheet/--no-manifest: nothing left to write")
    out = Path(f"{name}_frames" if args.out is None else args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} exists and is not a folder")
    folder = out if out.is_dir() else out.parent
    if not folder.is_dir():
        raise UsageError(f"--out: folder {str(folder)!r} does not exist (for {str(out)!r})")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"--out: cannot write in folder {str(folder)!r}")

    camera = scene.camera
    progress = TerminalLine(sys.stderr) if args.progress or sys.stderr.isatty() else None
    try:  # more than 2^31 samples: render_batch splits the work into calls by itself
        cameras = stack_cameras([camera_from_settings(s) for s in settings])
        images, stats = render_batch(
            cameras, scene, jax.random.key(seed), camera.samples_per_pixel, camera.max_depth,
            progress=progress, with_stats=True,
        )  # fmt: skip
        seconds = stats.frame_seconds
    except ValueError as err:  # a render the library refuses
        raise UsageError(str(err)) from None
    except KeyboardInterrupt:
        if progress is not None and progress.in_place and progress.width:
            sys.stderr.write("\n")
        raise

    manifest = None
    if not args.no_manifest:
        manifest = make_manifest(
            name, settings, seed, seconds, camera.samples_per_pixel, camera.max_depth
        )
    created = not out.exists()  # the folder is made only now, and taken back on failure
    try:
        out.mkdir(exist_ok=True)
        frames = write_frames(  # all files or none
            images, out, name, png=not args.no_png, gif=not args.no_gif,
            sheet=not args.no_sheet, linear=linear, manifest=manifest,
        )  # fmt: skip
    except BaseException as err:
        if created:
            try:
                out.rmdir()
            except OSError:
                pass
        if not isinstance(err, (OSError, ValueError)):
            raise
        print(f"raytrace: error: cannot write in {str(out)!r}: {err}", file=sys.stderr)
        return 1
    parts = []
    for kind, paths in (("frame", frames.frames), ("linear file", frames.linear)):
        if paths:
            count = f"{len(paths)} {kind}" + ("" if len(paths) == 1 else "s")
            parts.append(f"{count} {paths[0]}" + ("" if len(paths) == 1 else f" ... {paths[-1]}"))
    parts += [str(p) for p in (frames.gif, frames.sheet, frames.manifest) if p is not None]
    wrote = ", ".join(parts[:-1]) + (" and " if len(parts) > 1 else "") + parts[-1]
    print(
        f"wrote {wrote} ({settings[0].image_width}x{settings[0].image_height}, "
        f"{camera.samples_per_pixel} spp; render {stats.seconds:.2f} s, "
        f"{per_second(stats.rays_per_second, 'rays')}; compile {stats.compile_seconds:.2f} s; "
        f"{_peak_memory()})"
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    from . import bench

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} is not a folder")
    if not out.parent.is_dir():
        raise UsageError(f"--out: folder {str(out.parent)!r} does not exist")
    if args.scaling and args.device:
        raise UsageError("--scaling and --device: choose one")
    if args.device or args.scaling:
        from . import bench_scaling as scaling

        if args.device:
            sys.stdout.write(scaling.device_report(width=48 if args.smoke else 400))
            return 0
        config = scaling.SMOKE if args.smoke else scaling.QUICK if args.quick else scaling.FULL
        result = scaling.run(config)
        paths = scaling.write(result, out)
        sys.stdout.write(scaling.markdown(result))
        print(f"wrote {', '.join(str(p) for p in paths)}")
        return 0
    config = bench.SMOKE if args.smoke else bench.QUICK if args.quick else bench.FULL
    result = bench.run(config)
    paths = bench.write(result, out)
    sys.stdout.write(bench.markdown(result))
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def _stress(args: argparse.Namespace) -> int:
    from . import stress

    def progress(name: str, seconds: float) -> None:
        print(f"stress: {name} ({seconds:.1f} s)", file=sys.stderr, flush=True)

    results = stress.run_cases(quick=args.quick, progress=progress)
    print(stress.format_table(results))
    return 0 if all(r.passed for r in results) else 1


def _grade(args: argparse.Namespace) -> int:
    import importlib.util

    missing = [
        m for m in ("nbformat", "nbclient", "ipykernel") if importlib.util.find_spec(m) is None
    ]
    if missing:
        raise UsageError(
            f"grading needs {', '.join(missing)}: run 'sh bootstrap.sh test' "
            "or pip install 'raytrace[grade]'"
        )
    from .grading import batch, grader, registry, reports, sandbox, submissions

    timeout = _flag_float("--timeout", args.timeout)
    if not timeout > 0:
        raise UsageError(f"--timeout: expected a number of seconds > 0, got {args.timeout!r}")
    budget = _flag_float("--submission-timeout", args.submission_timeout)
    if not budget >= timeout:
        raise UsageError(f"--submission-timeout: expected at least --timeout, got {budget!r}")
    memory = _flag_count("--memory", args.memory, minimum=256)
    jobs = _flag_count("--jobs", args.jobs)
    _use_exercises(args.exercises)
    exercise = None
    if args.exercise:
        try:
            exercise = registry.exercise(args.exercise)[0].exercise
        except KeyError as err:
            raise UsageError(f"--exercise: {err.args[0]}") from None
    options = grader.Options(
        exercise=exercise, timeout=timeout, submission_seconds=budget,
        limits=sandbox.Limits(memory_mb=int(memory)),
    )  # fmt: skip
    if args.no_sandbox:
        options.sandbox = None
    else:
        kind, why = sandbox.available()
        if kind is None:
            raise UsageError(f"no sandbox for the submissions: {why}; --no-sandbox grades without")
        options.sandbox = kind
    if args.gradescope:  # one submission, in Gradescope's container
        source = Path(args.submissions[0]) if args.submissions else Path("/autograder/submission")
        out = Path(args.out if args.out != "grades" else "/autograder/results")
        sub = batch.grade_gradescope(source, out / "results.json", options)
        print(reports.feedback_text(sub))
        return 1 if sub.status == "error" else 0  # Gradescope then reports its own failure
    if not args.submissions:
        raise UsageError("give the notebooks or folders to grade")
    for name in args.submissions:
        if not Path(name).exists() and not Path(name).is_symlink():
            raise UsageError(f"{name!r}: no such notebook or folder")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} is not a folder")
    for flag, value in (("--json", args.json), ("--csv", args.csv)):
        if value:
            _check_output(flag, Path(value))
    from .grading import canvas, marks

    roster = Path(args.roster) if args.roster else None
    if roster is not None:
        try:
            if canvas.is_gradebook(roster):
                book = canvas.read(roster)
                if exercise is not None:
                    book.column_for(exercise, args.canvas_column)
            else:
                submissions.read_roster(roster)
        except (OSError, submissions.RosterError, canvas.CanvasError) as err:
            raise UsageError(f"--roster: {err}") from None
    elif args.canvas_column:
        raise UsageError("--canvas-column needs --roster with a Canvas gradebook export")
    marks_file = Path(args.marks) if args.marks else None
    if marks_file is not None:
        try:
            marks.read(marks_file)
        except marks.MarksError as err:
            raise UsageError(f"--marks: {err}") from None
    if not submissions.find(args.submissions):
        raise UsageError(f"no notebooks (*.ipynb) in {', '.join(args.submissions)}")

    def progress(done: int, total: int, sub) -> None:
        score = f"{sub.score}/{sub.max_score}" if sub.status == "graded" else sub.status
        print(f"grade: [{done}/{total}] {sub.name} {score} ({sub.seconds:.1f} s)",
              file=sys.stderr, flush=True)  # fmt: skip

    subs, written = batch.grade_folder(
        args.submissions, out, options, jobs=int(jobs), roster=roster, resume=args.resume,
        json_path=Path(args.json) if args.json else None,
        csv_path=Path(args.csv) if args.csv else None, progress=progress,
        marks_file=marks_file, canvas_column=args.canvas_column,
    )  # fmt: skip
    print(reports.class_table(subs))
    for warning in written["warnings"]:
        print(f"raytrace: warning: --marks: {warning}", file=sys.stderr)
    files = [f"{written['feedback']}/", str(written["csv"]), str(written["json"])]
    files += [str(written[k]) for k in ("marks", "canvas") if k in written and written[k].exists()]
    print(f"graded {len(subs)} in {written['seconds']:.1f} s; wrote {', '.join(files)}")
    return 1 if any(s.status == "error" for s in subs) else 0


def _exercises(args: argparse.Namespace) -> int:
    from .grading import notebooks, registry

    if args.exercises:  # an instructor's folder: its sources and notebooks by default
        if args.source == "exercises/source":
            args.source = str(Path(args.exercises[0]) / "source")
        if args.out == "exercises":
            args.out = args.exercises[0]
    names = _use_exercises(args.exercises)
    source, out, install = Path(args.source), Path(args.out), args.install_source
    if not source.is_dir() or not any(source.glob("*.py")):
        raise UsageError(
            f"--source: no exercise sources (*.py) in {str(source)!r}: an installed raytrace "
            "carries none (they hold the solutions); pass --source DIR, your course's "
            "exercises/source"
        )
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} is not a folder")
    unknown = [p.stem for p in sorted(source.glob("*.py"))
               if args.exercises and p.stem not in registry.EXERCISES]  # fmt: skip
    if unknown:
        raise UsageError(f"--exercises: no checks module registers {', '.join(unknown)} "
                         f"(registered: {', '.join(names)})")  # fmt: skip
    try:
        built = notebooks.build(source, out, install=install)
        stale = notebooks.stale(source, out, install=install)
        if args.check:
            for path in stale:
                print(f"stale: {path} (run: raytrace exercises)")
            return 1 if stale else 0
        out.mkdir(parents=True, exist_ok=True)
        for path, text in built.items():
            if path in stale:
                write_atomic(path, text.encode())
                print(f"wrote {path}")
        if args.solutions:
            folder = Path(args.solutions)
            folder.mkdir(parents=True, exist_ok=True)
            for path, text in notebooks.build(source, folder, solution=True, install=install).items():
                write_atomic(path, text.encode())
                print(f"wrote {path}")
    except notebooks.SourceError as err:
        raise UsageError(str(err)) from None
    where = f", installing raytrace from {install}" if install else ""
    print(f"{len(built)} student notebooks up to date in {out}{where}")
    return 0


def _kit(args: argparse.Namespace) -> int:
    from .grading import kit, registry

    _use_exercises(args.exercises)
    try:
        exercise = registry.exercise(args.exercise)[0].exercise
    except KeyError as err:
        raise UsageError(f"exercise: {err.args[0]}") from None
    timeout = _flag_float("--timeout", args.timeout)
    budget = _flag_float("--submission-timeout", args.submission_timeout)
    if not timeout > 0 or not budget >= timeout:
        raise UsageError("--submission-timeout: expected at least --timeout, and --timeout > 0")
    out = Path(args.out)
    if out.suffix != ".zip":
        raise UsageError(f"--out: expected a .zip file, got {args.out!r}")
    if not out.parent.is_dir():
        raise UsageError(f"--out: folder {str(out.parent)!r} does not exist")
    kit.build(exercise, out, timeout=timeout, budget=budget)
    print(f"wrote {out}: upload it as the autograder of {exercise} (setup.sh, run_autograder, "
          "course.txt and the raytrace wheel at its top)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = _parse(argv)
        if isinstance(args, int):
            return args
        use_all_cpu_cores()  # one wavefront per core; before anything starts JAX
        enable_compilation_cache()  # a second run of the same shapes compiles nothing
        return args.func(args)
    except UsageError as err:
        print(f"raytrace: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("raytrace: interrupted; nothing written", file=sys.stderr)
        return 130


__all__ = ["main"]
