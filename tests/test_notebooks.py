"""The notebooks in real Jupyter kernels (nbclient): solution notebooks run top to bottom with
their pictures and every check cell shows full marks; student notebooks run without an error and
score zero. (The batch grader on a class of notebooks: ``test_class_grading.py``.)
"""

from __future__ import annotations

import pytest
from notebook_runs import ROOT, TOTAL, check_cell_scores, errors, execute, printed

from raytrace.grading import registry


@pytest.mark.parametrize("exercise", list(registry.EXERCISES))
def test_solution_notebook_runs_with_pictures_and_full_marks(exercise, solutions, tmp_path):
    nb = execute(solutions[exercise], tmp_path)
    assert not errors(nb)
    scores = check_cell_scores(nb)
    assert set(scores) == {q.name for q in registry.exercise(exercise)}
    assert all(got == best for got, best in scores.values()), scores
    total, best = map(int, TOTAL.search(printed(nb)).groups())
    assert total == best == sum(q.max_points for q in registry.exercise(exercise))
    pictures = [
        out for cell in nb.cells if cell.cell_type == "code" for out in cell.outputs
        if "image/png" in out.get("data", {})
    ]  # fmt: skip
    assert pictures, "the student's picture beside the reference is missing"


# Three blank notebooks in the suite (the others in .ci/slow): every solution notebook runs above.
BLANK_IN_THE_SUITE = ("01-camera-basis", "04-get-ray", "07-fit-the-camera")


@pytest.mark.parametrize("exercise", [
    e if e in BLANK_IN_THE_SUITE else pytest.param(e, marks=pytest.mark.slow)
    for e in registry.EXERCISES
])  # fmt: skip
def test_student_notebook_runs_and_scores_zero(exercise, tmp_path):
    nb = execute(ROOT / "exercises" / f"{exercise}.ipynb", tmp_path)
    assert not errors(nb)
    assert all(got == 0 for got, _ in check_cell_scores(nb).values())
    assert TOTAL.search(printed(nb)).group(1) == "0"
    assert "not written yet" in printed(nb)
