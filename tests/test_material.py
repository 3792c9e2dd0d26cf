"""Materials against the book's formulas (NumPy, float64) and their distributions."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import P_VALUE, assert_uniform, chi2_p_value, np_unit

from raytrace.hittable import HitRecord
from raytrace.kinds import Materials, code, scatter
from raytrace.material import (
    reflect,
    reflectance,
    refract,
    scatter_dielectric,
    scatter_lambertian,
    scatter_metal,
)

N = 100_000


# --- helpers -----------------------------------------------------------------------------------


def np_dot(a, b):
    return np.sum(np.asarray(a, np.float64) * np.asarray(b, np.float64), axis=-1)


def np_reflect(v, n):
    return v - 2 * np_dot(v, n)[..., None] * n


def np_schlick(cosine, ri):
    r0 = ((1 - ri) / (1 + ri)) ** 2
    return r0 + (1 - r0) * (1 - cosine) ** 5


def np_random_units(rng, n):
    return np_unit(rng.normal(size=(n, 3)))


def rec_for(normal, front_face=True, index=0, p=(0.0, 0.0, 0.0)):
    return HitRecord(
        hit=jnp.bool_(True),
        t=jnp.float32(1.0),
        p=jnp.asarray(p, jnp.float32),
        normal=jnp.asarray(normal, jnp.float32),
        front_face=jnp.bool_(front_face),
        index=jnp.int32(index),
    )


def recs_for(normals, front_face=True):
    """A batch of hit records, one per row of ``normals``."""
    m = len(normals)
    return HitRecord(
        hit=jnp.ones(m, bool),
        t=jnp.ones(m, jnp.float32),
        p=jnp.zeros((m, 3), jnp.float32),
        normal=jnp.asarray(normals, jnp.float32),
        front_face=jnp.broadcast_to(jnp.asarray(front_face, bool), (m,)),
        index=jnp.zeros(m, jnp.int32),
    )


def random_frame(rng, m=None):
    """Random unit normal(s) n and unit tangent(s) t perpendicular to them."""
    shape = (3,) if m is None else (m, 3)
    n = np_unit(rng.normal(size=shape))
    t = np_unit(np.cross(n, rng.normal(size=shape)))
    return n, t


def incoming(n, t, sin_in):
    """Unit direction(s) arriving against the normal n at angle asin(sin_in) from it."""
    sin_in = np.asarray(sin_in, np.float64)[..., None]
    return -np.sqrt(1 - sin_in**2) * n + sin_in * t


# --- reflect / refract / reflectance ----------------------------------------------------------


def test_reflect_matches_formula_and_preserves_length_and_angle():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(500, 3)) * 2
    n = np_random_units(rng, 500)
    r = np.asarray(reflect(v.astype(np.float32), n.astype(np.float32)), np.float64)
    np.testing.assert_allclose(r, np_reflect(v, n), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(r, axis=-1), np.linalg.norm(v, axis=-1), rtol=1e-5)
    # angle of reflection = angle of incidence: the normal component flips, the tangent stays
    np.testing.assert_allclose(np_dot(r, n), -np_dot(v, n), atol=1e-5)
    tangent_v = v - np_dot(v, n)[:, None] * n
    tangent_r = r - np_dot(r, n)[:, None] * n
    np.testing.assert_allclose(tangent_r, tangent_v, atol=1e-5)


def test_reflect_broadcasts():
    rng = np.random.default_rng(2)
    v = rng.normal(size=(4, 1, 3)).astype(np.float32)
    n = np_random_units(rng, 5).astype(np.float32)
    r = np.asarray(reflect(v, n))
    assert r.shape == (4, 5, 3)
    np.testing.assert_allclose(r, np_reflect(v.astype(np.float64), n), atol=1e-5)


def test_refract_obeys_snell_and_stays_unit():
    rng = np.random.default_rng(3)
    m = 2000
    n, t = random_frame(rng, m)
    ri = rng.uniform(0.4, 2.5, m)
    sin_in = rng.uniform(0, 0.999 * np.minimum(1.0, 1.0 / ri))
    uv = incoming(n, t, sin_in)
    out = np.asarray(
        refract(uv.astype(np.float32), n.astype(np.float32), ri.astype(np.float32)), np.float64
    )
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1, atol=1e-4)
    cos_out = -np_dot(out, n)
    assert np.all(cos_out > 0)  # it goes through the surface
    tangent = out + cos_out[:, None] * n
    sin_out = np.linalg.norm(tangent, axis=-1)
    # Snell: sin_out = (eta_i / eta_t) sin_in
    np.testing.assert_allclose(sin_out, ri * sin_in, atol=2e-4)
    # in the plane of incidence, bent towards the same side
    ok = sin_in > 1e-3
    assert abs(np.linalg.det(np.stack([uv, n, out], axis=1)[ok])).max() < 1e-4
    assert np.all(np_dot(tangent, t)[ok] > 0)


def test_refract_straight_through_at_normal_incidence_and_identity_for_equal_media():
    n = np.float32([0, 1, 0])
    np.testing.assert_allclose(np.asarray(refract(-n, n, 1 / 1.5)), -n, atol=1e-6)
    rng = np.random.default_rng(4)
    nn, t = random_frame(rng)
    uv = incoming(nn, t, 0.6).astype(np.float32)
    np.testing.assert_allclose(np.asarray(refract(uv, nn.astype(np.float32), 1.0)), uv, atol=1e-5)


def test_reflectance_is_schlick_with_the_ratio():
    cos = np.linspace(0, 1, 101)
    for ri in (1 / 1.5, 1.5, 1.0, 1 / 1.33, 2.4):
        got = np.asarray(reflectance(cos.astype(np.float32), np.float32(ri)), np.float64)
        np.testing.assert_allclose(got, np_schlick(cos, ri), atol=1e-6)
    assert abs(float(reflectance(1.0, 1.5)) - 0.04) < 1e-6  # r0 of glass
    assert abs(float(reflectance(0.0, 1.5)) - 1.0) < 1e-6  # grazing: all reflected
    assert abs(float(reflectance(1.0, 1.0))) < 1e-7  # no interface, head on: r0 = 0


# --- Lambertian --------------------------------------------------------------------------------


def test_scatter_lambertian_is_normal_plus_sample():
    rng = np.random.default_rng(5)
    n = np_unit([0.3, -1.0, 0.2])
    albedo = jnp.float32([0.1, 0.5, 0.9])
    for s in np_random_units(rng, 20):
        out = scatter_lambertian(jnp.asarray(s, jnp.float32), rec_for(n), albedo)
        np.testing.assert_allclose(np.asarray(out.direction), n + s, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(out.attenuation), np.asarray(albedo))
        assert bool(out.scattered)


def test_scatter_lambertian_degenerate_sample_uses_the_normal():
    n = np.float32([0.0, 0.0, 1.0])
    for s in ([0.0, 0.0, -1.0], [1e-9, -2e-9, -1.0]):
        out = scatter_lambertian(jnp.float32(s), rec_for(n), jnp.float32([0.5, 0.5, 0.5]))
        np.testing.assert_array_equal(np.asarray(out.direction), n)
        assert bool(out.scattered)
    # not near zero: kept as it is
    out = scatter_lambertian(jnp.float32([0.0, 0.01, -0.99995]), rec_for(n), jnp.ones(3))
    np.testing.assert_allclose(np.asarray(out.direction), [0.0, 0.01, 1 - 0.99995], atol=1e-7)


scatter_jit = jax.jit(scatter, static_argnames="kinds")


@functools.cache
def _scatter_over_keys(kinds):
    return jax.jit(jax.vmap(functools.partial(scatter, kinds=kinds), in_axes=(0, None, None, None)))


def _scatter_many(key, materials, ray_direction, rec, kinds, n=N):
    keys = jax.random.split(key, n)
    out = _scatter_over_keys(kinds)(keys, materials, jnp.asarray(ray_direction, jnp.float32), rec)
    return jax.tree.map(np.asarray, out)


LAMBERTIAN, METAL, DIELECTRIC = (code(k) for k in ("lambertian", "metal", "dielectric"))


def lambertian_only(albedo=(0.5, 0.5, 0.5)):
    # absent kinds need no parameters at all
    return Materials(kind=jnp.int32([LAMBERTIAN]), params={"albedo": jnp.float32([albedo])})


def test_lambertian_scatter_is_cosine_distributed(key):
    n = np_unit([0.2, 0.9, -0.4])
    ray_direction = -n + 0.3 * np_unit(np.cross(n, [1, 0, 0]))
    out = _scatter_many(key, lambertian_only(), ray_direction, rec_for(n), ("lambertian",))
    d = np_unit(out.direction.astype(np.float64))
    cos = d @ n
    assert cos.min() >= -1e-6  # never below the surface
    # density 2 cos(theta) on [0, 1]: cos^2 is uniform
    assert_uniform(np.clip(cos, 0, 1) ** 2, 0, 1)
    # the azimuth about the normal is uniform
    e1 = np_unit(np.cross(n, [1.0, 0.0, 0.0]))
    e2 = np.cross(n, e1)
    assert_uniform(np.arctan2(d @ e2, d @ e1), -np.pi, np.pi, bins=24)
    # the expected cosine of a cosine-weighted direction is 2/3 (uniform hemisphere: 1/2)
    assert abs(cos.mean() - 2 / 3) < 5 * math.sqrt(1 / 18 / N)
    assert np.all(out.scattered)
    np.testing.assert_array_equal(out.attenuation, np.full((N, 3), 0.5, np.float32))


def test_uniform_hemisphere_would_fail_the_cosine_test():
    """The cosine test above can fail: a uniform-hemisphere sampler does not pass it."""
    rng = np.random.default_rng(6)
    d = np_random_units(rng, N)
    cos = np.abs(d[:, 2])
    counts, _ = np.histogram(cos**2, bins=20, range=(0, 1))
    e = N / 20
    assert chi2_p_value(float(np.sum((counts - e) ** 2 / e)), 19) < P_VALUE


# --- Metal -------------------------------------------------------------------------------------


metal_batch = jax.jit(jax.vmap(scatter_metal, in_axes=(0, 0, 0, None, 0)))


def test_metal_without_fuzz_reflects_exactly():
    rng = np.random.default_rng(7)
    m = 1000
    albedo = jnp.float32([0.8, 0.6, 0.2])
    n, t = random_frame(rng, m)
    d = incoming(n, t, rng.uniform(0, 0.99, m)) * rng.uniform(0.1, 10, (m, 1))
    sample = np_random_units(rng, m)
    out = metal_batch(jnp.float32(sample), jnp.float32(d), recs_for(n), albedo, jnp.zeros(m))
    np.testing.assert_allclose(np.asarray(out.direction), np_unit(np_reflect(d, n)), atol=1e-5)
    assert np.all(np.asarray(out.scattered))
    np.testing.assert_array_equal(
        np.asarray(out.attenuation), np.broadcast_to(np.asarray(albedo), (m, 3))
    )


def test_metal_fuzz_adds_the_scaled_sample_and_absorbs_below_the_surface():
    rng = np.random.default_rng(8)
    m = 2000
    n, t = random_frame(rng, m)
    d = incoming(n, t, rng.uniform(0.5, 0.999, m)) * 3
    fuzz = rng.uniform(0.3, 1.0, m)
    sample = np_random_units(rng, m)
    expected = np_unit(np_reflect(d, n)) + fuzz[:, None] * sample
    out = metal_batch(
        jnp.float32(sample), jnp.float32(d), recs_for(n), jnp.ones(3), jnp.float32(fuzz)
    )
    np.testing.assert_allclose(np.asarray(out.direction), expected, atol=1e-5)
    above = np_dot(expected, n)
    clear = np.abs(above) > 1e-5
    np.testing.assert_array_equal(np.asarray(out.scattered)[clear], (above > 0)[clear])
    assert (above > 0).sum() > 100 and (above < 0).sum() > 50  # both branches were exercised


def test_metal_pushed_straight_down_is_absorbed():
    n = np.float32([0, 1, 0])
    d = np.float32([1, -1, 0])
    out = scatter_metal(-jnp.asarray(n), jnp.asarray(d), rec_for(n), jnp.ones(3), 1.0)
    assert not bool(out.scattered)


# --- Dielectric --------------------------------------------------------------------------------


dielectric_batch = jax.jit(jax.vmap(scatter_dielectric, in_axes=(0, 0, 0, None)))


@pytest.mark.parametrize("u", [0.0, 0.5, 0.999999])
def test_dielectric_total_internal_reflection(u):
    rng = np.random.default_rng(9)
    m = 500
    n, t = random_frame(rng, m)
    ri = 1.5  # from inside glass: ri = refraction_index on a back face
    sin_in = rng.uniform(1 / ri + 1e-3, 0.999, m)
    d = incoming(n, t, sin_in) * rng.uniform(0.5, 4, (m, 1))
    out = dielectric_batch(
        jnp.full(m, u, jnp.float32), jnp.float32(d), recs_for(n, front_face=False), ri
    )
    np.testing.assert_allclose(np.asarray(out.direction), np_reflect(np_unit(d), n), atol=1e-5)
    np.testing.assert_array_equal(np.asarray(out.attenuation), np.ones((m, 3), np.float32))
    assert np.all(np.asarray(out.scattered))


@pytest.mark.parametrize("front_face", [True, False])
def test_dielectric_refracts_by_snell_when_the_draw_says_so(front_face):
    rng = np.random.default_rng(10)
    m = 1000
    index = 1.5
    ri = 1 / index if front_face else index
    n, t = random_frame(rng, m)
    sin_in = rng.uniform(0, 0.95 * min(1.0, 1 / ri), m)
    d = incoming(n, t, sin_in) * rng.uniform(0.5, 4, (m, 1))
    cos_in = np.sqrt(1 - sin_in**2)
    recs = recs_for(n, front_face)
    # just above the reflectance: refract
    out = dielectric_batch(jnp.float32(np_schlick(cos_in, ri) + 0.01), jnp.float32(d), recs, index)
    out_d = np.asarray(out.direction, np.float64)
    np.testing.assert_allclose(np.linalg.norm(out_d, axis=-1), 1, atol=1e-4)
    cos_out = -np_dot(out_d, n)
    assert np.all(cos_out > 0)
    sin_out = np.linalg.norm(out_d + cos_out[:, None] * n, axis=-1)
    np.testing.assert_allclose(sin_out, ri * sin_in, atol=2e-4)
    np.testing.assert_array_equal(np.asarray(out.attenuation), np.ones((m, 3), np.float32))
    # just below the reflectance: reflect
    out = dielectric_batch(jnp.float32(np_schlick(cos_in, ri) - 0.01), jnp.float32(d), recs, index)
    np.testing.assert_allclose(np.asarray(out.direction), np_reflect(np_unit(d), n), atol=1e-5)


def test_dielectric_normal_incidence():
    n = np.float32([0, 0, 1])
    d = np.float32([0, 0, -2])
    through = scatter_dielectric(jnp.float32(0.5), jnp.asarray(d), rec_for(n), 1.5)
    np.testing.assert_allclose(np.asarray(through.direction), [0, 0, -1], atol=1e-6)
    back = scatter_dielectric(jnp.float32(0.039), jnp.asarray(d), rec_for(n), 1.5)  # r0 = 0.04
    np.testing.assert_allclose(np.asarray(back.direction), [0, 0, 1], atol=1e-6)


@pytest.mark.parametrize(
    "cos_in, front_face", [(0.2, True), (0.6, True), (0.95, True), (0.9, False), (0.8, False)]
)
def test_dielectric_reflects_with_schlick_probability(cos_in, front_face, key):
    index = 1.5
    ri = 1 / index if front_face else index
    n, t = random_frame(np.random.default_rng(11))
    d = incoming(n, t, math.sqrt(1 - cos_in**2)) * 2.0
    materials = Materials(
        kind=jnp.int32([DIELECTRIC]), params={"refraction_index": jnp.float32([index])}
    )
    out = _scatter_many(key, materials, d, rec_for(n, front_face), ("dielectric",))
    reflected = out.direction.astype(np.float64) @ n > 0
    expected = np_schlick(cos_in, ri)
    assert math.sqrt(1 - cos_in**2) * ri < 1  # not total internal reflection
    frac = reflected.mean()
    assert abs(frac - expected) < 5 * math.sqrt(expected * (1 - expected) / N), (frac, expected)
    np.testing.assert_array_equal(out.attenuation, np.ones((N, 3), np.float32))
    assert np.all(out.scattered)
    # reflected rays are mirror images, refracted ones obey Snell
    np.testing.assert_allclose(
        out.direction[reflected],
        np.broadcast_to(np_reflect(np_unit(d), n), (reflected.sum(), 3)),
        atol=1e-5,
    )
    refr = out.direction[~reflected].astype(np.float64)
    sin_out = np.linalg.norm(refr - (refr @ n)[:, None] * n, axis=-1)
    np.testing.assert_allclose(sin_out, ri * math.sqrt(1 - cos_in**2), atol=2e-4)


# --- the dispatcher ----------------------------------------------------------------------------


def test_scatter_lambertian_only_matches_scatter_lambertian():
    n = np_unit([0.0, 1.0, 0.3])
    rec = rec_for(n)
    albedo = (0.2, 0.4, 0.6)
    ray_direction = jnp.float32([0.3, -1.0, 0.0])
    for seed in range(10):
        out = scatter_jit(
            jax.random.key(seed),
            lambertian_only(albedo),
            ray_direction,
            rec,
            kinds=("lambertian",),
        )
        sample = np.asarray(out.direction, np.float64) - n
        assert abs(np.linalg.norm(sample) - 1) < 1e-5  # normal + a unit vector
        ref = scatter_lambertian(jnp.asarray(sample, jnp.float32), rec, jnp.float32(albedo))
        np.testing.assert_allclose(np.asarray(out.direction), np.asarray(ref.direction), atol=1e-6)
        np.testing.assert_allclose(np.asarray(out.attenuation), albedo, rtol=1e-6)
        assert bool(out.scattered) and bool(ref.scattered)
        # all kinds present gives the same for a lambertian sphere and the same key
        full = Materials(
            kind=jnp.int32([LAMBERTIAN]),
            params={
                "albedo": jnp.float32([albedo]),
                "fuzz": jnp.float32([0.3]),
                "refraction_index": jnp.float32([1.5]),
            },
        )
        all_kinds = scatter_jit(jax.random.key(seed), full, ray_direction, rec)
        np.testing.assert_array_equal(np.asarray(all_kinds.direction), np.asarray(out.direction))
        np.testing.assert_array_equal(
            np.asarray(all_kinds.attenuation), np.asarray(out.attenuation)
        )


def test_scatter_with_no_kinds_is_an_error(key):
    with pytest.raises(ValueError):
        scatter(
            key,
            lambertian_only(),
            jnp.float32([0, -1, 0]),
            rec_for([0, 1, 0]),
            kinds=(),
        )


def test_scatter_dispatches_on_the_hit_sphere_kind():
    materials = Materials(
        kind=jnp.int32([LAMBERTIAN, METAL, DIELECTRIC, METAL]),
        params={
            "albedo": jnp.float32(
                [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.0, 0.0, 0.0], [0.7, 0.8, 0.9]]
            ),
            "fuzz": jnp.float32([0.0, 0.0, 0.0, 0.0]),
            "refraction_index": jnp.float32([1.0, 1.0, 1.5, 1.0]),
        },
    )
    n = np.float32([0, 1, 0])
    d = np.float32([1, -1, 0])
    for seed in range(5):
        keys = jax.random.split(jax.random.key(100 + seed), 4)
        lam = scatter_jit(keys[0], materials, jnp.asarray(d), rec_for(n, index=0))
        np.testing.assert_allclose(np.asarray(lam.attenuation), [0.1, 0.2, 0.3], rtol=1e-6)
        assert abs(np.linalg.norm(np.asarray(lam.direction) - n) - 1) < 1e-5
        met = scatter_jit(keys[1], materials, jnp.asarray(d), rec_for(n, index=1))
        np.testing.assert_allclose(np.asarray(met.direction), np_unit([1, 1, 0]), atol=1e-6)
        np.testing.assert_allclose(np.asarray(met.attenuation), [0.4, 0.5, 0.6], rtol=1e-6)
        met3 = scatter_jit(keys[2], materials, jnp.asarray(d), rec_for(n, index=3))
        np.testing.assert_allclose(np.asarray(met3.attenuation), [0.7, 0.8, 0.9], rtol=1e-6)
        glass = scatter_jit(keys[3], materials, jnp.asarray(d), rec_for(n, index=2))
        np.testing.assert_array_equal(np.asarray(glass.attenuation), np.ones(3, np.float32))
        assert abs(np.linalg.norm(np.asarray(glass.direction)) - 1) < 1e-5
