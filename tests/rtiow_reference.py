"""An independent float64 NumPy port of the book's renderer, for statistical comparisons.

It follows ``docs/model.md`` literally and shares no code with raytrace: the book's
rejection samplers, its quadratic (``h - sqrt(disc)`` first, then ``h + sqrt(disc)``), its
``t_min = 0.001``, its unnormalised directions and its recursion (as a loop over a batch of paths).
It is slow and simple on purpose.
"""

from __future__ import annotations

import math

import numpy as np


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _random_unit_vector(rng, n):
    out = np.empty((n, 3))
    todo = np.arange(n)
    while todo.size:
        p = rng.uniform(-1, 1, (todo.size, 3))
        lensq = _dot(p, p)
        ok = (lensq > 1e-160) & (lensq <= 1)
        out[todo[ok]] = p[ok] / np.sqrt(lensq[ok])[:, None]
        todo = todo[~ok]
    return out


def _random_in_unit_disk(rng, n):
    out = np.empty((n, 2))
    todo = np.arange(n)
    while todo.size:
        p = rng.uniform(-1, 1, (todo.size, 2))
        ok = _dot(p, p) < 1
        out[todo[ok]] = p[ok]
        todo = todo[~ok]
    return out


def _camera(c):
    width = c["image_width"]
    height = c.get("image_height") or max(1, int(width / c["aspect_ratio"]))
    lookfrom, lookat, vup = (
        np.asarray(c.get(k, d), float)
        for k, d in (("lookfrom", (0, 0, 0)), ("lookat", (0, 0, -1)), ("vup", (0, 1, 0)))
    )
    vfov = c.get("vfov", 90)
    focus_dist = c.get("focus_dist", 10)
    defocus_angle = c.get("defocus_angle", 0)
    h = math.tan(math.radians(vfov) / 2)
    viewport_height = 2 * h * focus_dist
    viewport_width = viewport_height * width / height
    w = _unit(lookfrom - lookat)
    u = _unit(np.cross(vup, w))
    v = np.cross(w, u)
    viewport_u = viewport_width * u
    viewport_v = -viewport_height * v
    du, dv = viewport_u / width, viewport_v / height
    upper_left = lookfrom - focus_dist * w - viewport_u / 2 - viewport_v / 2
    pixel00 = upper_left + 0.5 * (du + dv)
    radius = focus_dist * math.tan(math.radians(defocus_angle / 2))
    return {
        "width": width,
        "height": height,
        "center": lookfrom,
        "pixel00": pixel00,
        "du": du,
        "dv": dv,
        "disk_u": radius * u,
        "disk_v": radius * v,
        "defocus_angle": defocus_angle,
    }


def _materials(spheres):
    n = len(spheres)
    kind = np.zeros(n, int)
    albedo = np.zeros((n, 3))
    fuzz = np.zeros(n)
    ri = np.ones(n)
    for k, s in enumerate(spheres):
        m = s["material"]
        if m["type"] == "lambertian":
            albedo[k] = m["albedo"]
        elif m["type"] == "metal":
            kind[k], albedo[k], fuzz[k] = 1, m["albedo"], min(m.get("fuzz", 0.0), 1.0)
        else:
            kind[k], ri[k] = 2, m["refraction_index"]
    return kind, albedo, fuzz, ri


def _hit(centers, radii, origin, direction, t_min=0.001):
    """Closest hit per ray: (t, index) with t = inf on a miss. The book's quadratic."""
    n_rays = origin.shape[0]
    best_t = np.full(n_rays, np.inf)
    best_i = np.full(n_rays, -1)
    a = _dot(direction, direction)
    for k in range(len(radii)):
        oc = centers[k] - origin
        h = _dot(direction, oc)
        c = _dot(oc, oc) - radii[k] ** 2
        disc = h * h - a * c
        ok = disc >= 0
        sqrtd = np.sqrt(np.where(ok, disc, 0))
        root = (h - sqrtd) / a
        bad = (root <= t_min) | (root >= best_t)
        root = np.where(bad, (h + sqrtd) / a, root)
        bad = (root <= t_min) | (root >= best_t)
        take = ok & ~bad
        best_t = np.where(take, root, best_t)
        best_i = np.where(take, k, best_i)
    return best_t, best_i


def render_reference(
    scene: dict, spp: int, max_depth: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, variance_of_mean)`` images ``[H, W, 3]`` of a scene dict (``raytrace-scene/1``)."""
    rng = np.random.default_rng(seed)
    cam = _camera(scene["camera"])
    spheres = scene["spheres"]
    centers = np.array([s["center"] for s in spheres], float)
    radii = np.array([s["radius"] for s in spheres], float)
    kind, albedo, fuzz, ri_all = _materials(spheres)
    sky = scene.get("sky", {"type": "gradient", "bottom": [1, 1, 1], "top": [0.5, 0.7, 1.0]})
    if sky["type"] == "constant":
        bottom = top = np.asarray(sky["color"], float)
    else:
        bottom, top = np.asarray(sky["bottom"], float), np.asarray(sky["top"], float)

    width, height = cam["width"], cam["height"]
    jj, ii = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
    i = np.repeat(ii.ravel(), spp)
    j = np.repeat(jj.ravel(), spp)
    n = i.size
    offset = rng.uniform(-0.5, 0.5, (n, 2))
    pixel_sample = (
        cam["pixel00"]
        + (i + offset[:, 0])[:, None] * cam["du"]
        + (j + offset[:, 1])[:, None] * cam["dv"]
    )
    origin = np.broadcast_to(cam["center"], (n, 3)).copy()
    if cam["defocus_angle"] > 0:
        p = _random_in_unit_disk(rng, n)
        origin = origin + p[:, :1] * cam["disk_u"] + p[:, 1:] * cam["disk_v"]
    direction = pixel_sample - origin

    color = np.zeros((n, 3))
    throughput = np.ones((n, 3))
    alive = np.arange(n)
    for _ in range(max_depth):
        if alive.size == 0:
            break
        o, d = origin[alive], direction[alive]
        t, k = _hit(centers, radii, o, d)
        miss = k < 0
        a = 0.5 * (_unit(d[miss])[:, 1] + 1)
        color[alive[miss]] = throughput[alive[miss]] * (
            (1 - a)[:, None] * bottom + a[:, None] * top
        )
        hit = ~miss
        alive, o, d, t, k = alive[hit], o[hit], d[hit], t[hit], k[hit]
        p = o + t[:, None] * d
        outward = (p - centers[k]) / radii[k][:, None]
        front = _dot(d, outward) < 0
        normal = np.where(front[:, None], outward, -outward)
        new_d = np.empty_like(d)
        scattered = np.ones(alive.size, bool)
        ruv = _random_unit_vector(rng, alive.size)
        lam = kind[k] == 0
        sd = normal[lam] + ruv[lam]
        zero = np.all(np.abs(sd) < 1e-8, axis=-1)
        sd[zero] = normal[lam][zero]
        new_d[lam] = sd
        met = kind[k] == 1
        dm, nm = d[met], normal[met]
        refl = dm - 2 * _dot(dm, nm)[:, None] * nm
        refl = _unit(refl) + fuzz[k[met]][:, None] * ruv[met]
        new_d[met] = refl
        scattered[met] = _dot(refl, nm) > 0
        die = kind[k] == 2
        ri = np.where(front[die], 1.0 / ri_all[k[die]], ri_all[k[die]])
        ud = _unit(d[die])
        nd = normal[die]
        cos_t = np.minimum(_dot(-ud, nd), 1.0)
        sin_t = np.sqrt(1 - cos_t**2)
        r0 = ((1 - ri) / (1 + ri)) ** 2
        schlick = r0 + (1 - r0) * (1 - cos_t) ** 5
        reflect = (ri * sin_t > 1) | (schlick > rng.uniform(size=ri.size))
        perp = ri[:, None] * (ud + cos_t[:, None] * nd)
        par = -np.sqrt(np.abs(1 - _dot(perp, perp)))[:, None] * nd
        refr = perp + par
        refl_d = ud - 2 * _dot(ud, nd)[:, None] * nd
        new_d[die] = np.where(reflect[:, None], refl_d, refr)
        att = np.where(die[:, None], 1.0, albedo[k])
        throughput[alive] *= att
        keep = scattered
        alive, p, new_d = alive[keep], p[keep], new_d[keep]
        origin[alive] = p
        direction[alive] = new_d
    samples = color.reshape(height, width, spp, 3)
    mean = samples.mean(axis=2)
    var_of_mean = samples.var(axis=2, ddof=1) / spp if spp > 1 else np.full_like(mean, np.nan)
    return mean, var_of_mean
