"""The benchmark: render time against error, for the renderer and the variants it is built from.

A Monte Carlo render's error falls as ``1 / sqrt(samples)``, so the figure of merit is the
*efficiency* ``1 / (MSE × seconds)``: how much accuracy a second buys, independent of the sample
count (a t^-1/2 line on a log-log plot of RMSE against seconds has constant efficiency).

For each scene (``lesson_camera``, ``final_cover``, 400x225 unless told otherwise) the benchmark
renders a reference once at high spp, caches it in the user's cache folder and states its own
noise (estimated from two independent halves, and subtracted from each MSE), then renders
increasing spp with each variant:

* ``wavefront``: the production renderer (float32, specialised to the scene, one shard per core);
* ``per-ray``: the teaching renderer, ``vmap`` of the per-ray loop over pixels;
* ``float64``: the wavefront in double precision;
* ``general`` / ``specialised``: the kernel that computes every material and the defocus disk,
  against the one built for a diffuse-only pinhole scene;
* ``batch`` / ``loop``: 16 views in one jitted call, against 16 renders in a Python loop.

Compile time is measured apart from render time, cold (an empty persistent cache, in a fresh
process) and warm (from the persistent cache, in another fresh process).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from .batch import orbit_cameras, render_batch
from .cache import default_cache_dir
from .camera import Camera
from .files import save_figure, write_atomic
from .rendering import render, render_with_stats
from .scene import Lambertian, Scene, builtin_scene, scene_to_dict


@dataclasses.dataclass(frozen=True)
class Config:
    """What one benchmark run measures."""

    scenes: tuple[str, ...] = ("lesson_camera", "final_cover")
    width: int = 400
    max_depth: int = 50
    reference_spp: int = 1024
    spp: tuple[int, ...] = (1, 2, 4, 8, 16, 32)
    per_ray_spp: tuple[int, ...] = (1, 2, 4)
    float64_spp: tuple[int, ...] = (1, 4, 16)
    special_spp: tuple[int, ...] = (4, 16)
    batch_views: int = 16
    batch_width: int = 160
    batch_spp: int = 4
    compile_probe: bool = True


FULL = Config()
QUICK = Config(
    reference_spp=256,
    spp=(1, 2, 4, 8, 16),
    per_ray_spp=(1, 2),
    float64_spp=(1, 4),
    special_spp=(8,),
)
SMOKE = Config(
    # The lesson's scene only: a check that every variant runs and is measured. The cover's
    # kernels (clusters of boxes) take most of a cold compile, and other tests compile them.
    scenes=("lesson_camera",),
    width=48,
    max_depth=10,
    reference_spp=32,
    spp=(1, 2),
    per_ray_spp=(1,),
    float64_spp=(1,),
    special_spp=(2,),
    batch_views=3,
    batch_width=16,
    batch_spp=1,
    compile_probe=False,
)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


# --- the reference --------------------------------------------------------------------------


def reference_path(scene: Scene, spp: int, max_depth: int) -> Path:
    digest = hashlib.sha256(json.dumps(scene_to_dict(scene), sort_keys=True).encode()).hexdigest()
    c = scene.camera
    name = f"ref_{c.image_width}x{c.image_height}_{spp}spp_d{max_depth}_{digest[:16]}.npz"
    return default_cache_dir().parent / "bench" / name


def reference(scene: Scene, spp: int, max_depth: int) -> tuple[np.ndarray, float]:
    """``(image, mse_of_reference)``: a float64 average of two independent float32 halves,
    cached; its own MSE is estimated as ``mean((a - b)²) / 4`` from the halves."""
    path = reference_path(scene, spp, max_depth)
    if path.exists():
        with np.load(path) as data:
            return data["image"], float(data["mse"])
    _log(f"bench: rendering the reference ({spp} spp, cached in {path.parent})")
    half = max(1, spp // 2)
    a = np.asarray(
        render_with_stats(None, scene, jax.random.key(10_001), half, max_depth)[0], np.float64
    )
    b = np.asarray(
        render_with_stats(None, scene, jax.random.key(10_002), half, max_depth)[0], np.float64
    )
    image, mse = 0.5 * (a + b), float(np.mean((a - b) ** 2) / 4)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = _npz_bytes(image=image, mse=np.float64(mse))
    write_atomic(path, buffer)
    return image, mse


def _npz_bytes(**arrays) -> bytes:
    import io

    out = io.BytesIO()
    np.savez(out, **arrays)
    return out.getvalue()


def _rmse(image, ref: np.ndarray, ref_mse: float) -> float:
    mse = float(np.mean((np.asarray(image, np.float64) - ref) ** 2)) - ref_mse
    return math.sqrt(max(mse, 0.0))


def _row(scene, variant, spp, seconds, compile_seconds, rays, rmse):
    return {
        "scene": scene,
        "variant": variant,
        "spp": spp,
        "render_seconds": round(seconds, 4),
        "compile_seconds": round(compile_seconds, 3),
        "rays": int(rays),
        "rays_per_second": rays / seconds if seconds > 0 else None,
        "rmse": rmse,
        "efficiency": (1.0 / (rmse**2 * seconds)) if rmse and seconds > 0 else None,
    }


def _stats_row(name, variant, spp, stats, image, ref, ref_mse):
    rmse = _rmse(image, ref, ref_mse)
    return _row(name, variant, spp, stats.seconds, stats.compile_seconds, stats.segments, rmse)


# --- the variants ---------------------------------------------------------------------------


def _wavefront_rows(name, scene, config, ref, ref_mse, variant="wavefront", spps=None, **kwargs):
    rows = []
    # A first render compiles and warms up; the timed ones start after it.
    _, warm = render_with_stats(None, scene, jax.random.key(0), 1, config.max_depth, **kwargs)
    for n, spp in enumerate(spps or config.spp):
        image, stats = render_with_stats(
            None, scene, jax.random.key(spp), spp, config.max_depth, **kwargs
        )
        if n == 0:
            stats = stats._replace(compile_seconds=warm.compile_seconds)
        rows.append(_stats_row(name, variant, spp, stats, image, ref, ref_mse))
        _log(
            f"bench: {name} {variant} {spp} spp: {stats.seconds:.2f} s, "
            f"{stats.rays_per_second / 1e6:.2f} M rays/s"
        )
    return rows


def _paired_rows(name, scene, config, ref, ref_mse, variants: dict[str, dict], repeats=3):
    """Variants of one render measured alternately, ``repeats`` times each, keeping each one's
    fastest run: on a shared machine, a ratio is only as good as the runs are side by side."""
    rows = []
    for spp in config.special_spp:
        best: dict[str, tuple] = {}
        for _ in range(repeats):
            for variant, kwargs in variants.items():
                image, stats = render_with_stats(
                    None, scene, jax.random.key(spp), spp, config.max_depth, **kwargs
                )
                if variant not in best or stats.seconds < best[variant][1].seconds:
                    best[variant] = (image, stats)
        for variant, (image, stats) in best.items():
            rows.append(_stats_row(name, variant, spp, stats, image, ref, ref_mse))
            _log(f"bench: {name} {variant} {spp} spp: {stats.seconds:.2f} s (best of {repeats})")
    return rows


def _per_ray_rows(name, scene, config, ref, ref_mse):
    rows = []
    for spp in config.per_ray_spp:
        image, stats = render_with_stats(
            None, scene, jax.random.key(spp), spp, config.max_depth, renderer="per_ray"
        )
        rows.append(_stats_row(name, "per-ray", spp, stats, image, ref, ref_mse))
        _log(f"bench: {name} per-ray {spp} spp: {stats.seconds:.2f} s")
    return rows


def diffuse_pinhole(scene: Scene) -> Scene:
    """``scene`` with every material made Lambertian (its albedo, or grey) and no defocus: the
    scene that specialisation is measured on."""
    objects = [
        dataclasses.replace(o, material=Lambertian(getattr(o.material, "albedo", (0.7, 0.7, 0.7))))
        for o in scene.objects  # every shape kind, not only spheres
    ]
    return scene.with_objects(objects).with_camera(defocus_angle=0.0)


def loop_render(
    cameras: Camera,
    scene: Scene,
    key: jax.Array,
    samples_per_pixel: int | None = None,
    max_depth: int | None = None,
    *,
    lanes: int | None = None,
) -> jax.Array:
    """What ``render_batch(cameras, scene, key, ...)`` renders, one ``render`` call at a time in
    a Python loop (camera ``b`` with ``fold_in(key, b)``): ``[B, H, W, 3]``, the baseline a
    batch is timed against. Frame 0 is the batch's sample for sample; the others are the same
    images up to noise (a batch traces every camera in the first one's frame). The image size is
    the same for every camera, so only the first call compiles."""
    images = []
    for b in range(np.shape(cameras.center)[0]):
        camera = jax.tree.map(lambda x, b=b: x[b], cameras)
        k = jax.random.fold_in(key, b)
        images.append(render(camera, scene, k, samples_per_pixel, max_depth, lanes=lanes))
    return jax.numpy.stack(images)


def _batch_rows(config, repeats=3):
    scene = builtin_scene("lesson_camera").with_camera(image_width=config.batch_width)
    cams = orbit_cameras(scene.camera, config.batch_views)
    key, spp, depth = jax.random.key(7), config.batch_spp, config.max_depth
    _, first = render_batch(cams, scene, key, 1, depth, with_stats=True)  # compile both kernels
    loop_render(jax.tree.map(lambda x: x[:1], cams), scene, key, 1, depth)
    batch_seconds = loop_seconds = math.inf
    for _ in range(repeats):  # alternately, keeping each one's fastest
        t0 = time.perf_counter()
        _, stats = render_batch(cams, scene, key, spp, depth, with_stats=True)
        batch_seconds = min(batch_seconds, time.perf_counter() - t0)
        rays = stats.segments
        t0 = time.perf_counter()
        loop_render(cams, scene, key, spp, depth).block_until_ready()
        loop_seconds = min(loop_seconds, time.perf_counter() - t0)
    _log(
        f"bench: {config.batch_views} views: batch {batch_seconds:.2f} s, loop {loop_seconds:.2f} s"
    )
    name = f"lesson_camera {config.batch_views} views"
    return [
        _row(name, "batch", spp, batch_seconds, first.compile_seconds, rays, None),
        _row(name, "loop", spp, loop_seconds, 0.0, rays, None),
    ]


_PROBE = """
import json, jax, raytrace as rt
scene = rt.builtin_scene({name!r}).with_camera(image_width={width})
image, stats = rt.render_with_stats(None, scene, jax.random.key(0), 1, {depth})
print(json.dumps({{"compile_seconds": stats.compile_seconds}}))
"""


def compile_times(name: str, width: int, depth: int) -> dict:
    """Compile seconds in fresh processes: cold (empty persistent cache), then from the cache."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, RAYTRACE_CACHE_DIR=cache)
        code = "import raytrace as rt\nrt.enable_compilation_cache()\n" + _PROBE.format(
            name=name, width=width, depth=depth
        )
        for label in ("cold", "cached"):
            result = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out[label] = json.loads(result.stdout.strip().splitlines()[-1])["compile_seconds"]
    return out


# --- the run --------------------------------------------------------------------------------


def run(config: Config = QUICK) -> dict:
    """Measure everything ``config`` asks for; returns ``{"rows": [...], "references": ...,
    "compile": ..., "ratios": ...}``."""
    rows, references, compiles = [], {}, {}
    for name in config.scenes:
        scene = builtin_scene(name).with_camera(image_width=config.width)
        ref, ref_mse = reference(scene, config.reference_spp, config.max_depth)
        references[name] = {"spp": config.reference_spp, "rmse": math.sqrt(ref_mse)}
        rows += _wavefront_rows(name, scene, config, ref, ref_mse)
        rows += _per_ray_rows(name, scene, config, ref, ref_mse)
        rows += _wavefront_rows(
            name, scene, config, ref, ref_mse, "float64", config.float64_spp, precision="float64"
        )
        special = diffuse_pinhole(scene)
        sref, sref_mse = reference(special, config.reference_spp, config.max_depth)
        label = f"{name} diffuse pinhole"
        references[label] = {"spp": config.reference_spp, "rmse": math.sqrt(sref_mse)}
        rows += _paired_rows(
            label,
            special,
            config,
            sref,
            sref_mse,
            {"specialised": {}, "general": {"specialise": False}},
        )
        if config.compile_probe:
            compiles[name] = compile_times(name, config.width, config.max_depth)
    rows += _batch_rows(config)
    return {
        "config": dataclasses.asdict(config),
        "rows": rows,
        "references": references,
        "compile": compiles,
        "ratios": ratios(rows),
        "devices": jax.device_count(),
    }


def _mean(values):
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def ratios(rows: list[dict]) -> dict:
    """Side-by-side ratios from one run: each variant's efficiency and speed against its twin."""

    def by(scene, variant, key):
        return _mean([r[key] for r in rows if r["scene"] == scene and r["variant"] == variant])

    out = {}
    for scene in sorted({r["scene"] for r in rows}):
        for a, b in (
            ("wavefront", "per-ray"),
            ("wavefront", "float64"),
            ("specialised", "general"),
        ):
            ea, eb = by(scene, a, "efficiency"), by(scene, b, "efficiency")
            ra, rb = by(scene, a, "rays_per_second"), by(scene, b, "rays_per_second")
            if ea and eb:
                out[f"{scene}: {a} / {b} efficiency"] = ea / eb
            if ra and rb:
                out[f"{scene}: {a} / {b} rays/s"] = ra / rb
        tb, tl = by(scene, "batch", "render_seconds"), by(scene, "loop", "render_seconds")
        if tb and tl:
            out[f"{scene}: loop / batch seconds"] = tl / tb
    return out


def markdown(result: dict) -> str:
    lines = [
        "| scene | variant | spp | render s | compile s | M rays/s | RMSE | efficiency |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        rps = f"{r['rays_per_second'] / 1e6:.3f}" if r["rays_per_second"] else "-"
        rmse = f"{r['rmse']:.4f}" if r["rmse"] is not None else "-"
        eff = f"{r['efficiency']:.0f}" if r["efficiency"] else "-"
        lines.append(
            f"| {r['scene']} | {r['variant']} | {r['spp']} | {r['render_seconds']:.3f} | "
            f"{r['compile_seconds']:.2f} | {rps} | {rmse} | {eff} |"
        )
    lines += ["", "| reference | spp | its own RMSE |", "|---|---:|---:|"]
    lines += [f"| {k} | {v['spp']} | {v['rmse']:.5f} |" for k, v in result["references"].items()]
    if result["compile"]:
        lines += [
            "",
            "| scene | cold compile s | compile from persistent cache s |",
            "|---|---:|---:|",
        ]
        lines += [
            f"| {k} | {v['cold']:.2f} | {v['cached']:.2f} |" for k, v in result["compile"].items()
        ]
    lines += ["", "| ratio (same run, side by side) | value |", "|---|---:|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in result["ratios"].items()]
    lines += [
        "",
        (
            f"Devices (one wavefront shard each): {result['devices']}. "
            "Efficiency is 1 / (MSE x render seconds); MSE has the reference's own MSE removed."
        ),
    ]
    return "\n".join(lines) + "\n"


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    curves: dict[tuple[str, str], list] = {}
    for r in result["rows"]:
        if r["rmse"]:
            curves.setdefault((r["scene"], r["variant"]), []).append(
                (r["render_seconds"], r["rmse"], r["spp"])
            )
    for (scene, variant), points in sorted(curves.items()):
        points.sort(key=lambda p: p[2])  # by spp
        ax.plot(
            [p[0] for p in points], [p[1] for p in points], marker="o", label=f"{scene}: {variant}"
        )
    for (scene, variant), points in curves.items():
        if variant == "wavefront":  # through the most converged point
            t0, e0, _ = points[-1]
            ts = np.array([t0 / 30, t0 * 10])
            ax.plot(ts, e0 * np.sqrt(t0 / ts), "k:", linewidth=1)
    ax.plot([], [], "k:", label="t^-1/2 (constant efficiency)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("render seconds (compilation excluded)")
    ax.set_ylabel("RMSE against the converged reference")
    ax.set_title("raytrace: time against error")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    save_figure(fig, path)


def write(result: dict, out_dir: Path) -> list[Path]:
    """``time_vs_error.json``, ``.md`` and ``.png`` in ``out_dir``, each written atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        out_dir / "time_vs_error.json",
        out_dir / "time_vs_error.md",
        out_dir / "time_vs_error.png",
    ]
    write_atomic(paths[0], (json.dumps(result, indent=1) + "\n").encode())
    write_atomic(paths[1], markdown(result).encode())
    plot(result, paths[2])
    return paths


__all__ = [
    "FULL",
    "QUICK",
    "SMOKE",
    "Config",
    "compile_times",
    "diffuse_pinhole",
    "loop_render",
    "markdown",
    "plot",
    "ratios",
    "reference",
    "run",
    "write",
]
