"""A peer to measure against: the book's path tracer on Mitsuba 3's LLVM backend.

Mitsuba 3 (``pip install mitsuba``, in a virtual environment of its own: it is a benchmark-only
peer, never a dependency of raytrace) traces rays through Embree's BVH and JIT-compiles the rest
with LLVM over all CPU cores. This script renders a raytrace scene file with the *book's*
integrator written on Mitsuba's arrays: the book's camera (defocus disk included), Lambertian
``normal + random unit vector``, metal ``reflect + fuzz x random unit vector``, Schlick
dielectric, the gradient sky; only the nearest hit is Mitsuba's (``scene.ray_intersect``). The
random numbers differ from raytrace's, the distributions do not, so a pixel's variance is the
same and the comparison is fair.

It prints the ray segments traced per second and the efficiency ``1 / (variance x seconds)``,
the variance estimated from two independent renders (``mean((a - b)²) / 2``), which needs no
reference image and is what ``benchmarks/peer_compare.py`` computes for raytrace the same way.

    python3 -m venv /tmp/mitsuba-venv && /tmp/mitsuba-venv/bin/pip install mitsuba
    .venv/bin/python -c "import raytrace as rt; rt.save_scene(rt.builtin_scene('final_cover'), '/tmp/cover.json')"
    /tmp/mitsuba-venv/bin/python benchmarks/mitsuba_peer.py /tmp/cover.json --spp 4
"""

from __future__ import annotations

import argparse
import json
import math
import time

import drjit as dr
import mitsuba as mi
import numpy as np


def load(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def build_scene(spec):
    """Mitsuba spheres in the file's order, and per-sphere material arrays by shape id."""
    shapes = {"type": "scene"}
    kinds, albedo, fuzz, ri = [], [], [], []
    codes = {"lambertian": 0, "metal": 1, "dielectric": 2}
    for n, s in enumerate(spec["spheres"]):
        shapes[f"s{n:05d}"] = {"type": "sphere", "center": s["center"], "radius": s["radius"]}
        m = s["material"]
        kinds.append(codes[m["type"]])
        albedo.append(m.get("albedo", [1.0, 1.0, 1.0]))
        fuzz.append(min(m.get("fuzz", 0.0), 1.0))
        ri.append(m.get("refraction_index", 1.0))
    scene = mi.load_dict(shapes)
    # Shape pointers are registry ids; map each to its sphere's row of the material table by
    # the shape's name (scene.shapes() has its own order, not the file's).
    pairs = [
        (int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]), int(s.id()[1:]))
        for s in scene.shapes()
    ]
    rows = np.zeros(max(i for i, _ in pairs) + 1, np.int64)
    for shape_id, row in pairs:
        rows[shape_id] = row
    table = {
        "kind": mi.UInt32(np.asarray(kinds, np.uint32)[rows]),
        "albedo": mi.Color3f(*(np.asarray(albedo, np.float32)[rows].T)),
        "fuzz": mi.Float(np.asarray(fuzz, np.float32)[rows]),
        "ri": mi.Float(np.asarray(ri, np.float32)[rows]),
    }
    return scene, table


def camera_rays(cam, width, height, sampler, n_pixels, spp):
    """The book's camera (``initialize`` and ``get_ray``) for every sample of every pixel."""
    lookfrom, lookat, vup = (np.asarray(cam[k], np.float64) for k in ("lookfrom", "lookat", "vup"))
    f = float
    w = (lookfrom - lookat) / np.linalg.norm(lookfrom - lookat)
    u = np.cross(vup, w)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    focus = cam.get("focus_dist", 10.0)
    h = math.tan(math.radians(cam.get("vfov", 90.0)) / 2)
    vh = 2 * h * focus
    vw = vh * width / height
    du, dv = vw * u / width, -vh * v / height
    p00 = lookfrom - focus * w - vw * u / 2 + vh * v / 2 + 0.5 * (du + dv)
    radius = focus * math.tan(math.radians(cam.get("defocus_angle", 0.0) / 2))
    idx = dr.arange(mi.UInt32, n_pixels * spp) % n_pixels
    i, j = mi.Float(idx % width), mi.Float(idx // width)
    jitter = sampler.next_2d() - 0.5
    px = i + jitter.x
    py = j + jitter.y
    target = mi.Point3f(*(f(p00[k]) + px * f(du[k]) + py * f(dv[k]) for k in range(3)))
    origin = mi.Point3f(*(f(x) for x in lookfrom))
    if radius > 0:
        disk = mi.warp.square_to_uniform_disk(sampler.next_2d())
        origin = mi.Point3f(
            *(f(lookfrom[k]) + radius * (disk.x * f(u[k]) + disk.y * f(v[k])) for k in range(3))
        )
    return mi.Ray3f(origin, target - origin), idx


def unit_vector(sample):
    return mi.warp.square_to_uniform_sphere(sample)


def render(spec, scene, table, spp, seed, max_depth):
    cam = spec["camera"]
    width = cam["image_width"]
    height = max(1, int(width / cam.get("aspect_ratio", 16 / 9)))
    n = width * height
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, n * spp)
    ray, pixel = camera_rays(cam, width, height, sampler, n, spp)
    sky = spec.get("sky", {"type": "gradient", "bottom": [1, 1, 1], "top": [0.5, 0.7, 1.0]})
    bottom = mi.Color3f(*sky.get("bottom", sky.get("color", [1, 1, 1])))
    top = mi.Color3f(*sky.get("top", sky.get("color", [1, 1, 1])))
    throughput = mi.Color3f(1.0)
    radiance = mi.Color3f(0.0)
    active = mi.Bool(True)
    segments = 0
    t0 = time.perf_counter()
    for _ in range(max_depth):
        segments += int(np.asarray(dr.count(active)).reshape(-1)[0])
        si = scene.ray_intersect(ray, active)
        miss = active & ~si.is_valid()
        d = dr.normalize(ray.d)
        a = 0.5 * (d.y + 1.0)
        radiance += dr.select(miss, throughput * ((1.0 - a) * bottom + a * top), 0.0)
        active &= si.is_valid()
        row = dr.reinterpret_array(mi.UInt32, si.shape)
        kind = dr.gather(mi.UInt32, table["kind"], row, active)
        albedo = dr.gather(mi.Color3f, table["albedo"], row, active)
        fuzz = dr.gather(mi.Float, table["fuzz"], row, active)
        ri_m = dr.gather(mi.Float, table["ri"], row, active)
        n_geo = si.n
        front = dr.dot(ray.d, n_geo) < 0
        normal = dr.select(front, n_geo, -n_geo)
        rnd = unit_vector(sampler.next_2d(active))
        u1 = sampler.next_1d(active)
        # Lambertian
        lam = normal + rnd
        lam = dr.select(dr.squared_norm(lam) < 1e-16, normal, lam)
        # Metal
        refl = d - 2 * dr.dot(d, normal) * normal
        met = dr.normalize(refl) + fuzz * rnd
        met_ok = dr.dot(met, normal) > 0
        # Dielectric (Schlick)
        eta = dr.select(front, 1.0 / ri_m, ri_m)
        cos_t = dr.minimum(dr.dot(-d, normal), 1.0)
        sin_t = dr.sqrt(dr.maximum(0.0, 1.0 - cos_t * cos_t))
        r0 = ((1 - eta) / (1 + eta)) ** 2
        schlick = r0 + (1 - r0) * (1 - cos_t) ** 5
        reflects = (eta * sin_t > 1.0) | (schlick > u1)
        perp = eta * (d + cos_t * normal)
        par = -dr.sqrt(dr.abs(1.0 - dr.squared_norm(perp))) * normal
        die = dr.select(reflects, refl, perp + par)
        direction = dr.select(kind == 0, lam, dr.select(kind == 1, met, die))
        atten = dr.select(kind == 2, mi.Color3f(1.0), albedo)
        active &= (kind != 1) | met_ok
        throughput *= atten
        ray = si.spawn_ray(direction)  # Mitsuba's own offset off the surface
        sampler.schedule_state()  # else its state grows a new kernel every bounce
        dr.eval(ray, throughput, radiance, active)
        if not dr.any(active):
            break
    image = dr.zeros(mi.Color3f, n)
    dr.scatter_reduce(dr.ReduceOp.Add, image, radiance / spp, pixel)
    out = np.asarray(image)  # [3, n]: one row per channel
    out = (out.T if out.shape[0] == 3 else out).reshape(height, width, 3)
    seconds = time.perf_counter() - t0
    return out, seconds, segments


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="a raytrace scene file (JSON)")
    parser.add_argument("--spp", type=int, default=4)
    parser.add_argument("--depth", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0, help="0: all cores")
    args = parser.parse_args(argv)
    mi.set_variant("llvm_ad_rgb")
    if args.threads:
        dr.set_thread_count(args.threads)
    spec = load(args.scene)
    scene, table = build_scene(spec)
    render(spec, scene, table, 1, 99, args.depth)  # JIT warm-up
    best = None
    for r in range(args.repeats):
        a, sec_a, seg_a = render(spec, scene, table, args.spp, 2 * r, args.depth)
        b, sec_b, seg_b = render(spec, scene, table, args.spp, 2 * r + 1, args.depth)
        seconds, segments = (sec_a + sec_b) / 2, (seg_a + seg_b) / 2
        if best is None or seconds < best[0]:
            best = (seconds, segments, float(np.mean((a - b) ** 2) / 2))
    seconds, segments, variance = best
    result = {
        "renderer": "mitsuba3 llvm_ad_rgb (book integrator)",
        "spheres": len(spec["spheres"]),
        "spp": args.spp,
        "seconds": seconds,
        "rays_per_second": segments / seconds,
        "variance": variance,
        "efficiency": 1.0 / (variance * seconds),
        "threads": dr.thread_count(),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
