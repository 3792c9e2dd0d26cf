# %% [markdown]
# # Exercise 6: defocus blur
#
# A real lens gathers light over an aperture, so only one plane, at `focus_dist`, is sharp. The
# book models it with a thin lens: rays start at random points of a **defocus disk** around the
# camera centre, perpendicular to the view, and every ray of one pixel sample passes through the
# same point of the focus plane. Those rays make a cone: its base is the defocus disk, its apex
# the point on the focus plane, `focus_dist` in front of the camera. `defocus_angle` is the
# cone's whole angle at its apex, in degrees; it is what the camera is given, and the disk's size
# follows from it.
#
# The library's camera (`raytrace.initialize(..., defocus_angle=10, focus_dist=3.4)`) already has
# `defocus_disk_u` and `defocus_disk_v`; here you compute them, then shoot rays from the disk.

# %%
import jax
import jax.numpy as jnp

import raytrace as rt
from raytrace.grading import check, score
from raytrace.grading.pictures import show_defocus

# %% [markdown]
# ## The disk
#
# Return `(defocus_disk_u, defocus_disk_v)`: the vectors from the disk's centre to its edge,
# along `u` and along `v`. Draw the cone from the side, with its apex on the focus plane, and find
# the disk's radius from `defocus_angle` and `focus_dist` (a `defocus_angle` of 0 is a pinhole).


# %%
def defocus_disk(u, v, focus_dist, defocus_angle):
    """The defocus disk's horizontal and vertical radius vectors."""
    ### BEGIN SOLUTION
    defocus_radius = focus_dist * jnp.tan(jnp.deg2rad(defocus_angle) / 2)
    return defocus_radius * u, defocus_radius * v
    ### END SOLUTION


# %%
check("defocus_disk", defocus_disk)

# %% [markdown]
# ## Rays from the disk
#
# Return the ray for pixel `(i, j)` of this thin lens. It starts at a random point of the defocus
# disk, every point of the disk's area equally likely (`rt.sampling.random_in_unit_disk(key)`
# gives a point of the unit disk, or write your own), and it passes through a random point of
# pixel `(i, j)` on the focus plane, as in exercise 4: wherever on the lens a ray of one pixel
# sample starts, it meets that sample's point. Use separate keys for the two draws.


# %%
def defocus_ray(camera, key, i, j):
    """A ray from a random point of the defocus disk through a random point of pixel (i, j)."""
    ### BEGIN SOLUTION
    key_pixel, key_lens = jax.random.split(key)
    offset = jax.random.uniform(key_pixel, (2,), minval=-0.5, maxval=0.5)
    pixel_sample = (
        camera.pixel00_loc
        + (i + offset[0]) * camera.pixel_delta_u
        + (j + offset[1]) * camera.pixel_delta_v
    )
    p = rt.sampling.random_in_unit_disk(key_lens)
    ray_origin = camera.center + p[0] * camera.defocus_disk_u + p[1] * camera.defocus_disk_v
    return rt.Ray(ray_origin, pixel_sample - ray_origin)
    ### END SOLUTION


# %%
check("defocus_ray", defocus_ray)

# %% [markdown]
# ## Your picture
#
# `defocus_angle = 10`, `focus_dist = 3.4`: the blue ball, 3.4 away, stays sharp; the rest blurs.
# Below the renders, for a 5 x 3 image: where your rays start on the lens (face on, in units of
# the disk's radius, each dot coloured by its pixel jitter along `u`: the colours should be
# mixed, with no bands, because the two draws are independent), and where they cross the focus
# plane (each pixel's rays should fill its own square).

# %%
show_defocus(defocus_disk, defocus_ray)

# %%
score("06-defocus-blur", globals())
