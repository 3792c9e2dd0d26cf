# %% [markdown]
# # Exercise 7: fit the camera by gradient descent
#
# Lesson 08 ("The gradient of a picture") recovers a camera's `vfov` from a target image: it
# measures how far a render is from the target (a *loss*), asks `jax.grad` which way each
# parameter should move to make that loss smaller, takes a small step that way, and repeats.
#
# Differentiating a whole render takes a minute to compile, so here you build the same loop on
# a cheaper picture of the same camera: how large the lesson's three balls look on screen. Each
# ball's size follows the tangent rule of lesson 05, a smooth function of `vfov`, and `jax.grad`
# differentiates it exactly as it differentiates a render.
#
# Write the three functions, run the check cell under each, and look at your fit's loss curve.
# Run the cells from the top.

# %%
import jax
import jax.numpy as jnp

from raytrace.grading import check, score
from raytrace.grading.pictures import show_fit

# %% [markdown]
# ## The picture to fit
#
# `ball_sizes(vfov)` is given: each ball's radius on screen as a fraction of half the image's
# height, for the lesson's camera at `(0, 1, 3)`. A wider field of view makes every ball smaller.

# %%
BALLS = jnp.array([(-1.1, 0.0, -1.0), (0.0, 0.0, -1.0), (1.1, 0.0, -1.0)])
RADIUS, LOOKFROM = 0.5, jnp.array((0.0, 1.0, 3.0))


def ball_sizes(vfov):
    """Each ball's radius on screen, as a fraction of half the image's height: [3]."""
    distance = jnp.linalg.norm(BALLS - LOOKFROM, axis=-1)
    return jnp.tan(jnp.arcsin(RADIUS / distance)) / jnp.tan(jnp.deg2rad(vfov) / 2)


target = ball_sizes(30.0)  # the picture taken with the camera we want to recover
print("sizes at vfov 30:", target, " at vfov 36:", ball_sizes(36.0))

# %% [markdown]
# ## A loss
#
# `image_loss(image, target)` says how far a picture is from the target, as one number: zero
# when they are equal, larger the more they differ, and the same kind of number for a picture
# of any size. Use the *mean squared error*: the average, over every pixel and channel, of the
# squared difference. (Here an "image" may also be the three ball sizes.)


# %%
def image_loss(image, target):
    """The mean squared error between two arrays of the same shape."""
    ### BEGIN SOLUTION
    return jnp.mean((image - target) ** 2)
    ### END SOLUTION


# %%
check("image_loss", image_loss)

# %% [markdown]
# ## One step downhill
#
# `descent_step(params, grads, learning_rate)` takes a dict of parameters (`{"vfov": ...}`), the
# gradient of the loss for each (the same names), and a step size, and returns the parameters
# after one step of gradient descent. The gradient points the way the loss grows fastest.


# %%
def descent_step(params, grads, learning_rate):
    """The parameters after one gradient-descent step (a dict with the same names)."""
    ### BEGIN SOLUTION
    return {name: params[name] - learning_rate * grads[name] for name in params}
    ### END SOLUTION


# %%
check("descent_step", descent_step)

# %% [markdown]
# ## The fit
#
# `fit_vfov(target, start_vfov, steps, learning_rate)` starts at `start_vfov` and takes `steps`
# steps, each with your `descent_step` on the gradient (from `jax.grad`) of your `image_loss`
# between `ball_sizes(vfov)` and `target`. Return the fitted `vfov`. The check calls it with
# `steps=100, learning_rate=1000.0`: the sizes change little per degree, so the step size is large.
# `jax.jit` the gradient function once, before the loop: each step is then one compiled call.


# %%
def fit_vfov(target, start_vfov, steps, learning_rate):
    """vfov fitted to the target sizes by gradient descent from start_vfov."""
    ### BEGIN SOLUTION
    gradient = jax.jit(jax.grad(lambda vfov: image_loss(ball_sizes(vfov), target)))
    params = {"vfov": jnp.asarray(start_vfov, jnp.float32)}
    for _ in range(steps):
        params = descent_step(params, {"vfov": gradient(params["vfov"])}, learning_rate)
    return params["vfov"]
    ### END SOLUTION


# %%
check("fit_vfov", fit_vfov)

# %% [markdown]
# ## Your fit
#
# Your fit from 36 degrees, lesson 08's start, after every ten steps (left) beside the
# reference's (right): `vfov` should settle on the target's 30 (the dashed line), and below, your
# `image_loss` of the balls' sizes should fall steadily to nearly zero. A curve that rises, or
# stays flat, names the step that is wrong.

# %%
show_fit(fit_vfov, image_loss)

# %% [answer] why-silhouettes
# Lesson 08 fits the balls' albedos with the plain gradient of a render, but needs a special
# renderer to fit the camera. What goes wrong with the plain gradient when the camera moves, and
# why does it not go wrong for the albedos?

# %% [markdown]
# ## Your score
#
# The grader runs the same checks (and a few hidden ones, counted in the check cells above).

# %%
score("07-fit-the-camera", globals())
