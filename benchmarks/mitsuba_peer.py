"""A peer to measure against: the book's path tracer as one Mitsuba 3 LLVM kernel.

Mitsuba 3 (``pip install mitsuba numpy``, in a virtual environment of its own: it is a
benchmark-only peer, never a dependency of raytrace) traces rays through Embree's BVH and
JIT-compiles the rest with LLVM over all CPU cores. This script renders a raytrace scene file
with the *book's* integrator written as one Mitsuba ``SamplingIntegrator``: its bounce loop is
a ``@dr.syntax`` ``while`` loop, which Dr.Jit records symbolically, so the whole render (camera
rays, every bounce, the film) is one kernel with no Python between bounces. What it computes is
the book's:

* the camera: Mitsuba's ``perspective`` sensor (a pinhole, ``vfov`` on the vertical axis) or
  ``thinlens`` (the book's defocus disk, radius ``focus_dist tan(defocus_angle / 2)``, the focus
  plane at ``focus_dist``), with a ``box`` filter: one uniformly jittered sample per pixel
  square, as the book's ``sample_square``;
* Lambertian ``normal + random unit vector`` (the normal where that nearly cancels), metal
  ``unit(reflect) + min(fuzz, 1) x random unit vector`` (absorbed below the surface), Schlick
  dielectric with total internal reflection, the gradient (or constant) sky, ``max_depth``
  segments at most;
* only the nearest hit is Mitsuba's (``scene.ray_intersect``, ``si.spawn_ray`` off the surface).

The random numbers differ from raytrace's, the distributions do not, so a pixel's variance is
the same and the comparison is fair. The kernel counts the segments it traces in an AOV, so
segments per sample and the image's mean colour can be checked against raytrace's before any
ratio is believed (``benchmarks/peer_compare.py`` does).

It prints one JSON line per run: the seconds of each render after a warm-up that compiles
(Dr.Jit caches its kernels, so the timed renders compile nothing), segments per sample, ray
segments per second, the mean colour, and the efficiency ``1 / (variance x seconds)``, the
variance of a pixel estimated from two independent renders (``mean((a - b)²) / 2``, no
reference image needed), as ``peer_compare.py`` computes it for raytrace.

    python3 -m venv /tmp/mitsuba-venv && /tmp/mitsuba-venv/bin/pip install mitsuba==3.9.1 numpy
    apt-get install libllvm19    # Debian's LLVM 14 and 15 cannot compile Dr.Jit's kernels
    .venv/bin/python -c "import raytrace as rt; rt.save_scene(rt.builtin_scene('final_cover'), '/tmp/cover.json')"
    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1 \\
        /tmp/mitsuba-venv/bin/python benchmarks/mitsuba_peer.py /tmp/cover.json --spp 8
"""

from __future__ import annotations

import argparse
import json
import math
import time

import drjit as dr
import mitsuba as mi
import numpy as np

mi.set_variant("llvm_ad_rgb")  # before any class of the variant is named

CODES = {"lambertian": 0, "metal": 1, "dielectric": 2}


def load(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def image_size(cam: dict) -> tuple[int, int]:
    width = int(cam["image_width"])
    height = cam.get("image_height") or max(1, int(width / cam.get("aspect_ratio", 16 / 9)))
    return width, int(height)


def sensor_dict(cam: dict, spp: int) -> dict:
    """The book's camera as a Mitsuba sensor (see the module docstring)."""
    width, height = image_size(cam)
    focus = float(cam.get("focus_dist", 10.0))
    radius = focus * math.tan(math.radians(float(cam.get("defocus_angle", 0.0))) / 2)
    sensor = {
        "type": "thinlens" if radius > 0 else "perspective",
        "fov": float(cam.get("vfov", 90.0)),
        "fov_axis": "y",
        "to_world": mi.ScalarTransform4f().look_at(
            origin=cam.get("lookfrom", [0, 0, 0]),
            target=cam.get("lookat", [0, 0, -1]),
            up=cam.get("vup", [0, 1, 0]),
        ),
        "near_clip": 1e-4,
        "film": {
            "type": "hdrfilm",
            "width": width,
            "height": height,
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
        },
        "sampler": {"type": "independent", "sample_count": spp},
    }
    if radius > 0:
        sensor["aperture_radius"] = radius
        sensor["focus_distance"] = focus
    return sensor


class BookIntegrator(mi.SamplingIntegrator):
    """The book's ``ray_color`` as a loop: one kernel for the whole render."""

    def __init__(self, props):
        super().__init__(props)
        self.max_depth = props.get("max_depth", 50)
        self.table = None  # set by ``attach``: the material of every shape, by shape id
        self.bottom = self.top = mi.Color3f(1.0)

    def attach(self, table, bottom, top):
        self.table, self.bottom, self.top = table, mi.Color3f(*bottom), mi.Color3f(*top)

    def aov_names(self):
        return ["segments"]

    @dr.syntax
    def sample(self, scene, sampler, ray, medium=None, active=True):
        table = self.table
        ray = mi.Ray3f(ray)
        throughput = mi.Spectrum(1.0)
        radiance = mi.Spectrum(0.0)
        segments = mi.Float(0.0)
        depth = mi.UInt32(0)
        alive = mi.Bool(active)
        while alive:
            si = scene.ray_intersect(ray, alive)
            segments += 1.0
            depth += 1
            d = dr.normalize(ray.d)
            hit = si.is_valid()
            # A miss: the sky, ``a = 0.5 (unit(d).y + 1)``.
            a = 0.5 * (d.y + 1.0)
            sky = (1.0 - a) * self.bottom + a * self.top
            radiance[~hit] += throughput * sky
            row = dr.reinterpret_array(mi.UInt32, si.shape)
            kind = dr.gather(mi.UInt32, table["kind"], row, hit)
            albedo = dr.gather(mi.Color3f, table["albedo"], row, hit)
            fuzz = dr.gather(mi.Float, table["fuzz"], row, hit)
            ri_material = dr.gather(mi.Float, table["ri"], row, hit)
            front = dr.dot(ray.d, si.n) < 0
            normal = dr.select(front, si.n, -si.n)
            sphere_sample = mi.warp.square_to_uniform_sphere(sampler.next_2d(hit))
            u = sampler.next_1d(hit)
            # Lambertian: normal + a random unit vector (the normal where they nearly cancel).
            lam = normal + sphere_sample
            near_zero = (dr.abs(lam.x) < 1e-8) & (dr.abs(lam.y) < 1e-8) & (dr.abs(lam.z) < 1e-8)
            lam = dr.select(near_zero, normal, lam)
            # Metal: the mirror direction, perturbed by fuzz times a random unit vector.
            reflected = d - 2.0 * dr.dot(d, normal) * normal
            met = dr.normalize(reflected) + fuzz * sphere_sample
            # Dielectric: Snell, or reflection (total internal, or by chance with Schlick's).
            ri = dr.select(front, 1.0 / ri_material, ri_material)
            cos_theta = dr.minimum(dr.dot(-d, normal), 1.0)
            sin_theta = dr.sqrt(dr.maximum(0.0, 1.0 - cos_theta * cos_theta))
            r0 = dr.square((1.0 - ri) / (1.0 + ri))
            schlick = r0 + (1.0 - r0) * dr.power(1.0 - cos_theta, 5)
            reflects = (ri * sin_theta > 1.0) | (schlick > u)
            perp = ri * (d + cos_theta * normal)
            parallel = -dr.sqrt(dr.abs(1.0 - dr.squared_norm(perp))) * normal
            glass = dr.select(reflects, reflected, perp + parallel)
            direction = dr.select(kind == 0, lam, dr.select(kind == 1, met, glass))
            absorbed = (kind == 1) & (dr.dot(met, normal) <= 0)
            throughput *= dr.select(kind == 2, mi.Spectrum(1.0), mi.Spectrum(albedo))
            alive &= hit & ~absorbed & (depth < self.max_depth)
            ray = si.spawn_ray(direction)
        return radiance, mi.Bool(True), [segments]


mi.register_integrator("book", lambda props: BookIntegrator(props))


def build_scene(spec: dict, spp: int, max_depth: int):
    """The Mitsuba scene (spheres, the sensor, the book's integrator) and its material table
    indexed by shape id (``dr.reinterpret_array(UInt32, si.shape)``)."""
    doc = {"type": "scene", "integrator": {"type": "book", "max_depth": max_depth}}
    doc["sensor"] = sensor_dict(spec["camera"], spp)
    kinds, albedo, fuzz, ri = [], [], [], []
    for n, s in enumerate(spec["spheres"]):
        doc[f"s{n:06d}"] = {"type": "sphere", "center": s["center"], "radius": s["radius"]}
        m = s["material"]
        kinds.append(CODES[m["type"]])
        albedo.append(m.get("albedo", [1.0, 1.0, 1.0]))
        fuzz.append(min(float(m.get("fuzz", 0.0)), 1.0))  # the book clamps fuzz to 1
        ri.append(float(m.get("refraction_index", 1.0)))
    scene = mi.load_dict(doc)
    # scene.shapes() has its own order; each shape's name says which sphere it is.
    pairs = [
        (int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]), int(s.id()[1:]))
        for s in scene.shapes()
    ]
    rows = np.zeros(max(i for i, _ in pairs) + 1, np.int64)
    for shape_id, sphere in pairs:
        rows[shape_id] = sphere
    table = {
        "kind": mi.UInt32(np.asarray(kinds, np.uint32)[rows]),
        "albedo": mi.Color3f(*(np.asarray(albedo, np.float32)[rows].T)),
        "fuzz": mi.Float(np.asarray(fuzz, np.float32)[rows]),
        "ri": mi.Float(np.asarray(ri, np.float32)[rows]),
    }
    sky = spec.get("sky", {"type": "gradient"})
    if sky.get("type") == "constant":
        bottom = top = sky.get("color", [1.0, 1.0, 1.0])
    else:
        bottom, top = sky.get("bottom", [1.0, 1.0, 1.0]), sky.get("top", [0.5, 0.7, 1.0])
    scene.integrator().attach(table, bottom, top)
    return scene


def render(scene, spp: int, seed: int):
    """``(image [H, W, 3], segments per sample, seconds)`` of one render."""
    t0 = time.perf_counter()
    out = mi.render(scene, spp=spp, seed=seed)
    out = np.asarray(out)  # waits for the kernel
    seconds = time.perf_counter() - t0
    # Channels: R, G, B, then the AOV (each pixel's mean over its samples).
    return out[..., :3].astype(np.float64), float(np.mean(out[..., 3])), seconds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="a raytrace scene file (JSON)")
    parser.add_argument("--spp", type=int, default=8)
    parser.add_argument("--depth", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=3, help="timed pairs of renders")
    parser.add_argument("--threads", type=int, default=0, help="0: all cores")
    args = parser.parse_args(argv)
    if args.threads:
        dr.set_thread_count(args.threads)
    spec = load(args.scene)
    scene = build_scene(spec, args.spp, args.depth)
    t0 = time.perf_counter()
    render(scene, args.spp, 10_000)  # compiles (or loads Dr.Jit's cached kernel)
    warm_seconds = time.perf_counter() - t0
    width, height = image_size(spec["camera"])
    for r in range(args.repeats):
        a, seg_a, sec_a = render(scene, args.spp, 2 * r)
        b, seg_b, sec_b = render(scene, args.spp, 2 * r + 1)
        seconds, per_sample = (sec_a + sec_b) / 2, (seg_a + seg_b) / 2
        variance = float(np.mean((a - b) ** 2) / 2)
        segments = per_sample * width * height * args.spp
        print(json.dumps({
            "renderer": "mitsuba3 llvm_ad_rgb, the book's integrator as one kernel",
            "spheres": len(spec["spheres"]),
            "spp": args.spp,
            "seconds": seconds,
            "first_seconds": warm_seconds,
            "segments_per_sample": per_sample,
            "rays_per_second": segments / seconds,
            "mean_color": [float(x) for x in (0.5 * (a + b)).mean(axis=(0, 1))],
            "variance": variance,
            "efficiency": 1.0 / (variance * seconds),
            "threads": dr.thread_count(),
        }), flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
