# %% [markdown]
# # Exercise 2: field of view and viewport size
#
# The viewport is the window, `focus_dist` in front of the camera, that the pixels tile. Its
# height comes from the vertical field of view `vfov`, given **in degrees**: with
# `theta = radians(vfov)` the half-height at distance 1 is `h = tan(theta / 2)`, so
#
#     viewport_height = 2 * h * focus_dist
#
# The width follows from the image's **real** shape. The image height is a whole number of pixels,
# `max(1, int(image_width / aspect_ratio))`, so the real ratio `image_width / image_height` is not
# exactly the `aspect_ratio` asked for, and the viewport must use the real one or pixels stop
# being square.

# %%
import math

from raytrace.grading import check, score
from raytrace.grading.pictures import show_viewport_size

# %% [markdown]
# ## The image height
#
# Return the book's image height: the width over the aspect ratio, rounded **down** to whole
# pixels, and never less than 1. Return a Python `int`.


# %%
def image_height_for(image_width, aspect_ratio):
    """The image height in pixels for this width and requested aspect ratio."""
    ### BEGIN SOLUTION
    return max(1, int(image_width / aspect_ratio))
    ### END SOLUTION


# %%
check("image_height_for", image_height_for)

# %% [markdown]
# ## The viewport's size
#
# Return `(viewport_width, viewport_height)` for a camera with this `vfov` (degrees),
# `focus_dist`, `image_width` and requested `aspect_ratio`. Use your `image_height_for`.


# %%
def viewport_size(vfov, focus_dist, image_width, aspect_ratio):
    """(viewport_width, viewport_height) in scene units."""
    ### BEGIN SOLUTION
    theta = math.radians(vfov)
    h = math.tan(theta / 2)
    viewport_height = 2 * h * focus_dist
    image_height = image_height_for(image_width, aspect_ratio)
    viewport_width = viewport_height * (image_width / image_height)
    ### END SOLUTION
    return viewport_width, viewport_height


# %%
check("viewport_size", viewport_size)

# %% [markdown]
# ## Your picture
#
# The scene at `vfov = 40` through a viewport of your size (left) and the library's (right).
# Try other values of `vfov` below: a small `vfov` is a telephoto lens, a large one a wide angle.

# %%
show_viewport_size(viewport_size, vfov=40.0)

# %%
score("02-field-of-view", globals())
