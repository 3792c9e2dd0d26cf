"""Figures for lesson 8, "The gradient of a picture": the two fits at full size, and the
silhouette caveat. Rewrites lessons/figures/gradient-*.png; prints what each fit found.

    .venv/bin/python lessons/make_gradient_figures.py
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import raytrace as rt
from raytrace import differentiable as d
from raytrace import fitting
from raytrace.material import Lambertian
from raytrace.scene import CameraSettings, ConstantSky, Scene
from raytrace.sphere import Sphere

FIGURES = Path(__file__).resolve().parent / "figures"


def shown(image):
    return np.asarray(rt.linear_to_gamma(jnp.clip(image, 0.0, 1.0)))


def fit_figure(path, title, problem, start_image, result, extra_curve=None):
    final = fitting.jitted_render(camera_edges=result.camera_edges)(
        result.params, problem.key, problem.samples_per_pixel, problem.max_depth)
    fig, axes = plt.subplots(1, 4, figsize=(13, 2.9), gridspec_kw={"width_ratios": [1, 1, 1, 1.1]})
    for ax, image, label in zip(
        axes[:3], (start_image, final, problem.target), ("start", "after the fit", "target"),
        strict=True,
    ):
        ax.imshow(shown(image))
        ax.set_title(label)
        ax.axis("off")
    ax = axes[3]
    ax.semilogy(result.fit.losses, label="this fit")
    if extra_curve is not None:
        ax.semilogy(extra_curve[1], label=extra_curve[0], color="tab:red")
    ax.set_xlabel("step")
    ax.set_ylabel("mean squared error")
    ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


class Result:
    def __init__(self, fit, camera_edges):
        self.fit, self.params, self.camera_edges = fit, fit.params, camera_edges


def albedos():
    problem = fitting.albedo_problem(image_width=96, samples_per_pixel=8, max_depth=4)
    start = fitting.jitted_render()(problem.start, problem.key, 8, 4)
    fit = fitting.fit_albedos(problem, steps=200)
    error = fitting.albedo_error(fit.params, problem)
    print(f"albedo fit, 96 px, 8 spp: largest relative error {error:.2e} "
          f"(bound {fitting.ALBEDO_TOLERANCE}); loss {fit.losses[0]:.2e} -> {fit.losses[-1]:.2e}")
    print("  fitted", np.round(np.asarray(fit.params.get("materials.albedo"))[1:], 4).tolist())
    fit_figure(FIGURES / "gradient-albedo-fit.png", "Three albedos from one picture", problem,
               start, Result(fit, False))


def camera():
    problem = fitting.camera_problem(image_width=64, samples_per_pixel=8, max_depth=4)
    start = fitting.jitted_render(camera_edges=True)(problem.start, problem.key, 8, 4)
    fit = fitting.fit_camera(problem, steps=150)
    vfov_error, lookat_error = fitting.camera_error(fit.params, problem)
    print(f"camera fit (warped), 64 px, 8 spp: vfov error {vfov_error:.3f} deg "
          f"(bound {fitting.VFOV_TOLERANCE}), lookat error {lookat_error:.4f} "
          f"(bound {fitting.LOOKAT_TOLERANCE}); loss {fit.losses[0]:.2e} -> {fit.losses[-1]:.2e}")
    naive_problem = fitting.camera_problem(image_width=64, samples_per_pixel=8, max_depth=4,
                                           camera_edges=False)
    naive = fitting.fit_camera(naive_problem, steps=150, camera_edges=False)
    v, la = fitting.camera_error(naive.params, naive_problem)
    print(f"camera fit (per-sample gradient, no edges): vfov error {v:.2f} deg, "
          f"lookat error {la:.3f}; loss {naive.losses[0]:.2e} -> {naive.losses[-1]:.2e}")
    fit_figure(FIGURES / "gradient-camera-fit.png", "vfov and lookat from one picture", problem,
               start, Result(fit, True),
               extra_curve=("without edges (camera_edges=False)", naive.losses))


def silhouette():
    settings = CameraSettings(image_width=48, aspect_ratio=1.0, vfov=40.0,
                              lookfrom=(0.0, 0.0, 3.0), lookat=(0.0, 0.0, 0.0))
    ball = Sphere((0.0, 0.0, 0.0), 0.5, Lambertian((0.1, 0.1, 0.1)))
    params = d.scene_params(Scene(settings, (ball,), ConstantSky((1.0, 1.0, 1.0))))
    key, spp, h = jax.random.key(3), 64, 0.25
    tangent = jax.tree.map(jnp.zeros_like, params).replace(**{"camera.vfov": 1.0})

    def per_pixel(camera_edges):
        def render(q):
            return d.render_differentiable(q, key, spp, 2, camera_edges=camera_edges)

        return np.asarray(jax.jit(lambda p: jax.jvp(render, (p,), (tangent,))[1])(params)).mean(-1)

    plain, warped = per_pixel(False), per_pixel(True)
    image = fitting.jitted_render(camera_edges=True)
    fd = np.asarray(
        (image(params.replace(**{"camera.vfov": 40.0 + h}), key, spp, 2)
         - image(params.replace(**{"camera.vfov": 40.0 - h}), key, spp, 2)) / (2 * h)
    ).mean(-1)
    scale = np.abs(fd).max()
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.4))
    for ax, x, label in zip(axes, (fd, plain, warped), (
        "central difference, step 0.25 deg", "per-sample gradient: zero", "camera_edges=True",
    ), strict=True):
        ax.imshow(x, cmap="RdBu", vmin=-scale, vmax=scale)
        ax.set_title(label, fontsize=9)
        ax.axis("off")
    fig.suptitle("d(image)/d(vfov) of a dark ball on a white sky: it lives on the silhouette")
    fig.tight_layout()
    fig.savefig(FIGURES / "gradient-silhouette.png", dpi=110)
    plt.close(fig)
    print(f"silhouette: sum of d/dvfov, central difference {fd.sum():.3f}, "
          f"per-sample {plain.sum():.3f}, warped {warped.sum():.3f}")


if __name__ == "__main__":
    FIGURES.mkdir(exist_ok=True)
    silhouette()
    albedos()
    camera()
