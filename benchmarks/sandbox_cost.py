"""What the sandbox costs one submission: the same notebook graded with and without it, alternating.

    .venv/bin/python benchmarks/sandbox_cost.py [--rounds 3] [--exercise 01-camera-basis]

Prints the seconds of each grade and the mean difference (sandbox minus none), and the cost of
starting the sandbox alone (``bwrap ... true`` against ``true``).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from raytrace.grading import grader, notebooks, sandbox, submissions

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--exercise", default="01-camera-basis")
    args = parser.parse_args()
    kind, why = sandbox.available()
    if kind is None:
        print(f"no sandbox here: {why}")
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        built = notebooks.build(ROOT / "exercises" / "source", Path(tmp), solution=True)
        path = Path(tmp) / f"{args.exercise}.ipynb"
        path.write_text(built[path], encoding="utf-8")
        entry = submissions.Entry(path, path.name)
        times: dict[str, list[float]] = {kind: [], "none": []}
        for _ in range(args.rounds):
            for label in (kind, "none"):
                options = grader.Options(sandbox=None if label == "none" else kind)
                t0 = time.perf_counter()
                sub = grader.grade_one(entry, "s", options)
                times[label].append(time.perf_counter() - t0)
                assert sub.score == sub.max_score, sub.notes
        starts = {}
        for label, cmd in (("none", ["true"]), (kind, sandbox.command(["true"], path, kind))):
            t0 = time.perf_counter()
            for _ in range(20):
                subprocess.run(cmd, check=True, capture_output=True)
            starts[label] = (time.perf_counter() - t0) / 20
    for label, values in times.items():
        print(f"{label:>8}: " + "  ".join(f"{v:.1f}" for v in values) + " s")
    cost = statistics.mean(times[kind]) - statistics.mean(times["none"])
    print(f"sandbox cost per submission: {cost:+.2f} s (mean of {args.rounds})")
    print(f"starting the sandbox alone: {1000 * (starts[kind] - starts['none']):.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
