"""The report ``raytrace stress`` prints: a row per measured error, then how many passed."""

from __future__ import annotations

import math
from collections.abc import Sequence

from .measure import Result


def _cell(x) -> str:
    if x is None:
        return "-"
    x = float(x)
    if math.isfinite(x) and x == int(x) and abs(x) < 1e7:
        return str(int(x))
    return f"{x:.3g}"


def format_table(results: Sequence[Result]) -> str:
    """The report: a row per measured error (float32, its tolerance, the naive mode's value),
    then how many passed."""
    header = ("group", "case", "measure", "float32", "tol", "naive", "")
    rows = [header] + [
        (
            r.group,
            r.case,
            r.measure,
            _cell(r.error),
            _cell(r.tolerance),
            _cell(r.naive),
            "ok" if r.passed else "FAIL",
        )
        for r in results
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]

    def line(row):
        cells = [
            c.rjust(w) if i in (3, 4, 5) else c.ljust(w)
            for i, (c, w) in enumerate(zip(row, widths))
        ]
        return "  ".join(cells).rstrip()

    failed = sum(not r.passed for r in results)
    summary = f"{len(results) - failed} of {len(results)} passed"
    if failed:
        summary += f"; {failed} FAILED"
    lines = [line(rows[0]), "  ".join("-" * w for w in widths)]
    return "\n".join(lines + [line(r) for r in rows[1:]] + [summary])
