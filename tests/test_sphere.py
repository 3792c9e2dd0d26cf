"""Ray-sphere intersection against the analytic roots in NumPy float64, the ``left`` rule, the
float32 hard cases (far small spheres, grazing rays off the huge ground) and gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_unit

from raytrace.material import scatter_lambertian
from raytrace.ray import Ray
from raytrace.sampling import random_unit_vector
from raytrace.sphere import HitRecord, Spheres, hit_spheres, sphere_t

T_MIN = 0.001


# --- NumPy reference ---------------------------------------------------------------------------


def np_roots(centers, radii, o, d):
    """Both roots of |o + t d - c|^2 = r^2 for every (ray, sphere): arrays [rays, spheres]
    (nan where the ray misses), plus the normalised discriminant."""
    o, d = np.asarray(o, np.float64)[:, None, :], np.asarray(d, np.float64)[:, None, :]
    oc = np.asarray(centers, np.float64)[None] - o
    r = np.asarray(radii, np.float64)[None]
    a = np.sum(d * d, -1)
    h = np.sum(d * oc, -1)
    c = np.sum(oc * oc, -1) - r**2
    disc = h * h - a * c
    with np.errstate(invalid="ignore"):
        sq = np.sqrt(disc)
    return (h - sq) / a, (h + sq) / a, disc / (a * r**2)


def np_sphere_t(centers, radii, o, d, t_min=T_MIN):
    near, far, disc = np_roots(centers, radii, o, d)
    t = np.where(near > t_min, near, np.where(far > t_min, far, np.inf))
    t = np.where(disc >= 0, t, np.inf)
    # cases a float32 test cannot decide: tangent rays and roots right at t_min
    with np.errstate(invalid="ignore"):
        ambiguous = (
            (np.abs(disc) < 1e-3) | (np.abs(near - t_min) < 1e-3) | (np.abs(far - t_min) < 1e-3)
        )
    return t, ambiguous


def t_tolerance(centers, radii, o, d):
    """float32 allows an absolute error in t of a few epsilons of the distance to the centre,
    in units of |d|: [rays, spheres]."""
    dist = np.linalg.norm(np.asarray(centers)[None] - np.asarray(o)[:, None], axis=-1)
    return 3e-5 * (dist + np.asarray(radii)[None]) / np.linalg.norm(d, axis=-1)[:, None]


def f32(x):
    return jnp.asarray(np.asarray(x, np.float64), jnp.float32)


def spheres_of(centers, radii):
    return Spheres(f32(centers), f32(radii))


_sphere_t_rays = jax.jit(jax.vmap(sphere_t, in_axes=(None, 0, 0)))
_hit_rays = jax.jit(jax.vmap(hit_spheres, in_axes=(None, 0, 0)))


def sphere_t_rays(spheres, o, d, left=-1):
    left = jnp.broadcast_to(jnp.asarray(left, jnp.int32), (len(o),))
    return np.asarray(_sphere_t_rays(spheres, Ray(f32(o), f32(d)), left), np.float64)


def hit_rays(spheres, o, d, left=-1, inside=None):
    left = jnp.broadcast_to(jnp.asarray(left, jnp.int32), (len(o),))
    if inside is None:
        return jax.tree.map(np.asarray, _hit_rays(spheres, Ray(f32(o), f32(d)), left))
    inside = jnp.broadcast_to(jnp.asarray(inside), (len(o),))
    hit = jax.vmap(lambda r, k, i: hit_spheres(spheres, r, k, inside=i))
    return jax.tree.map(np.asarray, hit(Ray(f32(o), f32(d)), left, inside))


def random_scene(rng, n_spheres=8, n_rays=3000):
    centers = rng.uniform(-4, 4, (n_spheres, 3))
    radii = rng.uniform(0.2, 2.5, n_spheres)
    o = rng.uniform(-6, 6, (n_rays, 3))
    d = rng.normal(size=(n_rays, 3)) * rng.uniform(0.2, 3, (n_rays, 1))
    # round to float32 first, so NumPy sees exactly the library's inputs
    return (
        np.float32(centers).astype(np.float64),
        np.float32(radii).astype(np.float64),
        np.float32(o).astype(np.float64),
        np.float32(d).astype(np.float64),
    )


# --- against the analytic roots ----------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sphere_t_matches_analytic_roots(seed):
    rng = np.random.default_rng(seed)
    centers, radii, o, d = random_scene(rng)
    expected, ambiguous = np_sphere_t(centers, radii, o, d)
    got = sphere_t_rays(spheres_of(centers, radii), o, d)
    ok = ~ambiguous
    assert ok.mean() > 0.95
    np.testing.assert_array_equal(np.isfinite(got[ok]), np.isfinite(expected[ok]))
    both = ok & np.isfinite(expected)
    assert both.sum() > 500
    tol = t_tolerance(centers, radii, o, d)
    err = np.abs(np.where(both, got, 0) - np.where(both, expected, 0))
    assert np.all(err[both] <= tol[both] + 1e-5 * expected[both]), err[both].max()
    # both branches of "nearer root, else farther" occur
    near, _far, _ = np_roots(centers, radii, o, d)
    assert np.sum(both & (near > T_MIN)) > 100 and np.sum(both & (near < 0)) > 100


@pytest.mark.parametrize("seed", [3, 4])
def test_hit_spheres_closest_hit_and_normals(seed):
    rng = np.random.default_rng(seed)
    centers, radii, o, d = random_scene(rng)
    t_all, ambiguous = np_sphere_t(centers, radii, o, d)
    rec = hit_rays(spheres_of(centers, radii), o, d)
    best = np.argmin(t_all, axis=1)
    t_best = t_all[np.arange(len(o)), best]
    second = np.sort(t_all, axis=1)[:, 1]
    with np.errstate(invalid="ignore"):
        close = np.isfinite(t_best) & (second - t_best < 1e-3 * (1 + t_best))
    ok = ~ambiguous.any(axis=1) & ~close
    assert ok.mean() > 0.8
    hit = np.isfinite(t_best)
    np.testing.assert_array_equal(rec.hit[ok], hit[ok])
    np.testing.assert_array_equal(rec.index[ok & ~hit], -1)
    assert np.all(np.isinf(rec.t[ok & ~hit]))
    m = ok & hit
    assert m.sum() > 400
    np.testing.assert_array_equal(rec.index[m], best[m])
    tol = t_tolerance(centers, radii, o, d)[np.arange(len(o)), best]
    assert np.all(np.abs(rec.t[m] - t_best[m]) <= tol[m] + 1e-5 * t_best[m])
    p = o + t_best[:, None] * d
    np.testing.assert_allclose(rec.p[m], p[m], rtol=1e-4, atol=1e-3)
    outward = (p - centers[best]) / radii[best][:, None]
    front = np.sum(d * outward, -1) < 0
    np.testing.assert_array_equal(rec.front_face[m], front[m])
    facing = np.where(front[:, None], outward, -outward)
    np.testing.assert_allclose(rec.normal[m], facing[m], atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(rec.normal[m], axis=-1), 1, atol=1e-4)
    assert np.all(np.sum(rec.normal[m] * d[m], -1) <= 1e-6)  # the normal faces against the ray
    assert front[m].sum() > 100 and (~front[m]).sum() > 100


def test_hit_record_fields():
    spheres = spheres_of([[0, 0, -5], [0, 0, -10]], [1.0, 2.0])
    rec = hit_spheres(spheres, Ray(f32([0, 0, 0]), f32([0, 0, -2])), jnp.int32(-1))
    assert isinstance(rec, HitRecord)
    assert bool(rec.hit) and int(rec.index) == 0 and bool(rec.front_face)
    np.testing.assert_allclose(float(rec.t), 2.0, rtol=1e-6)  # in units of |d| = 2
    np.testing.assert_allclose(np.asarray(rec.p), [0, 0, -4], atol=1e-6)
    np.testing.assert_allclose(np.asarray(rec.normal), [0, 0, 1], atol=1e-6)
    miss = hit_spheres(spheres, Ray(f32([0, 0, 0]), f32([0, 0, 1])), jnp.int32(-1))
    assert not bool(miss.hit) and int(miss.index) == -1 and np.isinf(float(miss.t))


def test_ray_starting_inside_hits_the_far_side():
    rng = np.random.default_rng(5)
    center, radius = np.float64([1.0, -2.0, 0.5]), 1.5
    m = 1000
    o = center + radius * rng.uniform(0, 0.95, (m, 1)) * np_unit(rng.normal(size=(m, 3)))
    d = rng.normal(size=(m, 3))
    o, d = np.float32(o).astype(np.float64), np.float32(d).astype(np.float64)
    rec = hit_rays(spheres_of([center], [radius]), o, d)
    _, far, _ = np_roots([center], [radius], o, d)
    assert np.all(rec.hit)
    np.testing.assert_allclose(rec.t, far[:, 0], rtol=1e-4, atol=1e-5)
    assert not np.any(rec.front_face)
    inward = -(o + far[:, :1] * d - center) / radius
    np.testing.assert_allclose(rec.normal, inward, atol=1e-4)


def test_t_min_excludes_near_hits():
    spheres = spheres_of([[0, 0, -1.0005]], [1.0])  # surface 0.0005 in front of the origin
    t = sphere_t_rays(spheres, np.zeros((1, 3)), np.float64([[0, 0, -1]]))
    np.testing.assert_allclose(t[0, 0], 2.0005, rtol=1e-5)  # the near root 0.0005 is skipped
    spheres = spheres_of([[0, 0, -1.01]], [1.0])
    t = sphere_t_rays(spheres, np.zeros((1, 3)), np.float64([[0, 0, -1]]))
    np.testing.assert_allclose(t[0, 0], 0.01, rtol=1e-3)
    # a sphere wholly behind the ray is missed
    spheres = spheres_of([[0, 0, 5.0]], [1.0])
    assert np.isinf(sphere_t_rays(spheres, np.zeros((1, 3)), np.float64([[0, 0, -1]]))[0, 0])


# --- the ``left`` rule -------------------------------------------------------------------------


def _on_surface(rng, center, radius, m):
    n = np_unit(rng.normal(size=(m, 3)))
    o = np.float32(center + radius * n).astype(np.float64)  # rounding: inside or outside
    return o, n


@pytest.mark.parametrize(
    "center, radius",
    [([0.0, 0.0, 0.0], 1.0), ([3.0, -1.0, 2.0], 0.2), ([0.0, -1000.0, 0.0], 1000.0)],
)
def test_ray_leaving_sphere_outward_never_hits_it_again(center, radius):
    rng = np.random.default_rng(6)
    m = 3000
    center = np.float64(center)
    o, n = _on_surface(rng, center, radius, m)
    # outward directions, some nearly tangent
    d = np_unit(rng.normal(size=(m, 3)))
    d = d - np.minimum(0, np.sum(d * n, -1))[:, None] * 2 * n  # flip into the outer half
    d = d + 1e-3 * n
    spheres = spheres_of([center, [50.0, 50.0, 50.0]], [radius, 1.0])
    t = sphere_t_rays(spheres, o, d, left=0)
    assert np.all(np.isinf(t[:, 0]))
    rec = hit_rays(spheres, o, d, left=0)
    assert not np.any(rec.index == 0)


@pytest.mark.parametrize(
    "center, radius",
    [([0.0, 0.0, 0.0], 1.0), ([3.0, -1.0, 2.0], 0.2), ([0.0, -1000.0, 0.0], 1000.0)],
)
def test_ray_entering_the_sphere_it_left_hits_the_far_root(center, radius):
    rng = np.random.default_rng(7)
    m = 3000
    center = np.float64(center)
    o, n = _on_surface(rng, center, radius, m)
    d = np_unit(rng.normal(size=(m, 3))) * rng.uniform(0.3, 3, (m, 1))
    d = d - np.maximum(0, np.sum(d * n, -1))[:, None] * 2 * n  # flip into the inner half
    cos = -np.sum(np_unit(d) * n, -1)
    keep = cos > 0.05
    o, n, d = o[keep], n[keep], d[keep]
    d = np.float32(d).astype(np.float64)
    t = sphere_t_rays(spheres_of([center], [radius]), o, d, left=0)[:, 0]
    # the chord from a surface point: t = -2 (d . (o - c)) / |d|^2 ...
    chord = -2 * np.sum(d * (o - center), -1) / np.sum(d * d, -1)
    np.testing.assert_allclose(t, chord, rtol=1e-3)
    # ... and, exactly for the rounded origin, the far root
    _, far, _ = np_roots([center], [radius], o, d)
    tol = t_tolerance([center], [radius], o, d)[:, 0]
    assert np.all(np.abs(t - far[:, 0]) <= tol + 1e-5 * far[:, 0])
    rec = hit_rays(spheres_of([center], [radius]), o, d, left=0)
    assert np.all(rec.hit) and not np.any(rec.front_face)


def test_left_only_affects_its_own_sphere():
    rng = np.random.default_rng(8)
    centers, radii, o, d = random_scene(rng, n_rays=2000)
    expected, ambiguous = np_sphere_t(centers, radii, o, d)
    spheres = spheres_of(centers, radii)
    got = sphere_t_rays(spheres, o, d, left=3)
    others = np.arange(len(radii)) != 3
    ok = ~ambiguous[:, others]
    e, g = expected[:, others][ok], got[:, others][ok]
    tol = t_tolerance(centers, radii, o, d)[:, others][ok]
    np.testing.assert_array_equal(np.isfinite(g), np.isfinite(e))
    f = np.isfinite(e)
    assert np.all(np.abs(g[f] - e[f]) <= tol[f] + 1e-5 * e[f])


# --- float32 hard cases ------------------------------------------------------------------------


def _far_sphere_cases(rng, distance, miss_by, m=64):
    o = rng.uniform(-1, 1, (m, 3))
    dirs = np_unit(rng.normal(size=(m, 3)))
    side = np_unit(np.cross(dirs, rng.normal(size=(m, 3))))
    c = o + distance * dirs + miss_by * side
    d = dirs * rng.uniform(0.5, 2.0, (m, 1))
    o, c, d = (np.float32(x).astype(np.float64) for x in (o, c, d))
    # the closest approach of the rounded case, in float64
    oc = c - o
    along = np.sum(oc * d, -1) / np.sum(d * d, -1)
    closest = np.linalg.norm(oc - along[:, None] * d, axis=-1)
    assert np.all(np.abs(closest - miss_by) < 0.02)
    return o, c, d


def _textbook_hit_float32(o, c, d, r=1.0):
    """The book's b^2 - 4ac in float32, as NumPy computes it."""
    o, c, d = (np.float32(x) for x in (o, c, d))
    oc = o - c
    a = np.sum(d * d, -1, dtype=np.float32)
    b = np.float32(2) * np.sum(oc * d, -1, dtype=np.float32)
    cc = np.sum(oc * oc, -1, dtype=np.float32) - np.float32(r * r)
    return b * b - np.float32(4) * a * cc >= 0


@pytest.mark.parametrize("distance", [1e4, 1e5])
def test_far_small_sphere_no_false_hits_or_misses(distance):
    rng = np.random.default_rng(int(distance))
    wrong_textbook = 0
    for miss_by, should_hit in [(0.9, True), (1.1, False), (0.0, True), (0.5, True), (1.5, False)]:
        o, c, d = _far_sphere_cases(rng, distance, miss_by)
        t = np.array(
            [
                sphere_t_rays(spheres_of(c[k : k + 1], [1.0]), o[k : k + 1], d[k : k + 1])[0, 0]
                for k in range(len(o))
            ]
        )
        assert np.all(np.isfinite(t) == should_hit), (miss_by, t)
        if should_hit:
            # the near root, D - sqrt(1 - miss^2), in units of |d|
            expected = (distance - np.sqrt(1 - miss_by**2)) / np.linalg.norm(d, axis=-1)
            np.testing.assert_allclose(t, expected, rtol=2e-6 * 100, atol=0)
            rec = hit_rays(spheres_of(c[:1], [1.0]), o[:1], d[:1])
            assert bool(rec.hit[0])
            np.testing.assert_allclose(np.linalg.norm(rec.normal[0]), 1, atol=1e-2)
        wrong_textbook += np.sum(_textbook_hit_float32(o, c, d) != should_hit)
    # these cases are hard: the textbook discriminant in float32 gets some of them wrong
    assert wrong_textbook > 0


def test_far_sphere_all_rays_in_one_batch():
    rng = np.random.default_rng(9)
    o, c, d = _far_sphere_cases(rng, 3e4, 0.9, m=200)
    o2, c2, d2 = _far_sphere_cases(rng, 3e4, 1.1, m=200)
    # one sphere per ray: stack the cases as (ray k, sphere k) pairs and read the diagonal
    spheres = spheres_of(np.concatenate([c, c2]), np.ones(400))
    t = sphere_t_rays(spheres, np.concatenate([o, o2]), np.concatenate([d, d2]))
    diag = np.diagonal(t)
    assert np.all(np.isfinite(diag[:200])) and np.all(np.isinf(diag[200:]))


def test_grazing_lambertian_rays_off_the_ground_do_not_rehit_it():
    ground_c, ground_r = np.float64([0, -1000, 0]), 1000.0
    spheres = spheres_of([ground_c, [0, 1, 0], [-4, 1, 0]], [ground_r, 1.0, 1.0])
    rng = np.random.default_rng(10)
    m = 400
    # camera rays from the book's final viewpoint onto the ground
    eye = np.float64([13, 2, 3])
    targets = np.column_stack([rng.uniform(-12, 12, m), np.zeros(m), rng.uniform(-12, 12, m)])
    rec = hit_rays(spheres, np.broadcast_to(eye, (m, 3)), targets - eye)
    on_ground = rec.hit & (rec.index == 0)
    assert on_ground.sum() > 300
    p, n = rec.p[on_ground], rec.normal[on_ground].astype(np.float64)
    k = len(p)
    # a Lambertian sample s = 2 sin(a) e - n gives direction n + s = 2 sin(a) e, elevation a
    tangent = np_unit(np.cross(n, rng.normal(size=(k, 3))))
    elevation = 10.0 ** rng.uniform(-4, -1, (k, 1))
    e = np.cos(elevation) * tangent + np.sin(elevation) * n
    s = np_unit(2 * np.sin(elevation) * e - n)
    albedo = jnp.float32([0.5, 0.5, 0.5])
    recs = jax.tree.map(lambda x: jnp.asarray(x)[on_ground], rec)
    out = jax.vmap(scatter_lambertian, in_axes=(0, 0, None))(f32(s), recs, albedo)
    direction = np.asarray(out.direction, np.float64)
    up = np.sum(np_unit(direction) * n, -1)
    # Grazing indeed; so grazing that float32 rounding tips a few of them below the surface,
    # which is why the renderer tells the next test which side the ray is on (inside=False).
    assert np.all(up > -1e-3) and np.median(up) < 0.01
    again = hit_rays(spheres, p, direction, left=0, inside=False)
    assert not np.any(again.index == 0)
    # and random Lambertian bounces from the same points never re-hit the ground either
    samples = random_unit_vector(jax.random.key(3), (k,))
    out = jax.vmap(scatter_lambertian, in_axes=(0, 0, None))(samples, recs, albedo)
    again = hit_rays(spheres, p, np.asarray(out.direction, np.float64), left=0, inside=False)
    assert not np.any(again.index == 0)


# --- gradients ---------------------------------------------------------------------------------


def _t_of_origin(spheres, d, left=-1):
    def t(origin):
        return hit_spheres(spheres, Ray(origin, d), jnp.int32(left)).t

    return jax.grad(t)


def test_gradient_of_t_is_finite_and_correct_for_hits():
    rng = np.random.default_rng(11)
    spheres = spheres_of([[0, 0, -5], [2, 1, -8]], [1.0, 1.5])
    grad_fns = {}
    checked = 0
    for _ in range(40):
        o = rng.uniform(-0.5, 0.5, 3)
        target = np.float64([0, 0, -5]) + rng.uniform(-0.6, 0.6, 3)
        d = np.float32(target - o)
        key = "d"
        grad_fns.setdefault(
            key,
            jax.jit(
                lambda origin, d: jax.grad(
                    lambda x: hit_spheres(spheres, Ray(x, d), jnp.int32(-1)).t
                )(origin)
            ),
        )
        g = np.asarray(grad_fns[key](f32(o), jnp.asarray(d)), np.float64)
        assert np.all(np.isfinite(g))
        rec = hit_spheres(spheres, Ray(f32(o), jnp.asarray(d)), jnp.int32(-1))
        assert bool(rec.hit)
        # implicit differentiation of |o + t d - c| = r: dt/do = -n / (n . d)
        nrm = np.asarray(rec.normal, np.float64)
        np.testing.assert_allclose(g, -nrm / (nrm @ d), rtol=1e-3, atol=1e-4)
        checked += 1
    assert checked == 40


@pytest.mark.parametrize(
    "origin, direction, left",
    [
        ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], -1),  # miss: sphere behind
        ([0.0, 5.0, 0.0], [0.0, 0.0, -1.0], -1),  # miss: passes far from it
        ([0.0, 0.0, -4.0], [0.0, 0.0, 1.0], 0),  # on the sphere it left, going outward
        ([0.0, 0.0, -4.0], [0.0, 0.0, -1.0], 0),  # on the sphere it left, going inward
        ([0.0, 0.0, -5.0], [1.0, 0.5, 0.0], -1),  # inside
    ],
)
def test_gradient_of_t_is_finite_for_misses_and_edge_cases(origin, direction, left):
    spheres = spheres_of([[0, 0, -5]], [1.0])
    g = np.asarray(_t_of_origin(spheres, f32(direction), left)(f32(origin)))
    assert np.all(np.isfinite(g)), g
    g_all = jax.jacobian(lambda x: sphere_t(spheres, Ray(x, f32(direction)), jnp.int32(left)))(
        f32(origin)
    )
    assert np.all(np.isfinite(np.asarray(g_all)))


def test_gradient_of_a_miss_is_zero():
    spheres = spheres_of([[0, 0, -5]], [1.0])
    g = np.asarray(_t_of_origin(spheres, f32([0, 0, -1]))(f32([0, 3, 0])))
    np.testing.assert_array_equal(g, 0)


def test_gradient_of_t_is_finite_for_an_exactly_tangent_ray():
    spheres = spheres_of([[0, 0, -5]], [1.0])
    origin, direction = f32([0, 1, 0]), f32([0, 0, -1])  # discriminant exactly 0 in float32
    rec = hit_spheres(spheres, Ray(origin, direction), jnp.int32(-1))
    assert bool(rec.hit)  # a tangent ray counts as a hit, at t = 5
    np.testing.assert_allclose(float(rec.t), 5.0, rtol=1e-6)
    g = np.asarray(_t_of_origin(spheres, direction)(origin))
    assert np.all(np.isfinite(g)), g


@pytest.mark.parametrize("n", [31, 64, 100, 487])
def test_nearest_of_many_spheres_matches_brute_force(n):
    # Enough spheres for hit_spheres to search in blocks, including a partial last block.
    from raytrace.sphere import BLOCK

    rng = np.random.default_rng(n)
    centers = rng.uniform(-10, 10, (n, 3)).astype(np.float32)
    radii = rng.uniform(0.2, 1.5, n).astype(np.float32)
    spheres = Spheres(jnp.asarray(centers), jnp.asarray(radii))
    origins = rng.uniform(-12, 12, (400, 3)).astype(np.float32)
    targets = centers[rng.integers(0, n, 400)] + rng.normal(scale=1.0, size=(400, 3))
    directions = (targets - origins).astype(np.float32)
    left = rng.integers(-1, n, 400).astype(np.int32)
    rec = jax.jit(jax.vmap(lambda o, d, k: hit_spheres(spheres, Ray(o, d), k)))(
        origins, directions, left
    )
    t_all = np.asarray(
        jax.vmap(lambda o, d, k: sphere_t(spheres, Ray(o, d), k))(origins, directions, left)
    )
    expected_t = t_all.min(axis=1)
    np.testing.assert_array_equal(np.isfinite(np.asarray(rec.t)), np.isfinite(expected_t))
    hit = np.isfinite(expected_t)
    np.testing.assert_allclose(np.asarray(rec.t)[hit], expected_t[hit], rtol=1e-5, atol=1e-5)
    # The index is a sphere at that t (the first one, unless two tie to the last bit).
    idx = np.asarray(rec.index)[hit]
    np.testing.assert_allclose(t_all[hit, idx], expected_t[hit], rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(rec.index)[~hit], -1)
    assert n < 2 * BLOCK or hit.sum() > 200  # the block search was exercised on real hits
