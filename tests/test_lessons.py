"""Every ```python block of every lesson runs against the library, and every figure it shows exists.

The blocks of one lesson run in order, in one namespace, as a reader would paste them; any
exception fails that lesson. Lessons keep their code fast (tiny images, few samples). The figure
scripts' diagrams (no rendering, a second each) are drawn into a temporary folder.
"""

import importlib
import re
from pathlib import Path

import matplotlib.image
import pytest

LESSONS = sorted((Path(__file__).resolve().parents[1] / "lessons").glob("*.md"))
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(text: str) -> list[str]:
    """The bodies of the ```python fences in ``text``, in order."""
    return FENCE.findall(text)


def test_python_blocks_are_found_and_others_are_not():
    text = "intro\n```python\nx = 1\n```\n```sh\nls\n```\n```python\ny = x + 1\n```\n"
    assert python_blocks(text) == ["x = 1\n", "y = x + 1\n"]


def test_there_are_lessons_with_code():
    assert LESSONS, "no lessons/*.md found"
    assert any(python_blocks(path.read_text(encoding="utf-8")) for path in LESSONS)


@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_lesson_code_runs(path, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # a lesson that writes a file writes it here
    namespace = {"__name__": f"lesson_{path.stem.replace('-', '_')}"}
    for number, block in enumerate(python_blocks(path.read_text(encoding="utf-8")), start=1):
        code = compile(block, f"{path.name}, python block {number}", "exec")
        exec(code, namespace)  # noqa: S102 - running the lesson's own code is the point


# --- the figures --------------------------------------------------------------------------------

LESSON_DIR = Path(__file__).resolve().parents[1] / "lessons"
FIGURE_LINK = re.compile(r"!\[[^\]]*\]\((figures/[^)\s]+)\)")
FIGURE_SCRIPTS = ("make_camera_figures", "make_lesson_figures")


def figure_script(name: str, monkeypatch):
    """A figure script imported as a module (they import each other as siblings)."""
    monkeypatch.syspath_prepend(str(LESSON_DIR))
    return importlib.import_module(name)


def test_figure_links_are_found():
    text = "a ![one](figures/a.png) b ![two, with (brackets)](figures/b-c.png)\n![x](other.png)"
    assert FIGURE_LINK.findall(text) == ["figures/a.png", "figures/b-c.png"]


@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_every_figure_a_lesson_shows_exists(path):
    for link in FIGURE_LINK.findall(path.read_text(encoding="utf-8")):
        assert (LESSON_DIR / link).is_file(), f"{path.name} shows {link}, which does not exist"


@pytest.mark.parametrize("script", FIGURE_SCRIPTS)
def test_the_diagrams_are_drawn_and_shown_in_a_lesson(script, monkeypatch, tmp_path):
    """Each diagram function writes its PNG (into a folder we give it) and some lesson shows it."""
    module = figure_script(script, monkeypatch)
    shown = {link for p in LESSONS for link in FIGURE_LINK.findall(p.read_text(encoding="utf-8"))}
    assert module.DIAGRAMS, f"{script} has no diagrams"
    for draw in module.DIAGRAMS:
        path = draw(tmp_path)
        assert path.parent == tmp_path and path.is_file(), draw.__name__
        with path.open("rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
        image = matplotlib.image.imread(path)
        assert min(image.shape[:2]) > 100, f"{path.name} is only {image.shape[1]}x{image.shape[0]}"
        assert image[..., :3].std() > 0.05, f"{path.name} is blank"
        assert f"figures/{path.name}" in shown, f"no lesson shows {path.name}"
        assert not list(tmp_path.glob(".*")), "a temporary file was left behind"


def test_the_figure_scripts_refuse_unknown_arguments(monkeypatch, capsys):
    for script in FIGURE_SCRIPTS:
        assert figure_script(script, monkeypatch).main(["--everything"]) == 2
        assert "usage" in capsys.readouterr().err
