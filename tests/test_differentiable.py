"""The differentiable renderer: its image, its gradients against finite differences, where it has
none (silhouettes), its memory, and the fits the lesson and exercise 07 make with it."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import raytrace as rt
from raytrace import differentiable as d
from raytrace import fitting
from raytrace.material import Dielectric, Lambertian, Metal
from raytrace.scene import CameraSettings, ConstantSky, GradientSky, Scene
from raytrace.sphere import Sphere


def _f64(params):
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), params)


def test_same_image_as_render(key):
    # Matte, metal and glass with its bubble: the same samples, so the same image up to rounding.
    scene = rt.scene.lesson_camera_scene(image_width=24)
    image = jax.jit(d.render_differentiable, static_argnums=(2, 3))(
        d.scene_params(scene), key, 2, 5
    )
    reference = rt.render(None, scene, key, 2, 5)
    chex.assert_shape(image, reference.shape)
    assert float(jnp.max(jnp.abs(image - reference))) < 1e-4


# A matte and a fuzzy metal ball side by side under a gradient sky, seen through a lens with a
# little defocus: every float of the scene moves the image smoothly *per sample*.
SMOOTH = Scene(
    CameraSettings(
        image_width=20,
        aspect_ratio=1.0,
        vfov=45.0,
        lookfrom=(0.2, 0.6, 3.0),
        lookat=(0.0, 0.0, 0.0),
        defocus_angle=1.5,
        focus_dist=3.0,
    ),
    (
        Sphere((-0.55, 0.0, 0.0), 0.5, Lambertian((0.7, 0.4, 0.3))),
        Sphere((0.6, 0.1, -0.2), 0.45, Metal((0.8, 0.8, 0.9), 0.3)),
    ),
    GradientSky((1.0, 0.9, 0.8), (0.3, 0.5, 1.0)),
)
SMOOTH_NAMES = (
    "camera.lookfrom", "camera.lookat", "camera.vup", "camera.vfov", "camera.defocus_angle",
    "camera.focus_dist", "spheres.center", "spheres.radius", "materials.albedo",
    "materials.fuzz", "sky.bottom", "sky.top",
)  # fmt: skip


def central_differences(loss, params, name, h):
    """``(L(x + h e_k) - L(x - h e_k)) / 2h`` for every component ``k`` of ``params.get(name)``."""
    x = np.asarray(params.get(name))
    out = np.zeros(x.size)
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = h
        e = e.reshape(x.shape)
        plus, minus = params.replace(**{name: x + e}), params.replace(**{name: x - e})
        out[k] = (float(loss(plus)) - float(loss(minus))) / (2 * h)
    return out.reshape(x.shape)


def test_gradients_match_central_differences(key):
    """In float64, with the random numbers fixed, each sample's colour is smooth in every
    parameter until its ray crosses an edge; a step of 1e-6 crosses none, so the central
    difference is the derivative of the very function ``grad`` differentiates."""
    with jax.enable_x64(True):
        params = _f64(d.scene_params(SMOOTH))
        weights = jax.random.uniform(jax.random.key(7), (20, 20, 3), jnp.float64)

        def loss(p):
            return jnp.mean(weights * d.render_differentiable(p, key, 3, 2))

        grads = jax.jit(jax.grad(loss))(params)
        loss = jax.jit(loss)
        worst = 0.0
        for name in SMOOTH_NAMES:
            fd = central_differences(loss, params, name, 1e-6)
            ad = np.asarray(grads.get(name))
            assert np.any(ad != 0), name  # every one of them moves this image
            error = np.max(np.abs(ad - fd)) / np.max(np.abs(fd))
            worst = max(worst, error)
            assert error < 1e-5, (name, ad, fd)
    print(f"worst relative error against central differences: {worst:.1e}")


def test_the_fresnel_choice_is_differentiated():
    """Glass picks reflection or refraction by a random number against ``R(ri)``: a jump in the
    refraction index for each sample, so a per-sample derivative misses part of the change. The
    weight ``R / sg(R)`` adds it back: over independent keys, the gradient's mean matches a
    central difference of the mean image (step 0.05, large enough to average the jumps)."""
    scene = Scene(
        CameraSettings(
            image_width=16,
            aspect_ratio=1.0,
            vfov=40.0,
            lookfrom=(0.0, 0.5, 3.0),
            lookat=(0.0, 0.0, 0.0),
        ),
        (Sphere((0.1, 0.0, 0.0), 0.8, Dielectric(1.5)),),
        GradientSky((1.0, 1.0, 1.0), (0.2, 0.4, 1.0)),
    )
    params = d.scene_params(scene)
    name, h = "materials.refraction_index", 0.05
    ri = params.get(name)

    def loss(p, key):
        return jnp.mean(d.render_differentiable(p, key, 16, 5)[..., 0])  # red varies with height

    grad, value = jax.jit(jax.grad(loss)), jax.jit(loss)
    keys = jax.random.split(jax.random.key(11), 8)
    plus, minus = params.replace(**{name: ri + h}), params.replace(**{name: ri - h})
    grad = [float(grad(params, k).get(name)[0]) for k in keys]
    fd = [(float(value(plus, k)) - float(value(minus, k))) / (2 * h) for k in keys]
    ad, fd = np.asarray(grad), np.asarray(fd)
    stderr = math.hypot(ad.std(), fd.std()) / math.sqrt(len(keys))
    assert abs(ad.mean()) > 5 * ad.std() / math.sqrt(len(keys))  # a gradient that is there
    assert abs(ad.mean() - fd.mean()) < 4 * stderr, (ad, fd)


def _black_ball(radius=0.5, **camera):
    settings = CameraSettings(
        image_width=32, aspect_ratio=1.0, vfov=40.0, lookfrom=(0.0, 0.0, 3.0),
        lookat=(0.0, 0.0, 0.0),
    )  # fmt: skip
    ball = Sphere((0.0, 0.0, 0.0), radius, Lambertian((0.0, 0.0, 0.0)))
    return Scene(settings, (ball,), ConstantSky((1.0, 1.0, 1.0))).with_camera(**camera)


def test_silhouettes_give_no_gradient(key):
    """A black ball on a white sky: inside it every sample is 0, outside 1, whatever the ball's
    size or place or the camera's. So every per-sample derivative is zero, and ``grad`` says the
    image does not depend on the radius; yet the ball's area on the image grows with it. That
    derivative lives on the silhouette, where a sample jumps from 1 to 0: the boundary term
    edge sampling or reparameterisation would add."""
    params = d.scene_params(_black_ball())
    spp = 16

    def mean_image(p):
        return jnp.mean(d.render_differentiable(p, key, spp, 2))

    grads = jax.jit(jax.grad(mean_image))(params)
    for name in ("spheres.radius", "spheres.center", "camera.vfov", "camera.lookat"):
        assert np.all(np.asarray(grads.get(name)) == 0), name
    # The true derivative: the disk the ball covers, radius rho = tan(alpha) / tan(vfov / 2) * H
    # / 2 pixels with sin(alpha) = r / D, takes pi rho^2 of the W H pixels.
    r, distance, half = 0.5, 3.0, math.radians(20.0)

    def covered(r):
        alpha = math.asin(r / distance)
        rho = math.tan(alpha) / math.tan(half) * 16
        return math.pi * rho**2 / 32**2

    h = 0.05
    true = -(covered(r + h) - covered(r - h)) / (2 * h)  # darker as it grows
    mean = jax.jit(mean_image)
    fd = (float(mean(params.replace(**{"spheres.radius": [r + h]})))
          - float(mean(params.replace(**{"spheres.radius": [r - h]})))) / (2 * h)  # fmt: skip
    assert true < -0.5
    assert abs(fd - true) < 0.05 * abs(true), (fd, true)


def test_the_warped_camera_sees_its_edges():
    """Zooming (``vfov``) shrinks the black ball on the image. ``render_differentiable`` has no
    gradient for it (the test above); ``camera_edges=True`` moves its samples with the camera and
    gets the derivative of the covered area, averaged over independent keys."""
    params = d.scene_params(_black_ball())
    r, distance = 0.5, 3.0

    def covered(vfov):
        rho = math.tan(math.asin(r / distance)) / math.tan(math.radians(vfov / 2)) * 16
        return math.pi * rho**2 / 32**2

    true = -(covered(40.01) - covered(39.99)) / 0.02  # brighter as the ball shrinks

    def warped(p, k):
        return jnp.mean(d.render_differentiable(p, k, 16, 2, camera_edges=True))

    grad = jax.jit(jax.grad(warped))
    keys = jax.random.split(jax.random.key(5), 6)
    g = np.array([float(grad(params, k).get("camera.vfov")) for k in keys])
    stderr = g.std() / math.sqrt(len(g))
    assert true > 0.005
    assert abs(g.mean() - true) < max(4 * stderr, 0.1 * true), (g, true)


def test_checkpointing_bounds_the_memory():
    """Reverse mode keeps what every bounce of every sample needs (about 1 kB per sample and
    bounce here) unless each sample pass is checkpointed: then it keeps the image per sample
    and recomputes one pass at a time, far below 100 bytes per sample and bounce at 64 spp."""
    params = d.scene_params(_black_ball(image_width=16))
    spp, depth, pixels = 64, 3, 16 * 16
    checkpointed = d.gradient_memory(params, spp, depth)
    assert 0 < checkpointed.temp < 100 * spp * pixels * depth, checkpointed


# --- the fits ---------------------------------------------------------------------------------


# The same sizes as the lesson's code, so that in one pytest run the two share compiled steps.
FIT = {"image_width": 32, "samples_per_pixel": 8, "max_depth": 3}


def test_albedo_fit_converges_to_one_percent():
    problem = fitting.albedo_problem(**FIT)
    result = fitting.fit_albedos(problem, steps=150)
    error = fitting.albedo_error(result.params, problem)
    assert error < fitting.ALBEDO_TOLERANCE, error
    assert result.losses[-1] < 1e-4 * result.losses[0]


def test_camera_fit_converges_within_its_tolerance():
    problem = fitting.camera_problem(**FIT)
    result = fitting.fit_camera(problem, steps=100)
    vfov_error, lookat_error = fitting.camera_error(result.params, problem)
    assert vfov_error < fitting.VFOV_TOLERANCE, vfov_error
    assert lookat_error < fitting.LOOKAT_TOLERANCE, lookat_error
    assert result.losses[-1] < 0.01 * result.losses[0]


def test_fit_refuses_bad_names_and_rates():
    params = d.scene_params(_black_ball(image_width=8))
    target = jnp.zeros((8, 8, 3))
    with pytest.raises(ValueError, match="camera.fov"):
        fitting.fit(params, target, jax.random.key(0), learning_rate={"camera.fov": 0.1}, steps=1)
    with pytest.raises(ValueError, match="learning_rate"):
        fitting.fit(params, target, jax.random.key(0), learning_rate={"camera.vfov": -1.0}, steps=1)
    with pytest.raises(ValueError, match="camera.image_width"):
        params.get("camera.image_width")


def test_a_sphere_too_big_for_float32_is_refused_by_name():
    """As ``rt.render`` refuses it: in float32 its square would overflow and it would vanish."""
    lesson = rt.builtin_scene("lesson_camera")
    huge = rt.Sphere((0.0, 0.0, -1.2), 1e30, Lambertian((0.5, 0.5, 0.5)))
    with pytest.raises(ValueError, match=r"radius 1e\+30.*float32 can square"):
        d.scene_params(rt.Scene(lesson.camera, (lesson.spheres[0], huge)))
