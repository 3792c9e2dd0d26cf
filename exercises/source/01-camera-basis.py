# %% [markdown]
# # Exercise 1: the camera basis u, v, w
#
# A positionable camera is given by three points and a direction: it sits at `lookfrom`, looks at
# `lookat`, and `vup` says which way is "up". Before any ray can be made, the camera needs its own
# frame: three perpendicular unit vectors
#
# * `w`, pointing **backward**, from `lookat` to `lookfrom` (the camera looks down `-w`);
# * `u`, pointing to the **right** of the image;
# * `v`, pointing **up** the image.
#
# Read `lessons/05-positionable-camera.md` first. Then write `camera_basis`, run the check cell
# under it, and look at your picture beside the reference. Run the cells from the top.

# %%
import jax.numpy as jnp

from raytrace.grading import check, score
from raytrace.grading.pictures import show_camera_basis

# %% [markdown]
# ## Your function
#
# `lookfrom`, `lookat` and `vup` are JAX arrays of shape `(3,)`. Return `(u, v, w)` such that:
#
# * `w` points **backward**: from `lookat` toward `lookfrom`;
# * `u` points to the **right** of the picture and `v` **up** it, where "up" is the side `vup`
#   points to, as far as a direction perpendicular to `w` can follow it (`vup` is only a rough
#   hint: it need not be perpendicular to the view, nor of length 1);
# * the three are **orthonormal**: each of length 1, each perpendicular to the other two;
# * the frame is **right-handed**: `cross(u, v) = w`, like `x`, `y`, `z` in the world.
#
# Work out which vectors to take, in which order, from these properties: the cross product of two
# vectors is perpendicular to both, its length is the product of their lengths times the sine of
# the angle between them, and swapping the two flips its sign. Check each vector against the list
# before moving on. `jnp.cross` and `jnp.linalg.norm` are all you need.


# %%
def camera_basis(lookfrom, lookat, vup):
    """The camera's frame (u, v, w): right, up and backward unit vectors."""
    ### BEGIN SOLUTION
    w = (lookfrom - lookat) / jnp.linalg.norm(lookfrom - lookat)
    u = jnp.cross(vup, w)
    u = u / jnp.linalg.norm(u)
    v = jnp.cross(w, u)
    ### END SOLUTION
    return u, v, w


# %%
check("camera_basis", camera_basis)

# %% [answer] why-v-is-unit
# The cross product of two perpendicular unit vectors needs no normalising: it already has length 1.
# Why? Which of your three vectors could you make that way, and did you? Write your answer here.

# %% [markdown]
# ## Your picture
#
# The lesson's scene seen from `(-2, 2, 1)`, rendered with your basis (left) and the library's
# (right). A swapped cross product shows up at once: the picture turns over, or the glass ball
# moves to the other side.

# %%
show_camera_basis(camera_basis)

# %% [markdown]
# ## Your score
#
# The grader runs the same checks (and a few hidden ones, counted in the check cell above).

# %%
score("01-camera-basis", globals())
