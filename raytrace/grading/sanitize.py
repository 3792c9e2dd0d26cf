"""What a student wrote, made harmless to whoever reads a report of it.

A file name, an exception's message, a written answer: all of it ends up in the instructor's
terminal, a feedback file, a spreadsheet or Gradescope's page. Before any of it is written:

* escape sequences (ANSI/VT: CSI, OSC, ...), C0 and C1 control characters, and the Unicode
  characters that reorder or hide text (bidirectional overrides, zero-width joiners) are
  removed; a one-line field also loses its line breaks and tabs (a written answer keeps its
  line breaks, and a report indents them);
* a spreadsheet cell that would start with ``=``, ``+``, ``-``, ``@``, a tab or a carriage
  return gets a leading ``'`` (OWASP's rule against CSV injection), so it stays text.

Gradescope is told the output is plain text, so no HTML a student wrote is rendered.
"""

from __future__ import annotations

import re
from typing import Any

_ESCAPES = re.compile(
    r"\x1b\[[0-?]*[ -/]*[@-~]"  # CSI ... final byte
    r"|\x1b\][^\x07\x1b]*(?:\x07|\x1b\\)?"  # OSC ... BEL or ST
    r"|\x1b[PX^_][^\x1b]*(?:\x1b\\)?"  # DCS, SOS, PM, APC ... ST
    r"|\x1b[@-Z\\-_]?"  # any other escape (and a lone ESC)
    r"|\x9b[0-?]*[ -/]*[@-~]"  # the 8-bit CSI
)
_INVISIBLE = "\u061c\u200b\u200c\u200d\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2060\u2066\u2067\u2068\u2069\ufeff"
_CONTROL = re.compile(f"[\x00-\x08\x0b-\x1f\x7f-\x9f{_INVISIBLE}]")
_BREAKS = re.compile("[\t\n\r\u2028\u2029\x85]")
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def clean_text(text: Any, *, lines: bool = False) -> str:
    """``text`` with escape sequences and control characters removed; ``lines=True`` keeps line
    breaks (as ``\\n``), otherwise every break and tab becomes a space."""
    text = _ESCAPES.sub("", str(text))
    text = text.replace("\r\n", "\n")
    if lines:
        text = re.sub("[\r\u2028\u2029\x85]", "\n", text).replace("\t", "    ")
    else:
        text = _BREAKS.sub(" ", text)
    return _CONTROL.sub("", text)


def cleaned(value: Any, *, lines_in: tuple[str, ...] = ()) -> Any:
    """``value`` (plain data: dicts, lists, strings, numbers) with every string cleaned; the
    strings under a dict key in ``lines_in`` keep their line breaks."""
    if isinstance(value, str):
        return clean_text(value)
    if isinstance(value, list):
        return [cleaned(v, lines_in=lines_in) for v in value]
    if isinstance(value, dict):
        out = {}
        for key, v in value.items():
            if key in lines_in and isinstance(v, dict):
                out[clean_text(key)] = {clean_text(k): clean_text(t, lines=True) for k, t in v.items()}
            else:
                out[clean_text(key)] = cleaned(v, lines_in=lines_in)
        return out
    return value


def spreadsheet_cell(value: Any) -> Any:
    """A CSV cell a spreadsheet keeps as text: numbers as they are, a string cleaned and, when it
    would start a formula, behind a ``'``."""
    if not isinstance(value, str):
        return value
    text = clean_text(value)
    if text.lstrip().startswith(FORMULA_STARTS):
        return "'" + text
    return text
