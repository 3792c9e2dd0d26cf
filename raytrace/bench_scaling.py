"""The sphere-count axis of the benchmark: what a ray costs as the scene grows.

The book's final scene drawn on wider grids (``scenes_gen``: 40, 487, 1,940, 8,100 and about
100,000 spheres, the book's camera), rendered with the clusters (``accel``) and with brute force
(up to ``BRUTE_LIMIT`` spheres: beyond, it would take hours), side by side in one run: render
seconds, ray segments per second, the seconds ``world.prepare`` takes and the part of them the
clusters' build takes, and how the rays/s at each larger scene compare with the book's own 487
spheres. Brute force falls in proportion to the sphere count; the clusters should not.

``device_report`` is ``raytrace bench --device``: the book's cover and the 8,100-sphere scene
on whatever accelerator JAX sees, with the lane count it uses there.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

from . import accel
from .files import save_figure, write_atomic
from .scenes_gen import SCALING_GRIDS, wide_cover_scene
from .wavefront import default_lanes, trace_prepared
from .world import prepare


@dataclasses.dataclass(frozen=True)
class ScalingConfig:
    """What the sphere-count axis measures: grid half-widths, image width, spp and depth."""

    grids: tuple[int, ...] = SCALING_GRIDS
    width: int = 400
    spp: int = 4
    max_depth: int = 50
    repeats: int = 2


BRUTE_LIMIT = 10_000
"""Brute force is measured up to this many spheres (at 100,000 it traces 0.01 M rays/s)."""

FULL = ScalingConfig()
QUICK = ScalingConfig(width=200, spp=2, repeats=1)
SMOKE = ScalingConfig(grids=SCALING_GRIDS[:2], width=24, spp=1, max_depth=4, repeats=1)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _best(camera, world, spp, depth, repeats, lanes=None):
    """``(seconds, segments, compile_seconds)``: the fastest of ``repeats`` renders after one
    that compiles."""
    camera = jax.tree.map(lambda x: x[None], camera)  # a batch of one

    def run(seed, spp):
        return trace_prepared(camera, world, jax.random.key(seed)[None], spp, depth, lanes=lanes)

    _, first = run(0, 1)
    best = None
    for r in range(repeats):
        _, stats = run(r + 1, spp)
        if best is None or stats.seconds < best.seconds:
            best = stats
    return best.seconds, best.segments, first.compile_seconds


def _row(spheres, variant, seconds, segments, compile_seconds, prepare_seconds, build_seconds):
    return {
        "spheres": spheres,
        "variant": variant,
        "render_seconds": round(seconds, 4),
        "rays": int(segments),
        "rays_per_second": segments / seconds if seconds > 0 else None,
        "compile_seconds": round(compile_seconds, 3),
        "prepare_seconds": round(prepare_seconds, 3),
        "build_seconds": None if build_seconds is None else round(build_seconds, 3),
    }


def build_seconds(scene) -> float:
    """Seconds ``accel.build`` takes for ``scene``'s spheres (float64, the camera frame), the
    best of two."""
    with jax.enable_x64(True):
        _, world = prepare(scene, dtype=np.float64)
    spheres = accel.without_clusters(world).shapes[0]
    center, radius = np.asarray(spheres.center), np.asarray(spheres.radius)
    c = world.shapes[0].clusters
    best = float("inf")
    for _ in range(2):
        t0 = time.perf_counter()
        accel.build(center, radius, np.asarray(c.axes, np.float64))
        best = min(best, time.perf_counter() - t0)
    return best


def run(config: ScalingConfig = QUICK) -> dict:
    """Brute force and clusters for every scene of ``config``: ``{"rows", "ratios", ...}``."""
    rows = []
    for grid in config.grids:
        scene = wide_cover_scene(grid).with_camera(image_width=config.width)
        t0 = time.perf_counter()
        camera, world = prepare(scene)
        prepared = time.perf_counter() - t0
        n = len(scene.spheres)
        variants = {"brute force": accel.without_clusters(world)} if n <= BRUTE_LIMIT else {}
        clustered = any(isinstance(s, accel.ClusteredSpheres) for s in world.shapes)
        if clustered:
            variants["clusters"] = world
        built = build_seconds(scene) if clustered else None
        for variant, w in variants.items():
            seconds, segments, compile_seconds = _best(
                camera, w, config.spp, config.max_depth, config.repeats
            )
            rows.append(_row(n, variant, seconds, segments, compile_seconds, prepared,
                             built if variant == "clusters" else None))  # fmt: skip
            _log(f"bench: {n} spheres, {variant}: {segments / seconds / 1e6:.3f} M rays/s")
    return {
        "config": dataclasses.asdict(config),
        "rows": rows,
        "ratios": ratios(rows),
        "device": _device(),
    }


def ratios(rows: list[dict]) -> dict:
    """Clusters against brute force at each size, and the largest scene against the book's."""
    rps = {(r["spheres"], r["variant"]): r["rays_per_second"] for r in rows}
    out = {}
    for n in sorted({r["spheres"] for r in rows}):
        if (n, "clusters") in rps and (n, "brute force") in rps:
            out[f"{n} spheres: clusters / brute force rays/s"] = (
                rps[(n, "clusters")] / rps[(n, "brute force")]
            )
    clustered = sorted(n for n, v in rps if v == "clusters")
    if len(clustered) >= 2:
        book = min(clustered, key=lambda n: abs(n - 487))
        for larger in (n for n in clustered if n > book):
            out[f"clusters: rays/s at {larger} / at {book} spheres"] = (
                rps[(larger, "clusters")] / rps[(book, "clusters")]
            )
    return out


def _device() -> str:
    d = jax.devices()[0]
    return f"{jax.device_count()} x {d.platform} ({d.device_kind})"


def markdown(result: dict) -> str:
    c = result["config"]
    title = (
        f"Book's final scene on wider grids, {c['width']} px wide, {c['spp']} spp, depth "
        f"{c['max_depth']}; {result['device']}."
    )
    lines = [
        title,
        "",
        "| spheres | variant | render s | compile s | M rays/s | prepare s | build s |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        build = "-" if r.get("build_seconds") is None else f"{r['build_seconds']:.2f}"
        lines.append(
            f"| {r['spheres']} | {r['variant']} | {r['render_seconds']:.3f} | "
            f"{r['compile_seconds']:.2f} | {r['rays_per_second'] / 1e6:.3f} | "
            f"{r.get('prepare_seconds', 0):.2f} | {build} |"
        )
    lines += ["", "| ratio (same run) | value |", "|---|---:|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in result["ratios"].items()]
    return "\n".join(lines) + "\n"


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for variant, marker in (("brute force", "s"), ("clusters", "o")):
        points = sorted(
            (r["spheres"], r["render_seconds"] / max(r["rays"], 1) * 1e6)
            for r in result["rows"]
            if r["variant"] == variant
        )
        if points:
            ax.plot(*zip(*points, strict=True), marker=marker, label=variant)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("spheres in the scene")
    ax.set_ylabel("microseconds per ray segment")
    ax.set_title(f"raytrace: cost of a ray against scene size ({result['device']})")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    save_figure(fig, path)


def write(result: dict, out_dir: Path) -> list[Path]:
    """``scaling.json``, ``.md`` and ``.png`` in ``out_dir``, each written atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "scaling.json", out_dir / "scaling.md", out_dir / "scaling.png"]
    write_atomic(paths[0], (json.dumps(result, indent=1) + "\n").encode())
    write_atomic(paths[1], markdown(result).encode())
    plot(result, paths[2])
    return paths


def device_report(width: int = 400, spp: int = 4, max_depth: int = 50, grids=(11, 45)) -> str:
    """Rays/s of the cover scene and the 8,100-sphere scene, brute force and clusters, on JAX's
    default device, as a markdown table."""
    lanes = default_lanes()
    title = (
        f"Device: {_device()}, {lanes} lanes per device; {width} px wide, {spp} spp, depth "
        f"{max_depth}."
    )
    lines = [
        title,
        "",
        "| spheres | variant | M rays/s |",
        "|---:|---|---:|",
    ]
    for grid in grids:
        scene = wide_cover_scene(grid).with_camera(image_width=width)
        camera, world = prepare(scene)
        for variant, w in (("brute force", accel.without_clusters(world)), ("clusters", world)):
            seconds, segments, _ = _best(camera, w, spp, max_depth, 1, lanes)
            lines.append(f"| {len(scene.spheres)} | {variant} | {segments / seconds / 1e6:.3f} |")
            _log(lines[-1])
    return "\n".join(lines) + "\n"


__all__ = [
    "BRUTE_LIMIT",
    "FULL",
    "QUICK",
    "SMOKE",
    "ScalingConfig",
    "build_seconds",
    "device_report",
    "markdown",
    "plot",
    "ratios",
    "run",
    "write",
]
