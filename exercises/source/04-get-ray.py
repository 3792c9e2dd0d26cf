# %% [markdown]
# # Exercise 4: `get_ray` with jitter and explicit keys
#
# One ray per pixel through its centre gives jagged edges. Antialiasing sends many rays per pixel,
# each through a random point of the pixel's square, and averages their colours. In JAX the random
# numbers come from explicit **keys**: the same key always gives the same numbers, and every draw
# that should differ needs its own key (`jax.random.split`, `jax.random.fold_in`). There is no
# global random state to share between pixels, which is what lets `vmap` and `jit` run them all
# at once, and what makes a render repeatable.
#
# The camera here is the library's (`raytrace.initialize`): it has `center`, `pixel00_loc`,
# `pixel_delta_u` and `pixel_delta_v`.

# %%
import jax
import jax.numpy as jnp

import raytrace as rt
from raytrace.grading import check, score
from raytrace.grading.pictures import show_camera_rays, show_get_ray, show_sample_square

# %% [markdown]
# ## The jitter
#
# Return two independent numbers, uniform in `[-0.5, 0.5)`, drawn from `key` (the book's
# `sample_square`).


# %%
def sample_square(key):
    """A random offset (dx, dy) within a pixel's square, in pixels."""
    ### BEGIN SOLUTION
    return jax.random.uniform(key, (2,), minval=-0.5, maxval=0.5)
    ### END SOLUTION


# %%
check("sample_square", sample_square)

# %% [markdown]
# Your offsets (left) and the reference's (right), drawn in pixels around the pixel's centre. They
# should fill the grey square, and only it.

# %%
show_sample_square(sample_square)

# %% [markdown]
# ## One ray
#
# Return `rt.Ray(origin, direction)` from the camera centre through a random point of pixel
# `(i, j)`: column `i` (along `pixel_delta_u`), row `j` (along `pixel_delta_v`). The direction need
# not be normalised.


# %%
def get_ray(camera, key, i, j):
    """A camera ray through a random point of pixel (i, j)."""
    ### BEGIN SOLUTION
    offset = sample_square(key)
    pixel_sample = (
        camera.pixel00_loc
        + (i + offset[0]) * camera.pixel_delta_u
        + (j + offset[1]) * camera.pixel_delta_v
    )
    return rt.Ray(camera.center, pixel_sample - camera.center)
    ### END SOLUTION


# %%
check("get_ray", get_ray)

# %% [markdown]
# Where your rays cross the viewport, for every pixel of a 5 x 3 image: each pixel's rays in its
# own colour, its square tinted with that colour, its centre marked `+`. Every colour should fill
# its own square evenly, and no other.

# %%
show_get_ray(get_ray)

# %% [markdown]
# ## Every ray of an image
#
# Return the rays of all pixels and samples as one `rt.Ray` whose `origin` and `direction` have
# shape `(image_height, image_width, samples_per_pixel, 3)`. Give every pixel and every sample
# its own key, and let `jax.vmap` do the loops.


# %%
def camera_rays(camera, key, samples_per_pixel):
    """All camera rays: [row j, column i, sample s]."""
    ### BEGIN SOLUTION
    height, width = camera.image_height, camera.image_width
    keys = jax.random.split(key, (height, width, samples_per_pixel))
    rows, columns = jnp.meshgrid(jnp.arange(height), jnp.arange(width), indexing="ij")
    per_sample = jax.vmap(get_ray, in_axes=(None, 0, None, None))
    per_pixel = jax.vmap(jax.vmap(per_sample, in_axes=(None, 0, 0, 0)), in_axes=(None, 0, 0, 0))
    return per_pixel(camera, keys, columns, rows)
    ### END SOLUTION


# %%
check("camera_rays", camera_rays)

# %% [markdown]
# ## Your picture
#
# Your rays traced through the lesson's scene (left) and the library's `get_ray` (right), 8
# samples per pixel. With one key for every sample the edges stay jagged. Some mistakes do not
# show in a picture this small (a jitter shifted by half a pixel, one set of keys for every
# pixel), so the second row draws where the rays of a 5 x 3 image cross the viewport, as above.

# %%
show_camera_rays(camera_rays)

# %%
score("04-get-ray", globals())
