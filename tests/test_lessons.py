"""Every ```python block of every lesson runs against the library.

The blocks of one lesson run in order, in one namespace, as a reader would paste them; any
exception fails that lesson. Lessons keep their code fast (tiny images, few samples).
"""

import re
from pathlib import Path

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
