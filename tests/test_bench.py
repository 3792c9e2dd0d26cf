"""The benchmark's smoke run: every variant measured, the files written, the figures sane."""

import json

import pytest

from raytrace import bench

# One worker runs this file: its tests share the one smoke run of the module fixture.
pytestmark = pytest.mark.xdist_group("bench-smoke")

ROW_KEYS = {
    "scene",
    "variant",
    "spp",
    "render_seconds",
    "compile_seconds",
    "rays",
    "rays_per_second",
    "rmse",
}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    import os

    old = os.environ.get("RAYTRACE_CACHE_DIR")
    os.environ["RAYTRACE_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache") / "jax")
    try:
        yield bench.run(bench.SMOKE)
    finally:
        if old is None:
            del os.environ["RAYTRACE_CACHE_DIR"]
        else:
            os.environ["RAYTRACE_CACHE_DIR"] = old


def test_every_variant_is_measured(result):
    variants = {r["variant"] for r in result["rows"]}
    assert variants == {
        "wavefront",
        "per-ray",
        "float64",
        "specialised",
        "general",
        "batch",
        "loop",
    }
    for r in result["rows"]:
        assert ROW_KEYS <= r.keys()
        assert r["render_seconds"] > 0 and r["rays"] > 0


def test_error_falls_with_samples(result):
    for scene in bench.SMOKE.scenes:
        rows = sorted(
            (r for r in result["rows"] if r["scene"] == scene and r["variant"] == "wavefront"),
            key=lambda r: r["spp"],
        )
        assert rows[-1]["rmse"] < rows[0]["rmse"]
        # Same samples, so the teaching renderer's error equals the wavefront's at equal spp.
        per_ray = [r for r in result["rows"] if r["scene"] == scene and r["variant"] == "per-ray"]
        same = {r["spp"]: r["rmse"] for r in rows}
        for r in per_ray:
            assert r["rmse"] == pytest.approx(same[r["spp"]], rel=1e-3, abs=1e-4)


def test_ratios_and_references_are_reported(result):
    assert any("per-ray" in k for k in result["ratios"])
    assert any("loop / batch" in k for k in result["ratios"])
    for ref in result["references"].values():
        assert 0 < ref["rmse"] < 0.2


def test_files_are_written(result, tmp_path):
    paths = bench.write(result, tmp_path / "out")
    assert [p.name for p in paths] == [
        "time_vs_error.json",
        "time_vs_error.md",
        "time_vs_error.png",
    ]
    data = json.loads(paths[0].read_text())
    assert len(data["rows"]) == len(result["rows"])
    assert "| scene | variant |" in paths[1].read_text()
    assert paths[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]


def test_cli_bench_smoke_writes_the_table_and_files(result, tmp_path, capsys, monkeypatch):
    """The command's wiring: the smoke configuration measured (the module's run above stands in
    for measuring it again), its table printed, its files written."""
    from raytrace.cli import main

    asked = []
    monkeypatch.setattr(bench, "run", lambda config: asked.append(config) or result)
    assert main(["bench", "--smoke", "--out", str(tmp_path / "out")]) == 0
    assert asked == [bench.SMOKE]
    out = capsys.readouterr().out
    assert "| scene | variant |" in out and "time_vs_error.png" in out
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "time_vs_error.json",
        "time_vs_error.md",
        "time_vs_error.png",
    ]


def test_cli_bench_rejects_a_file_as_out(tmp_path, capsys):
    from raytrace.cli import main

    (tmp_path / "f").write_text("x")
    assert main(["bench", "--smoke", "--out", str(tmp_path / "f")]) == 2
    assert capsys.readouterr().err.startswith("raytrace: error: --out:")
