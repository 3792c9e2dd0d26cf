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
# `lookfrom`, `lookat` and `vup` are JAX arrays of shape `(3,)`. Return `(u, v, w)`:
#
# 1. `w` is the unit vector from `lookat` to `lookfrom`.
# 2. `u` is the unit vector along `cross(vup, w)`. `vup` need not be perpendicular to `w`: the
#    cross product keeps only the part of it that is, but then it is shorter than 1.
# 3. `v = cross(w, u)`; it is already a unit vector (why?).
#
# `jnp.cross` and `jnp.linalg.norm` are all you need. The order of a cross product matters.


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
